"""The ``granular-flow`` command line: one module per subcommand (``run``,
``sweep``, ``ensemble``, ``reference``, ``study``, ``budget``, ``reproduce``, ``stress``,
``fit``, ``scenes``), the parser in :mod:`.arguments`.  The top layer of the
application: it calls the run path (:mod:`..app`) and the studies
(:mod:`..studies`), and neither imports it.  ``python -m
problems.granular.cli`` is the ``granular-flow`` program
(:mod:`.__main__`, :func:`problems.granular.entry.entry`).

Exit status: 0 done, 1 the integration failed (partial outputs are written and
say so), 2 bad input (nothing is written).
"""
from __future__ import annotations

import sys

from ..errors import InputError
from ..app.ranks import mpi_launch, refusal

__all__ = ["PAPER_ANGLES", "InputError", "build_parser", "check_inputs", "main", "mpi_launch"]


def __getattr__(name):
    # the parser imports mol and numpy: loaded when first used, so that
    # ``python -m problems.granular.cli`` reaches the program's entry
    # (which sets the environment numpy reads on import) before them
    if name in ("PAPER_ANGLES", "build_parser"):
        from . import arguments
        return getattr(arguments, name)
    if name == "check_inputs":
        from .run import check_inputs
        return check_inputs
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _refuse_many_ranks(why: str) -> int:
    """A command that runs in one process, started on several ranks: one
    message (from rank 0), exit 2 on every rank, nothing written."""
    print(f"granular-flow: error: {why}", file=sys.stderr)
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
    when it runs (the studies load scipy and the solver library, which a bad input need
    not wait for)."""
    if command == "run":
        from .run import run_command as handler
    elif command == "sweep":
        from .sweep import sweep_command as handler
    elif command == "ensemble":
        from .ensemble import ensemble_command as handler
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
    elif command == "fit":
        from .fit import fit_command as handler
    else:
        from .scenes import scenes_command as handler
    return handler


def main(argv=None) -> int:
    from .arguments import build_parser

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args, unknown = parser.parse_known_args(_attach_petsc_value(argv))
    if unknown:
        # named by the subcommand's parser, so that the help it points to is its own
        parser.subcommands.get(args.command, parser).error(
            f"unrecognized arguments: {' '.join(unknown)}")
    if str(getattr(args, "executor", None) or "").strip() == "mpi":
        # the first rank of an MPI pool of independent runs (python -m
        # mpi4py.futures): the runs go to the other ranks, each alone
        from ..app.ranks import run_alone

        run_alone()
    why = refusal(args.command)
    if why is not None:
        return _refuse_many_ranks(why)
    try:
        return _handler(args.command)(args, ["granular-flow"] + argv)
    except InputError as exc:
        # the message and where the subcommand's help is; exit status 2, nothing written
        parser.subcommands.get(args.command, parser).error(str(exc))
