"""The ``granular-flow`` command line: one module per subcommand (``run``,
``sweep``, ``reference``, ``study``, ``budget``, ``reproduce``, ``stress``,
``scenes``), the parser in :mod:`.arguments`.

Exit status: 0 done, 1 the integration failed (partial outputs are written and
say so), 2 bad input (nothing is written).
"""
from __future__ import annotations

import sys

from ...errors import InputError
from .arguments import PAPER_ANGLES, build_parser
from .run import check_inputs

__all__ = ["PAPER_ANGLES", "InputError", "build_parser", "check_inputs", "main"]


#: Environment variables in which the MPI launchers (MPICH's Hydra, Open MPI)
#: give a process its rank and the number of ranks.
MPI_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "MPI_LOCALNRANKS")
MPI_RANK_VARIABLES = ("PMI_RANK", "OMPI_COMM_WORLD_RANK", "MPI_LOCALRANKID")


def mpi_launch() -> tuple[int, int]:
    """``(rank, size)`` of this process as the MPI launcher started it
    (``(0, 1)`` without one), read before anything imports MPI."""
    import os

    def first(names):
        for name in names:
            value = os.environ.get(name, "")
            if value.isdigit():
                return int(value)
        return None

    size, rank = first(MPI_SIZE_VARIABLES), first(MPI_RANK_VARIABLES)
    return (rank or 0), (size or 1)


def _refuse_many_ranks(size: int, rank: int) -> int:
    """Every command runs in one process: under ``mpiexec -n N`` (N > 1) each
    rank would repeat the whole command into the same folder.  One message
    (from rank 0), exit 2 on every rank, nothing written."""
    if rank == 0:
        print(f"granular-flow: error: started on {size} MPI ranks (mpiexec -n {size}): every "
              f"command runs in one process, so each rank would repeat the whole run into "
              f"the same folder; allowed one process (run it without mpiexec, or with "
              f"-n 1)", file=sys.stderr)
    return 2


def _attach_petsc_value(argv: list[str]) -> list[str]:
    """``--petsc "-ts_type rosw"`` -> ``--petsc=-ts_type rosw``: argparse would
    take a value that starts with '-' for an option of its own."""
    out, it = [], iter(argv)
    for arg in it:
        value = next(it, None) if arg == "--petsc" else None
        out.append(arg if value is None else f"--petsc={value}")
    return out


def _handler(command: str):
    """The subcommand's function ``(args, command) -> exit status``, imported
    when it runs (the studies load numba and scipy, which a bad input need
    not wait for)."""
    if command == "run":
        from .run import run_command as handler
    elif command == "sweep":
        from .sweep import sweep_command as handler
    elif command == "reference":
        from .reference import reference_command as handler
    elif command == "study":
        from .study import study_command as handler
    elif command == "budget":
        from .budget import budget_command as handler
    elif command == "reproduce":
        from .reproduce import reproduce_command as handler
    elif command == "stress":
        from .stress import stress_command as handler
    else:
        from .scenes import scenes_command as handler
    return handler


def main(argv=None) -> int:
    rank, size = mpi_launch()
    if size > 1:
        return _refuse_many_ranks(size, rank)
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(_attach_petsc_value(argv))
    try:
        return _handler(args.command)(args, ["granular-flow"] + argv)
    except InputError as exc:
        # the subcommand's usage with the message; exit status 2, nothing written
        parser.subcommands.get(args.command, parser).error(str(exc))
