"""``granular-flow sweep``: several angles, each a run of its own in a
folder of its own, plotted together."""
from __future__ import annotations

import sys

from .run import check_inputs


def sweep_command(args, command: list[str]) -> int:
    """Check every angle, then run them (:func:`~..sweep_run.run_sweep`);
    raises :class:`InputError` before anything is written."""
    from ..app.sweep_run import run_sweep

    from ..app.executor import parse_executor

    checked = check_inputs(args)
    parse_executor(args.executor, args.jobs)        # a bad spec: refused before anything is written
    return run_sweep(checked, args.out, args.overwrite, args.jobs, command,
                     progress=not args.quiet and sys.stderr.isatty(), quiet=args.quiet,
                     executor=args.executor)
