"""The executors of sweeps, ensembles and fits side by side, in one run:
throughput, the overhead per run and per task, and a projection to many
workers.

    PYTHONPATH=. .venv/bin/python benchmarks/executors.py [--members 16] [--t-end 0.5]
        [--no-ops 400]

Rows: the serial loop in this process (the baseline), ``local:2`` (a
spawned process pool), ``dask`` (a ``distributed.LocalCluster`` of two
worker processes of one thread, through the ``dask:ADDRESS`` spec) and
``mpi`` (``mpiexec -n 3 python -m mpi4py.futures`` on this script: two
workers; that part runs as a subprocess and hands its figures back as one
JSON line).  Each executor first takes a warm-up (no-op tasks and one real
member per worker, so that its workers have imported the program).

* ``runs per s``: a batch of ``--members`` ensemble members (28 deg, the
  default grid, ``--t-end``; mu_w and I0 varied as in docs/ensembles.md),
  handed by :func:`run_all` to the executor with the function the ensemble
  hands it (:func:`~problems.granular.app.sweep_run._run_item`), divided by
  the batch's wall time;
* ``solve s per run``: the solve's own wall time, as each member's
  ``run.json`` records it (measured inside the worker);
* ``overhead s per run``: wall time per run times the workers, minus the
  solve: building the channel, writing the member's files, and the
  executor (the serial row has the first two only);
* ``no-op tasks per s`` and ``ms per no-op task``: ``run_all(executor, abs,
  range(--no-ops))``: the executor's own round trip per task, nothing run.

Then ``run_all``'s own cost per run on the client side (a stand-in executor
whose tasks end one at a time in order, ``width`` of them out at once:
no process, no network) and the projection to 64 and 1024 workers,
:func:`project` (its last column with run_all's cost at 1024 out at once).  Everything is written in a temporary folder, removed at
the end.  The figures of docs/ensembles.md ("Throughput and overhead") are
this script's output.
"""
from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

#: The rows of the measured table, in order.
EXECUTORS = ("serial", "local:2", "dask", "mpi")
#: The measured table's columns.
COLUMNS = ("executor", "workers", "runs", "wall s", "runs per s", "solve s per run",
           "overhead s per run", "no-op tasks per s", "ms per no-op task")
#: The projection's columns.
PROJECTION_COLUMNS = ("executor", "per-task cost ms", "per-task cost from",
                      "64 workers: runs per s", "1024 workers: runs per s",
                      "1024 workers, run_all's cost too")
#: The columns of run_all's own cost.
RUN_ALL_COLUMNS = ("runs out at once", "us per run", "runs per s at most")
#: The widths at which run_all's own cost is measured.
WIDTHS = (2, 64, 1024)
#: dask.distributed's scheduling overhead per task, as its documentation
#: states it (the front page of the distributed documentation, "Motivation":
#: each task suffers about 1 ms of overhead).
DASK_DOCUMENTED_TASK_S = 1e-3
#: The parameters varied over the members (as docs/ensembles.md's example).
VARY = {"mu_w": (0.2, 0.3), "I0": (0.25, 0.3)}


def project(workers: int, solve_s: float, overhead_s: float, task_s: float,
            client_s: float = 0.0) -> float:
    """Runs per second on ``workers`` workers: each takes ``solve_s +
    overhead_s`` per run, and the one process that hands the tasks out
    (dask's scheduler, mpi4py's manager, the local pool's) takes ``task_s``
    per task, whatever the workers: ``min(workers / (solve_s + overhead_s),
    1 / task_s)``; and ``1 / client_s`` too when ``client_s`` (run_all's
    own cost per run on the client side) is given."""
    rate = min(workers / (solve_s + overhead_s), 1.0 / task_s)
    return min(rate, 1.0 / client_s) if client_s > 0 else rate


def members(count: int, t_end: float, folder: Path) -> list[tuple]:
    """``count`` ensemble members as the ensemble hands them to run_all:
    ``(config, member folder, command)``, their folders made."""
    from problems.granular.app.api import configure
    from problems.granular.app.ensemble_design import check_ensemble, make_design

    design = make_design(VARY, "lhs", count, 3, 0,
                         flags={k: k for k in ("vary", "design", "samples", "levels", "seed")})
    checked = check_ensemble(configure(None, angle=28, t_end=t_end), design, flag="vary")
    items = []
    for k, (config, _) in enumerate(checked.members):
        sub = folder / f"member_{k:04d}"
        sub.mkdir(parents=True)
        items.append((config.replace(plots=False), sub, ["benchmarks/executors.py"]))
    return items


def _solve_times(items) -> list[float]:
    return [json.loads((item[1] / "run.json").read_text())["wall_time_s"] for item in items]


def measure(executor, workers: int, folder: Path, count: int, t_end: float,
            no_ops: int) -> dict:
    """The figures of one executor (``None``: the serial loop here)."""
    from problems.granular.app.executor import run_all
    from problems.granular.app.sweep_run import _run_item

    def on(fn, items):
        if executor is None:
            return [fn(item) for item in items]
        outcomes = run_all(executor, fn, items)
        bad = [o for o in outcomes if not o.ok]
        if bad:
            raise SystemExit(f"{bad[0].index}: {bad[0].status} {bad[0].reason}")
        return [o.value for o in outcomes]

    on(abs, range(4 * workers))                                          # warm-up
    warm = members(workers, t_end, folder / "warm-up")
    on(_run_item, warm)
    batch = members(count, t_end, folder / "batch")
    start = time.perf_counter()
    results = on(_run_item, batch)
    wall = time.perf_counter() - start
    states = collections.Counter(r.state for r in results)
    if set(states) != {"finished"}:
        raise SystemExit(f"the batch's members ended {dict(states)}")
    solve = statistics.fmean(_solve_times(batch))
    start = time.perf_counter()
    on(abs, range(no_ops))
    no_op_wall = time.perf_counter() - start
    return {"workers": workers, "runs": count, "wall_s": wall, "runs_per_s": count / wall,
            "solve_s": solve, "overhead_s": wall * workers / count - solve,
            "no_op_per_s": no_ops / no_op_wall if no_ops else None,
            "no_op_s": no_op_wall / no_ops if no_ops else None}


class _InOrder(cf.Executor):
    """A stand-in executor of ``workers`` slots whose tasks end one at a
    time, oldest first, as soon as ``workers`` are out (or no more come):
    run_all's own bookkeeping per run, with no process and no network."""

    def __init__(self, workers: int, total: int) -> None:
        self.workers, self._total, self._submitted = workers, total, 0
        self._out: collections.deque = collections.deque()
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._finish, daemon=True)
        self._thread.start()

    def submit(self, fn, /, *args, **kwargs) -> cf.Future:
        fut: cf.Future = cf.Future()
        with self._cond:
            self._out.append((fut, fn, args))
            self._submitted += 1
            self._cond.notify()
        return fut

    def _finish(self) -> None:
        done = 0
        while done < self._total:
            with self._cond:
                self._cond.wait_for(lambda: len(self._out) >= self.workers
                                    or (self._out and self._submitted >= self._total))
                fut, fn, args = self._out.popleft()
            fut.set_result(fn(*args))
            done += 1


def run_all_cost(width: int, runs: int) -> float:
    """Seconds of run_all's client side per run, ``width`` runs out at once."""
    from problems.granular.app.executor import run_all

    executor = _InOrder(width, runs)
    start = time.perf_counter()
    outcomes = run_all(executor, abs, range(runs))
    wall = time.perf_counter() - start
    assert all(o.ok for o in outcomes)
    return wall / runs


def _mpi_part(args) -> int:
    """Under mpiexec: the mpi row, as one JSON line on standard output."""
    from problems.granular.app import ranks
    from problems.granular.app.executor import open_executor

    ranks.run_alone()           # as the program does for --executor mpi
    with open_executor("mpi") as executor:
        row = measure(executor, executor.workers, Path(args.mpi_part), args.members,
                      args.t_end, args.no_ops)
    print("MPI_ROW " + json.dumps(row), flush=True)
    return 0


def markdown(columns, rows) -> list[str]:
    """A Markdown table of ``rows`` (lists of cells) under ``columns``."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns),
            *("| " + " | ".join(map(str, r)) + " |" for r in rows)]


def measured_rows(figures: dict) -> list[list[str]]:
    return [[name, f["workers"], f["runs"], f"{f['wall_s']:.2f}", f"{f['runs_per_s']:.2f}",
             f"{f['solve_s']:.3f}", f"{f['overhead_s']:.3f}",
             "" if name == "serial" else f"{f['no_op_per_s']:.0f}",
             "" if name == "serial" else f"{1e3 * f['no_op_s']:.2f}"]
            for name, f in figures.items()]


def projection_rows(figures: dict, client_1024_s: float) -> list[list[str]]:
    rows = []
    for name in ("local:2", "dask", "mpi"):
        f = figures[name]
        if name == "dask":
            task_s, source = DASK_DOCUMENTED_TASK_S, "documented (about 1 ms)"
        else:
            task_s, source = f["no_op_s"], "measured no-op round trip"
        label = "local (one host)" if name == "local:2" else name
        rows.append([label, f"{1e3 * task_s:.2f}", source,
                     *(f"{project(n, f['solve_s'], f['overhead_s'], task_s):.0f}"
                       for n in (64, 1024)),
                     f"{project(1024, f['solve_s'], f['overhead_s'], task_s, client_1024_s):.0f}"])
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--members", type=int, default=16)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--no-ops", type=int, default=400)
    ap.add_argument("--run-all-runs", type=int, default=4000,
                    help="runs of run_all's own cost (at least 8 per run out at once)")
    ap.add_argument("--mpi-part", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.mpi_part:
        return _mpi_part(args)

    import distributed

    from problems.granular.app.executor import open_executor
    from problems.granular.app.sweep_run import _idle_worker_ignores_signals

    tmp = Path(tempfile.mkdtemp(prefix="executors-"))
    figures: dict = {}
    try:
        figures["serial"] = measure(None, 1, tmp / "serial", args.members, args.t_end, 0)
        with open_executor("local:2", initializer=_idle_worker_ignores_signals) as executor:
            figures["local:2"] = measure(executor, 2, tmp / "local", args.members, args.t_end,
                                         args.no_ops)
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None) as cluster, \
                open_executor(f"dask:{cluster.scheduler_address}") as executor:
            figures["dask"] = measure(executor, executor.workers, tmp / "dask", args.members,
                                      args.t_end, args.no_ops)
        done = subprocess.run(
            [shutil.which("mpiexec") or "mpiexec", "-n", "3", sys.executable, "-m",
             "mpi4py.futures", str(Path(__file__).resolve()), "--mpi-part", str(tmp / "mpi"),
             "--members", str(args.members), "--t-end", str(args.t_end),
             "--no-ops", str(args.no_ops)],
            capture_output=True, text=True, timeout=3600,
            env={**os.environ, "PYTHONPATH": os.pathsep.join(
                [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])})
        line = next((x for x in done.stdout.splitlines() if x.startswith("MPI_ROW ")), None)
        if done.returncode != 0 or line is None:
            raise SystemExit(f"the mpi part failed ({done.returncode}):\n{done.stderr[-3000:]}")
        figures["mpi"] = json.loads(line.removeprefix("MPI_ROW "))
        costs = {w: run_all_cost(w, max(args.run_all_runs, 8 * w)) for w in WIDTHS}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"{args.members} members, 28 deg, default grid, t_end {args.t_end:g} (mu_w, I0 "
          f"varied); {args.no_ops} no-op tasks; OPENBLAS_NUM_THREADS="
          f"{os.environ['OPENBLAS_NUM_THREADS']}\n")
    print("\n".join(markdown(COLUMNS, measured_rows(figures))))
    print("\nrun_all's own cost per run on the client side (no executor behind it):")
    print("\n".join(markdown(RUN_ALL_COLUMNS,
                             [[w, f"{1e6 * c:.0f}", f"{1 / c:.0f}"] for w, c in costs.items()])))
    print("\nprojection: runs per s = min(N / (solve + overhead per run), 1 / per-task cost)"
          "; the last column also at most 1 / run_all's cost per run with 1024 out at once")
    print("\n".join(markdown(PROJECTION_COLUMNS, projection_rows(figures, costs[1024]))))
    return 0


if __name__ == "__main__":
    # before numpy is imported (by the first run), as the program's entry does;
    # the local pool's workers inherit it, dask's nannies and the MPI pool set it
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    sys.exit(main())
