"""``granular-flow fit``: the friction coefficients fitted to measured flow
rates or time series, with their uncertainty (docs/fit.md;
:func:`..studies.fit.fit` does the work)."""
from __future__ import annotations

import sys

from ..app.config import FIELD_OF
from ..errors import InputError
from .arguments import AUTO


def fit_command(args, command: list[str]) -> int:
    """Check everything, claim the folder, fit; raises :class:`InputError`
    before anything is written.  Exit 0 done, 1 a run of the fit failed,
    130 (or 128 + the signal) interrupted with the iterations so far kept."""
    from ..studies.fit import _float, _interval, fit, parse_pairs
    from ..studies.fit_model import FitRunFailed
    from ..studies.fit_report import say_result

    if args.jobs < 1:
        raise InputError(f"--jobs = {args.jobs} is invalid: allowed an integer >= 1")
    if args.max_evaluations < 1:
        raise InputError(f"--max-evaluations = {args.max_evaluations} is invalid: allowed an "
                         f"integer >= 1")
    overrides = {}
    for dest in FIELD_OF:
        value = getattr(args, dest, None)
        if value is None or dest in ("scene_name", "scene_description"):
            continue
        if dest == "depth" and value == AUTO:
            continue
        overrides[dest] = value
    bounds = parse_pairs(args.bounds, "--bounds", _interval)
    start = parse_pairs(args.start, "--start", _float)
    from contextlib import nullcontext

    from ..app.executor import open_executor, parse_executor
    from ..app.sweep_run import _idle_worker_ignores_signals

    # without --executor and with --jobs 1 the runs are made in this process;
    # else on the executor (a bad spec, or a cluster that does not answer, is
    # refused here, before anything is written); a local pool's processes are
    # spawned and ignore Ctrl-C between runs: the fit's own process handles it
    spec = parse_executor(args.executor, args.jobs) \
        if args.executor is not None or args.jobs > 1 else None
    where = nullcontext() if spec is None else open_executor(
        spec, initializer=_idle_worker_ignores_signals)
    with where as executor:
        try:
            result = fit(args.data, args.params, scene=args.scene, bounds=bounds, start=start,
                         units=args.units, out=args.out, overwrite=args.overwrite,
                         resume=args.resume, executor=executor,
                         progress=not args.quiet, max_evaluations=args.max_evaluations,
                         command=command, default_out="fit", jacobian=args.jacobian,
                         **overrides)
        except KeyboardInterrupt as exc:
            print(f"granular-flow: interrupted; {_kept(exc)}", file=sys.stderr)
            return 130
        except FitRunFailed as exc:
            print(f"granular-flow: fit stopped: {exc}; {_kept(exc)}", file=sys.stderr)
            return 1
    say_result(result, result.out)
    return 0


def _kept(exc) -> str:
    """What a stopped fit kept, and how to continue it."""
    out = getattr(exc, "fit_out", None)
    if out is None:
        return "nothing was written"
    return (f"the iterations so far are kept in {out} (fit.json, evaluations.jsonl); "
            f"granular-flow fit ... --out {out} --resume continues")
