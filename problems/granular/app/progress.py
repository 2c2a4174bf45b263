"""The estimate line and the progress lines of the long commands
(:mod:`.long_run`), on stderr.  Durations in seconds."""
from __future__ import annotations

import sys
import threading
import time

import mol

from .cost_model import Estimate, duration, unknowns

__all__ = ["Progress", "announce", "sweep_estimate"]


def announce(command: str, estimate: Estimate) -> None:
    """The estimate line on stderr, before the work starts."""
    print(estimate.line(command), file=sys.stderr, flush=True)



def sweep_estimate(config, params_list, workers: int | None, where: str = "local"):
    """``granular-flow sweep``: one run per angle, each in a fresh process,
    ``workers`` at a time (the executor's workers: a local pool's
    processes, a dask cluster's worker threads, the MPI pool's ranks;
    ``None``: unknown, and then the line says so and the estimate is that
    of one worker, an upper bound).  ``where``: the executor, as
    ``--executor`` names it.  The estimate and each angle's seconds."""
    from . import cost_model as cm

    n, t_end = config.numerics, config.output.t_end
    rows = []
    for p in params_list:
        k = unknowns(p, reduce=n.reduce)
        step = {"dt": n.dt} if n.dt is not None and n.backend in mol.FIXED_STEP_METHODS else \
            {"rtol": n.rtol or 1e-4}
        rows.append(cm.process_seconds() + cm.solve_seconds(n.backend, k, t_end, **step))
    largest = max(unknowns(p, reduce=n.reduce) for p in params_list)
    if workers is None:
        return Estimate(sum(rows), len(rows), largest, t_end,
                        f"the number of workers of {where} is unknown: the time of one "
                        f"worker"), rows
    total = sum(rows) / max(1, min(workers, len(rows)))
    if where.startswith("local"):
        said = f"{workers} process{'es' if workers > 1 else ''} at a time"
    else:
        said = f"{workers} worker{'s' if workers > 1 else ''} of {where} at a time"
    return Estimate(total, len(rows), largest, t_end, said), rows


class Progress:
    """One line per finished row on stderr: ``row 3/12 ...: elapsed 40 s,
    about 2.1 min left``.  ``estimates``: each row's estimated seconds, in
    the order they run; what is left is their remaining sum scaled by how
    the finished rows compared with their estimates.  ``quiet``: no lines."""

    def __init__(self, estimates, quiet: bool = False, what: str = "row") -> None:
        self.estimates = [max(float(e), 1e-3) for e in estimates]
        self.quiet = quiet
        self.what = what
        self.done = 0
        self.start = self.rows_start = time.perf_counter()
        self._lock = threading.Lock()

    def begin(self) -> None:
        """The rows start now (what came before, references and the like,
        does not count in the rows' measured/estimated ratio)."""
        self.rows_start = time.perf_counter()

    @property
    def total(self) -> int:
        return len(self.estimates)

    def remaining(self, elapsed: float) -> float:
        """Estimated seconds left after ``self.done`` rows took ``elapsed`` seconds."""
        done = sum(self.estimates[:self.done])
        left = sum(self.estimates[self.done:])
        # the finished rows' measured/estimated ratio, kept within a factor 10
        ratio = min(max(elapsed / done, 0.1), 10.0) if done > 0 and elapsed > 0 else 1.0
        return left * ratio

    def step(self, label: str) -> None:
        with self._lock:
            self.done += 1
            if self.quiet:
                return
            now = time.perf_counter()
            elapsed, left = now - self.start, self.remaining(now - self.rows_start)
            print(f"  {self.what} {self.done}/{self.total} {label}: elapsed {duration(elapsed)}, "
                  f"about {duration(left) if self.done < self.total else '0 s'} left",
                  file=sys.stderr, flush=True)
