"""``granular-flow reference``, ``study``, ``budget`` and ``reproduce``: the
command-line side of :mod:`problems.granular.study`, :mod:`.budget` and
:mod:`.reproduce`."""
from __future__ import annotations

import json
import math
import sys

import mol
from mol.accuracy import (ReferenceCache, fastest_within, markdown_table, plot, write_csv,
                          write_json)

from . import budget, study
from .cli import InputError, scene_params
from .output_folder import check_target, claim_out, folder_label
from .runner import _jsonable, _versions

#: Target errors of the study's summary (max relative error of Vs).
TARGETS = (1e-3, 1e-4)
ADAPTIVE_METHODS = tuple(m for m in mol.METHODS if m not in mol.FIXED_STEP_METHODS)
#: The files each command writes into its --out folder (what --overwrite replaces).
STUDY_FILES = ("work_precision.csv", "work_precision.png", "work_precision.md",
               "work_precision.json")
BUDGET_FILES = ("error_budget.md", "error_budget.json")


def _cache(args) -> ReferenceCache:
    """The reference cache, its folder checked before anything is computed
    (it is created if missing; nothing in it is ever removed)."""
    path = args.cache or study.default_cache()
    check_target(path, "--cache")
    return ReferenceCache(path)


def reference_command(args, command) -> int:
    (params,) = scene_params(args, [args.angle], scale=1 if args.kind == "time" else 4)
    times = study.study_times(args.t_end)
    cache = _cache(args)
    ref, cached = study.get_time_reference(params, times, cache)
    print(f"time reference (CVODE rtol {ref.how['rtol']:g}, checked at {ref.how['check_rtol']:g}"
          f"{', cached' if cached else ''}): estimated error Vs {ref.estimated_error['Vs']:.1e}, "
          f"Q {ref.estimated_error['Q']:.1e}")
    if args.kind in ("refinement", "both"):
        fine, cached = study.get_refinement_reference(params, times, cache)
        print(f"refinement reference (grid {fine.how['grid']}, delta {fine.how['delta']:g}, "
              f"eps {fine.how['eps']:g}{', cached' if cached else ''}): space + "
              f"regularisation error of the scene Vs {fine.estimated_error['Vs']:.1e}, "
              f"Q {fine.estimated_error['Q']:.1e}")
    print(f"cache: {cache.directory}")
    return 0


def _check_adaptive(flag: str, spec: str) -> None:
    """``spec`` (``name``, or ``petsc:OPTIONS`` with ``--methods``) must name
    an adaptive method; PETSc's options are checked by PETSc itself where it
    is installed (where it is not, the study reports the method unavailable)."""
    method, colon, petsc = spec.partition(":")
    if method not in ADAPTIVE_METHODS:
        raise InputError(f"{flag} {spec!r} is not an adaptive method: allowed "
                         f"{', '.join(ADAPTIVE_METHODS)}"
                         + (" (petsc:OPTIONS for PETSc options)" if flag == "--methods" else ""))
    if colon and (method != "petsc" or flag != "--methods"):
        raise InputError(f"{flag} {spec!r}: only petsc takes :OPTIONS; allowed "
                         f"{', '.join(ADAPTIVE_METHODS)}"
                         + (" or petsc:OPTIONS" if flag == "--methods" else ""))
    if colon and study.available(spec):
        try:
            mol.check_options("petsc", {"petsc": petsc})
        except mol.UnknownOptionError as exc:
            raise InputError(f"{flag} {spec!r}: {exc}") from None


def _check_study_args(args) -> tuple[list, list, list, list]:
    adaptive = list(args.methods) if args.methods is not None else list(study.ADAPTIVE)
    fixed = list(args.fixed) if args.fixed is not None else list(study.FIXED)
    for spec in adaptive:
        _check_adaptive("--methods", spec)
    for name in fixed:
        if name not in mol.FIXED_STEP_METHODS:
            raise InputError(f"--fixed {name!r} is not a fixed-step method: allowed "
                             f"{', '.join(mol.FIXED_STEP_METHODS)}")
    tolerances = list(args.tolerances or study.TOLERANCES)
    if not all(0 < t < 1 for t in tolerances):
        raise InputError(f"--tolerances {tolerances}: allowed values 0 < rtol < 1")
    dts = list(args.dts or study.STEPS)
    if not all(math.isfinite(d) and 0 < d <= args.t_end for d in dts):
        raise InputError(f"--dts {dts}: allowed values 0 < dt <= t-end ({args.t_end:g})")
    if args.repeats < 1:
        raise InputError(f"--repeats = {args.repeats} is invalid: allowed an integer >= 1")
    return adaptive, fixed, tolerances, dts


def study_command(args, command) -> int:
    (params,) = scene_params(args, [args.angle])
    adaptive, fixed, tolerances, dts = _check_study_args(args)
    cache = _cache(args)
    with claim_out(args.out, overwrite=args.overwrite, names=STUDY_FILES,
                   default=f"study_theta_{folder_label(args.angle)}") as folder:
        return _study(args, command, params, adaptive, fixed, tolerances, dts, cache, folder)


def _study(args, command, params, adaptive, fixed, tolerances, dts, cache, folder) -> int:
    out = folder.path
    times = study.study_times(args.t_end)
    ref, cached = study.get_time_reference(params, times, cache)

    def report(point):
        if not args.quiet:
            err = f"err Vs {point.error('Vs'):.2e}" if point.ok else point.status
            print(f"  {point.method:>10} {point.setting:<12} {point.seconds:8.3g} s  {err}",
                  file=sys.stderr, flush=True)

    points = study.run_study(params, times, ref, adaptive=adaptive, fixed=fixed,
                             tolerances=tolerances, steps=dts, repeats=args.repeats,
                             progress=report)
    summary = summarise(points)
    with folder.staged() as tmp:
        _write_study(args, command, params, points, summary, ref, times, tmp)
    print("\n".join(summary["lines"]))
    print(f"outputs in {out}")
    return 0


def _write_study(args, command, params, points, summary, ref, times, tmp) -> None:
    write_csv(points, tmp / "work_precision.csv")
    title = (f"{params.angle_deg:g} deg, grid {params.cells_y}x{params.cells_z}, "
             f"delta {params.delta:g}, t = 0..{args.t_end:g}")
    plot(points, tmp / "work_precision.png", f"time-integration error alone: {title}", ref)
    (tmp / "work_precision.md").write_text(
        f"# Work-precision study: {title}\n\n"
        f"Every error here is the time-integration error alone, on this grid (not the error "
        f"against the converged PDE solution). Error: max over the output times {', '.join(f'{t:g}' for t in times[1:])} of the "
        f"relative error against the time reference (CVODE rtol {ref.how['rtol']:g}, "
        f"estimated error Vs {ref.estimated_error['Vs']:.1e}); rms: the root mean square of "
        f"the same. Solve time: minimum of up to {args.repeats} runs while a run takes < 2 s.\n\n"
        + "\n".join(summary["lines"]) + "\n\n" + markdown_table(points) + "\n")
    write_json(points, ref, tmp / "work_precision.json",
               {"command": command, "scene": params.describe(), "times": list(times),
                "summary": summary["targets"], "versions": _versions()})


def summarise(points) -> dict:
    """For each target error of Vs: the fastest adaptive and fixed-step
    settings that reach it, and the ratio of their times."""
    lines, targets = [], {}
    for target in TARGETS:
        best = {kind: fastest_within(points, target, fixed=kind) for kind in (False, True)}
        entry = {}
        for kind, p in best.items():
            label = "fixed-step" if kind else "adaptive"
            entry[label] = None if p is None else {"method": p.method, "setting": p.setting,
                                                   "seconds": p.seconds,
                                                   "error_Vs": p.error("Vs")}
        a, f = best[False], best[True]
        ratio = f.seconds / a.seconds if a and f else None
        entry["ratio_fixed_over_adaptive"] = ratio
        targets[f"{target:g}"] = entry
        describe = lambda p: "none reaches it" if p is None else (  # noqa: E731
            f"{p.method} {p.setting}, {p.seconds:.3g} s (error {p.error('Vs'):.1e})")
        lines.append(f"- time integration alone, target error {target:g} in Vs: fastest adaptive {describe(a)}; fastest "
                     f"fixed-step {describe(f)}"
                     + (f"; ratio {ratio:.1f}" if ratio else ""))
    return {"lines": lines, "targets": targets}




def budget_command(args, command) -> int:
    (params,) = scene_params(args, [args.angle], scale=4)     # the refined grid of its space part
    cache = _cache(args)
    with claim_out(args.out, overwrite=args.overwrite, names=BUDGET_FILES,
                   default=f"budget_theta_{folder_label(args.angle)}") as folder:
        return _budget(args, command, params, cache, folder)


def _budget(args, command, params, cache, folder) -> int:
    out = folder.path
    times = study.study_times(args.t_end)
    ref, _ = study.get_time_reference(params, times, cache)
    result = budget.error_budget(params, times, ref)
    title = (f"{params.angle_deg:g} deg, grid {params.cells_y}x{params.cells_z}, H = "
             f"{params.H:g} d, delta = eps = {params.delta:g}, t = 0..{args.t_end:g}")
    table = budget.markdown(result, params)
    with folder.staged() as tmp:
        (tmp / "error_budget.md").write_text(
            f"# Error budget: {title}\n\nError: max over the output times "
            f"{', '.join(f'{t:g}' for t in times[1:])} of the relative error.\n\n{table}\n")
        (tmp / "error_budget.json").write_text(json.dumps(
            {"command": command, "scene": params.describe(), "times": list(times),
             "budget": _jsonable(result), "versions": _versions()},
            indent=2, default=str) + "\n")
    print(table)
    print(f"outputs in {out}")
    return 0


def reproduce_command(args, command) -> int:
    from . import reproduce

    _check_adaptive("--backend", args.backend)
    if args.spacing is not None:
        spacing = args.spacing
    else:
        spacing = reproduce.QUICK_SPACING_D if args.quick else reproduce.DEFAULT_SPACING_D
    if spacing is not None and not (math.isfinite(spacing) and 0.01 <= spacing <= 5):
        raise InputError(f"--spacing = {spacing!r} is invalid: allowed 0.01 <= spacing <= 5 (d)")
    with claim_out(args.out, overwrite=args.overwrite, names=(),
                   default="reproduce") as folder:
        return _reproduce(args, command, spacing, folder)


def _reproduce(args, command, spacing, folder) -> int:
    from . import reproduce

    def report(angle, run):
        if not args.quiet:
            sol = run.solution
            print(f"  {angle:g} deg: {run.params.cells_y}x{run.params.cells_z} cells, "
                  f"{sol.message}, {sol.stats.wall_time:.1f} s", file=sys.stderr, flush=True)

    runs = reproduce.run_all(spacing, args.backend, progress=report)
    failed = [a for a, r in runs.items() if not r.solution.success]
    if failed:
        for a in failed:
            print(f"granular-flow: the run at {a:g} deg failed: {runs[a].solution.message}",
                  file=sys.stderr)
        return 1
    out = folder.path
    with folder.staged() as tmp:
        items = _write_reproduce(args, command, spacing, runs, tmp)
    for j, item in enumerate(items, 1):
        print(f"claim {j}: {'holds' if item['holds'] else 'does NOT hold'}: {item['claim']}")
    print(f"outputs in {out}")
    return 0


def _write_reproduce(args, command, spacing, runs, tmp) -> list:
    from . import reproduce
    from .reproduce_plots import all_figures

    figures = all_figures(runs, tmp)
    items = reproduce.claims(runs)
    header = (f"Generated by `{' '.join(command)}` from the model runs of this folder: "
              f"grid {'the default graded grid' if spacing is None else f'spacing {spacing:g} d'}, "
              f"delta = eps = {runs[26.1].params.delta:g}, "
              f"{args.backend} at rtol 1e-6, from rest to t = {reproduce.T_END:g} sqrt(d/g), "
              f"then the steady state by Newton. Units: d, sqrt(d/g) "
              f"({reproduce.TIME_UNIT_S * 1e3:.2f} ms), sqrt(g d).")
    (tmp / "paper_claims.md").write_text(reproduce.claims_markdown(items, header))
    (tmp / "reproduce.json").write_text(json.dumps({
        "command": command, "spacing_d": spacing, "backend": args.backend,
        "claims": items, "figures": figures,
        "runs": {f"{a:g}": {"scene": r.params.describe(), "success": r.solution.success,
                            "message": r.solution.message, "stats": r.solution.stats.as_dict(),
                            "steady_converged": r.steady_converged}
                 for a, r in runs.items()},
        "versions": _versions()}, indent=2, default=str) + "\n")
    return items
