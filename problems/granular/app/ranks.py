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


def mpi_launch() -> tuple[int, int]:
    """``(rank, size)`` of this process as the MPI launcher started it
    (``(0, 1)`` without one), read before anything imports MPI."""
    def first(names):
        for name in names:
            value = os.environ.get(name, "")
            if value.isdigit():
                return int(value)
        return None

    size, rank = first(MPI_SIZE_VARIABLES), first(MPI_RANK_VARIABLES)
    return (rank or 0), (size or 1)


class RanksStopped(Exception):
    """Another rank failed; this one ends with ``status``, saying nothing."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


_settled = []         # an agreement on a failure was reached: no more agreements


def agree(status: int) -> int:
    """The largest exit status over the ranks (``status`` itself in one
    process).  Collective: every rank calls it the same number of times."""
    rank, size = mpi_launch()
    if size == 1 or _settled:
        return status
    try:
        from mpi4py import MPI
    except ImportError:        # no MPI here: nothing ran on several ranks to agree on
        return status

    worst = int(MPI.COMM_WORLD.allreduce(int(status), op=MPI.MAX))
    if worst:
        _settled.append(worst)
    return worst


def checkpoint() -> None:
    """Agree that every rank is well so far; raises :class:`RanksStopped`
    on the others' failure."""
    worst = agree(0)
    if worst:
        raise RanksStopped(worst)


def world():
    """The communicator a run under ``mpiexec -n N`` shares (``None`` in
    one process)."""
    if mpi_launch()[1] == 1:
        return None
    from mpi4py import MPI

    return MPI.COMM_WORLD


def is_writer() -> bool:
    """Whether this process writes the outputs and speaks (rank 0)."""
    return mpi_launch()[0] == 0


def quiet_other_ranks() -> None:
    """Send what ranks other than 0 would print to the null device."""
    if not is_writer():
        sink = open(os.devnull, "w")
        sys.stdout = sink
        sys.stderr = sink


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
    elif o.fields != "none":
        why = "--fields (the whole field V(y, z)) is written by runs in one process"
    return None if why is None else f"{where}: {why}"
