"""``granular-flow ensemble``: many runs over a sample of the model's
parameters (:mod:`~..app.ensemble_design`), each in a folder of its own,
with the ensemble's table and first-order sensitivities
(:mod:`~..app.ensemble_run`)."""
from __future__ import annotations

import sys

from ..errors import InputError
from .arguments import config_of


def ensemble_command(args, command: list[str]) -> int:
    """Check the sample and every member, then run them; raises
    :class:`InputError` before anything is written."""
    from ..app.ensemble_design import PARAMETERS, check_ensemble, make_design
    from ..app.ensemble_run import run_ensemble
    from ..app.executor import parse_executor

    design = make_design(args.vary, args.design, args.samples, args.levels, args.seed)
    for name in design.names:
        if getattr(args, name, None) is not None:
            raise InputError(f"--vary {name}=... and {PARAMETERS[name]}: allowed one of them "
                             f"(a parameter varies or is fixed)")
    parse_executor(args.executor, args.jobs)
    checked = check_ensemble(config_of(args), design)
    status, _ = run_ensemble(checked, args.out, args.overwrite, command, executor=args.executor,
                             jobs=args.jobs, progress=not args.quiet and sys.stderr.isatty(),
                             quiet=args.quiet, resume=args.resume,
                             rerun_failed=args.rerun_failed)
    return status
