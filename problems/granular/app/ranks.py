"""The command line under ``mpiexec -n N``: which rank this process is,
what runs on several ranks, and how the ranks agree on the way out.

Only ``run`` with the PETSc backend runs on several ranks, as one solve
whose grid the ranks share (:mod:`mol.backends.petsc_mpi`).  Every rank
reads the same configuration and makes the same checks; rank 0 alone
claims the output folder, writes the outputs and prints; the other ranks
print nothing.

Agreement.  Before anything is created, once the folder is claimed and the
writer open, and at the end, every rank gives its exit status to one
reduction (the largest wins).  A rank that failed meets the others there
with its status, so no rank is left inside a collective call: all end with
the same status and only rank 0's message.  After an agreement on a
failure the other ranks end at once (:class:`RanksStopped`).
"""
from __future__ import annotations

import os
import sys

#: Environment variables in which the MPI launchers (MPICH's Hydra, Open MPI)
#: give a process its rank and the number of ranks.
MPI_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS")
MPI_RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "MPI_LOCALRANKID")


#: Set in a process of a pool of independent runs (``--executor mpi``):
#: each of its runs is one process, whatever the launcher's variables say.
_ALONE: list = []


def run_alone() -> None:
    """From now on this process runs alone (:func:`mpi_launch` is ``(0,
    1)``): it is the first rank or a worker of an MPI pool of independent
    runs, not one rank of a run distributed over them."""
    _ALONE[:] = [True]


def mpi_launch() -> tuple[int, int]:
    """``(rank, size)`` of this process as the MPI launcher started it
    (``(0, 1)`` without one, or after :func:`run_alone`), read before
    anything imports MPI."""
    if _ALONE:
        return 0, 1
    def first(names):
        for name in names:
            value = os.environ.get(name, "")
            if value.isdigit():
                return int(value)
        return None

    size, rank = first(MPI_SIZE_VARIABLES), first(MPI_RANK_VARIABLES)
    return (rank or 0), (size or 1)


class RanksStopped(Exception):
    """Another rank failed; this one ends with ``status`` (rank 0 has said
    why, in :func:`agree`)."""

    def __init__(self, status: int, why: str = "") -> None:
        super().__init__(why or f"another rank ended with exit status {status}")
        self.status = status


_settled = []         # an agreement on a failure was reached: no more agreements
_why = []             # what the failing rank said


#: How long a rank ended by a signal outside the solve waits for the others
#: to agree (seconds) before it aborts them all (:func:`agree`).
AGREE_WITHIN_S = 15.0


def agree(status: int, within: float | None = None) -> int:
    """The largest exit status over the ranks (``status`` itself in one
    process).  Collective: every rank calls it the same number of times.
    When another rank failed and rank 0 did not, rank 0 says what that
    rank said last.

    ``within`` (seconds): a rank that a signal ended outside the solve may
    have left the others inside another collective call (PETSc's start,
    say), which they never leave; if they have not come within that time,
    it aborts every rank (``MPI_Abort``), so that the run ends.  The
    launcher then kills them all, and rank 0's watcher
    (:mod:`.rank_guard`) finishes ``run.json``."""
    rank, size = mpi_launch()
    if size == 1 or _settled:
        return status
    try:
        from mpi4py import MPI
    except ImportError:        # no MPI here: nothing ran on several ranks to agree on
        return status
    said = _TAIL.last_line() if status and rank else None
    statuses = _statuses(MPI.COMM_WORLD, int(status), within)
    worst = int(statuses.max())
    # the words only when a rank failed (every rank knows it by now)
    every = MPI.COMM_WORLD.allgather((int(status), said)) if worst else []
    if worst:
        _settled.append(worst)
        first = next(r for r, (s, _) in enumerate(every) if s == worst)
        words = (every[first][1] or f"exit status {worst}").removeprefix("granular-flow: ")
        _why.append(f"rank {first} of {size} failed: {words}")
        if rank == 0 and status == 0:
            print(f"granular-flow: {_why[0]}", file=sys.stderr)
    return worst


def _statuses(comm, status: int, within: float | None):
    """Every rank's status (a non-blocking gather, so that a deadline can
    end the wait: see :func:`agree`)."""
    import time

    import numpy as np

    got = np.zeros(comm.Get_size(), dtype=np.int64)
    request = comm.Iallgather(np.array([status], dtype=np.int64), got)
    if within is None:
        request.Wait()
        return got
    deadline = time.monotonic() + within
    while not request.Test():
        if time.monotonic() > deadline:
            # to the real standard error: rank 0, stuck, cannot say it
            os.write(2, f"granular-flow: rank {comm.Get_rank()} ended ({status}) and the "
                        f"other ranks did not end within {within:g} s; aborting every "
                        f"rank\n".encode())
            comm.Abort(status or 1)
        time.sleep(0.01)
    return got


def checkpoint() -> None:
    """Agree that every rank is well so far; raises :class:`RanksStopped`
    on the others' failure."""
    worst = agree(0)
    if worst:
        raise RanksStopped(worst, _why[0] if _why else "")


def world():
    """The communicator a run under ``mpiexec -n N`` shares (``None`` in
    one process)."""
    size = mpi_launch()[1]
    if size == 1:
        return None
    try:
        from mpi4py import MPI
    except ImportError:
        from ..errors import InputError

        # before anything is written: every rank says the same and exits 2
        raise InputError(f"--backend petsc on {size} MPI ranks needs mpi4py, which is not "
                         f"installed: install the petsc extra with scripts/setup-venv petsc, "
                         f"or run in one process (without mpiexec)") from None
    return MPI.COMM_WORLD


def is_writer() -> bool:
    """Whether this process writes the outputs and speaks (rank 0)."""
    return mpi_launch()[0] == 0


class _Tail:
    """What a rank other than 0 writes to stderr: not shown, the end kept
    so that rank 0 can say why the rank failed (:func:`agree`)."""

    KEEP = 4000

    def __init__(self) -> None:
        self.text = ""

    def write(self, text: str) -> int:
        self.text = (self.text + text)[-self.KEEP:]
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    def last_line(self) -> str | None:
        lines = [ln.strip() for ln in self.text.splitlines() if ln.strip()]
        return lines[-1] if lines else None


_TAIL = _Tail()


def quiet_other_ranks() -> None:
    """What ranks other than 0 would print: stdout to the null device,
    stderr kept for :func:`agree`."""
    if not is_writer():
        sys.stdout = open(os.devnull, "w")
        sys.stderr = _TAIL


def refusal(command: str, config=None, size: int | None = None) -> str | None:
    """Why ``command`` (with ``config``) cannot run on ``size`` ranks
    (default: as launched), or ``None`` when it can."""
    size = mpi_launch()[1] if size is None else size
    if size == 1:
        return None
    where = f"started on {size} MPI ranks (mpiexec -n {size})"
    if command != "run":
        return (f"{where}: granular-flow {command} runs in one process; allowed on several "
                f"ranks: granular-flow run --backend petsc (run it without mpiexec, or with -n 1)")
    if config is None:
        return None
    n, o, inc = config.numerics, config.output, config.inclination
    why = None
    if n.backend != "petsc":
        why = (f"--backend {n.backend} runs in one process; allowed on several ranks: "
               f"--backend petsc")
    elif n.solve_form == "dae":
        why = "--form dae runs in one process; allowed on several ranks: --form ode"
    elif inc.steps or inc.ramp:
        why = ("an angle schedule (--angle-step or --angle-ramp) runs in one process; allowed on "
               "several ranks: one constant angle")
    elif n.error_estimate:
        why = "--error-estimate runs in one process"
    elif n.reduce and config.params().mu_w == 0:
        why = ("walls without friction make the 1-D column, which runs in one process "
               "(--no-reduce keeps the 2-D channel)")
    return None if why is None else f"{where}: {why}"
