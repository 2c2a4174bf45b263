"""``granular-flow ensemble``: many runs over a sample of the model's
parameters (:mod:`~..app.ensemble_design`), each in a folder of its own,
with the ensemble's table and first-order sensitivities
(:mod:`~..app.ensemble_run`)."""
from __future__ import annotations

import sys

from ..errors import InputError
from .arguments import config_of


def add_ensemble_parser(sub, grouped, add_out_args, add_model_args, add_executor_arg) -> None:
    """The ``ensemble`` subcommand's flags (the run's model and numerics
    flags, the sample's, the executor's)."""
    from ..app.ensemble_design import DESIGNS, PARAMETERS

    ens = grouped(sub.add_parser("ensemble", help="many runs over a sample of mu_w, mu_s, mu_2, "
                                                  "I0 and the angle, with sensitivities"))
    ens.add_argument("--vary", action="append", default=None, metavar="NAME=LOW:HIGH",
                     help=f"a parameter that varies between two bounds, repeatable; NAME one of "
                          f"{', '.join(PARAMETERS)} (each within the range run allows)")
    ens.add_argument("--design", choices=DESIGNS, default="lhs",
                     help="lhs: a Latin hypercube of --samples members (default); random: "
                          "--samples uniform members; grid: --levels values per parameter")
    ens.add_argument("--samples", type=int, default=16, metavar="N",
                     help="members of lhs and random (default 16)")
    ens.add_argument("--levels", type=int, default=3, metavar="N",
                     help="values per parameter of grid, from LOW to HIGH (default 3)")
    ens.add_argument("--seed", type=int, default=0, help="seed of lhs and random (default 0)")
    ens.add_argument("--angle", type=float, default=None,
                     help="inclination in degrees, in (0, 90), when it does not vary")
    ens.add_argument("--jobs", type=int, default=1, help="parallel processes (default 1)")
    add_executor_arg(ens)
    add_out_args(ens, "a new folder ensemble here")
    add_model_args(ens)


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
                             quiet=args.quiet)
    return status
