"""``granular-flow run``: one angle (or one inclination history) into a new
output folder; and the input layer it shares with ``sweep``."""
from __future__ import annotations

import sys

from ..errors import InputError
from ..app import ranks
from ..app.output_folder import claim_out, folder_label
from ..app.solver_log import SolverLog
from ..app.validate import Checked, check_run
from .arguments import config_of


def check_inputs(args) -> Checked:
    """The input layer of ``run`` and ``sweep``: the scene file under the
    flags given, then every check.  Returns the checked configuration and
    the parameters at each angle, or raises :class:`InputError`; nothing is
    written."""
    config = config_of(args)
    if args.command == "run":
        return check_run(config)
    angles = list(args.angles)
    if args.jobs < 1:
        raise InputError(f"--jobs = {args.jobs} is invalid: allowed an integer >= 1")
    twice = sorted({a for a in angles if angles.count(a) > 1})
    if twice:
        raise InputError(f"--angles {' '.join(f'{a!r}' for a in twice)} given twice: "
                         f"allowed distinct angles (each has a folder of its own)")
    return check_run(config, angles, sweep=True)


def run_command(args, command: list[str]) -> int:
    """Check, claim the folder, run; raises :class:`InputError` before
    anything is written."""
    from ..app.run_command import exit_status_of, report_run, run_one

    from ..app.initial import check_outside
    from ..app.output_folder import RUN_RECORD, run_files

    checked = check_inputs(args)
    config = checked.config
    check_outside(config, args.out, config.label)
    why = ranks.refusal("run", config)
    if why is not None:
        raise InputError(why)
    ranks.checkpoint()          # every rank checked its inputs before rank 0 creates anything
    if ranks.is_writer():
        folder = claim_out(args.out, overwrite=args.overwrite, names=run_files(
            config.output.plot_format), record=RUN_RECORD,
            default=config.name or f"theta_{folder_label(config.inclination.angle)}")
        if ranks.mpi_launch()[1] > 1:
            from ..app.rank_guard import start

            # a rank killed outright takes rank 0 with it: the watcher then
            # finishes run.json and removes the lock (rank_guard's docstring)
            start(folder.path)
    else:
        folder = _NoFolder()
    aborted = None
    with folder:
        folder.clear_known()
        try:
            with SolverLog(folder.path, petsc=[config.numerics.petsc]):
                outcome = run_one(config, checked.accuracy, folder.path, command,
                                  progress=not args.quiet and sys.stderr.isatty(),
                                  comm=ranks.world())
        except KeyboardInterrupt as exc:
            aborted = exc
    if aborted is not None:
        # said once the folder is released: a folder this run created and
        # left empty is gone by then, and is not named as holding anything
        print(f"granular-flow: aborted; {_kept(folder.path)}", file=sys.stderr)
        return exit_status_of(aborted)
    return report_run(folder.path, outcome)


def _kept(path) -> str:
    """What an aborted run leaves, in words: only what exists."""
    import os

    try:
        names = sorted(n for n in os.listdir(path) if not n.startswith("."))
    except (OSError, TypeError):
        names = []
    if not names:
        return "nothing was written (aborted before the first output)"
    return f"outputs up to there kept in {path} ({', '.join(names)})"


class _NoFolder:
    """The output folder of a rank other than 0 under mpiexec: none."""

    path = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> bool:
        return False

    def clear_known(self) -> list:
        return []
