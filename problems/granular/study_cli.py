"""``granular-flow reference``, ``study``, ``budget`` and ``reproduce``: the
command-line side of :mod:`problems.granular.study`, :mod:`.budget` and
:mod:`.reproduce`."""
from __future__ import annotations

import json
import math
import sys

import mol
from mol.accuracy import ReferenceCache, plot, write_json

from . import budget, study, study_report
from . import converged as pde
from .arguments import config_of
from .errors import InputError
from .size_guard import check_size
from .output_folder import check_target, claim_out, folder_label
from .runner import _jsonable, _versions
from .validate import check_params

ADAPTIVE_METHODS = tuple(m for m in mol.METHODS if m not in mol.FIXED_STEP_METHODS)
#: The files each command writes into its --out folder (what --overwrite replaces).
STUDY_FILES = ("work_precision.csv", "work_precision.png", "work_precision_time.png",
               "work_precision.md", "work_precision.json")
BUDGET_FILES = ("error_budget.md", "error_budget.json")


def _cache(args) -> ReferenceCache:
    """The reference cache, its folder checked before anything is computed
    (it is created if missing; nothing in it is ever removed)."""
    path = args.cache or study.default_cache()
    check_target(path, "--cache")
    return ReferenceCache(path)


def _scene(args, scale: float = 1.0):
    """The command's scene from its flags, checked: ``(t_end, params)``
    (``scale``: the factor on the unknowns of the largest grid it builds)."""
    config = config_of(args)
    (params,) = check_params(config, [config.inclination.angle], scale=scale)
    return config.output.t_end, params


def reference_command(args, command) -> int:
    t_end, params = _scene(args, scale=1 if args.kind == "time" else 4)
    times = study.study_times(t_end)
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


def _check_study_args(args, t_end: float) -> tuple[list, list, list, list]:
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
    if not all(math.isfinite(d) and 0 < d <= t_end for d in dts):
        raise InputError(f"--dts {dts}: allowed values 0 < dt <= t-end ({t_end:g})")
    if args.repeats < 1:
        raise InputError(f"--repeats = {args.repeats} is invalid: allowed an integer >= 1")
    return adaptive, fixed, tolerances, dts


def _check_grids(args, params) -> list:
    """``--grids``: each spec parses (:func:`.study.grid_of`) and its system
    fits in memory; returns the specs."""
    specs = list(args.grids) if args.grids else list(study.GRIDS)
    for spec in specs:
        try:
            grid = study.grid_of(params, spec)
        except ValueError as exc:
            raise InputError(f"--grids: {exc}") from None
        check_size(grid, max_unknowns=args.max_unknowns,
                   labels=lambda dest, flag: "--grids " + spec)
    if len(set(specs)) != len(specs):
        raise InputError(f"--grids {' '.join(specs)}: a grid is given twice; allowed distinct grids")
    return specs


def study_command(args, command) -> int:
    t_end, params = _scene(args)
    adaptive, fixed, tolerances, dts = _check_study_args(args, t_end)
    specs = _check_grids(args, params)
    cache = _cache(args)
    with claim_out(args.out, overwrite=args.overwrite, names=STUDY_FILES,
                   default=f"study_theta_{folder_label(args.angle)}") as folder:
        return _study(args, t_end, command, params, specs, adaptive, fixed, tolerances, dts,
                      cache, folder)


def _study(args, t_end, command, params, specs, adaptive, fixed, tolerances, dts, cache,
           folder) -> int:
    out = folder.path
    times = study.study_times(t_end)

    def note(text):
        if not args.quiet:
            print(f"  {text}", file=sys.stderr, flush=True)

    converged = pde.converged(params, times, cache.directory / "converged", progress=note)
    uncertainty = {k: converged.relative_uncertainty(k) for k in study.KEYS}
    grids = study.prepare_grids(params, specs, times, cache, converged,
                                study.reference_rtol(tolerances), progress=note)

    def report(row):
        p = row.point
        err = (f"total Vs {row.error('total', 'Vs'):.2e} Q {row.error('total', 'Q'):.2e}, "
               f"time Vs {p.error('Vs'):.2e}") if p.ok else p.status
        note(f"{row.grid.spec:>10} {p.method:>10} {p.setting:<12} {p.seconds:8.3g} s  {err}")

    rows = study.run_study(grids, times, converged, adaptive=adaptive, fixed=fixed,
                           tolerances=tolerances, steps=dts, repeats=args.repeats,
                           progress=report)
    own = "x1" if "x1" in specs else None
    summary = study_report.summarise(rows, uncertainty, scene_grid=own)
    with folder.staged() as tmp:
        _write_study(args, command, params, grids, rows, summary, converged, uncertainty,
                     times, tmp)
    print(summary["headline_line"])
    print("\n".join(summary["lines"]))
    print("\n".join(summary["time_lines"]))
    print(f"outputs in {out}")
    return 0


def _write_study(args, command, params, grids, rows, summary, converged, uncertainty, times,
                 tmp) -> None:
    study_report.write_csv(rows, tmp / "work_precision.csv")
    title = (f"{params.angle_deg:g} deg, delta {params.delta:g}, t = 0..{times[-1]:g}, grids "
             + ", ".join(g.label for g in grids))
    study_report.plot_total(rows, tmp / "work_precision.png",
                            f"error against the converged PDE solution: {title}", uncertainty)
    own = next((g for g in grids if g.spec == "x1"), grids[0])
    plot([r.point for r in rows if r.grid is own], tmp / "work_precision_time.png",
         f"time-integration error alone on {own.label}: {params.angle_deg:g} deg", own.reference,
         key="Vs")
    fronts = {k: study_report.pareto(rows, k) for k in study.KEYS}
    front_lines = [f"- {k}: " + "; ".join(
        f"{r.point.method} {r.point.setting} on {r.grid.spec} ({r.point.seconds:.3g} s, "
        f"{r.error('total', k):.1e})" for r in fronts[k]) for k in study.KEYS]
    grid_lines = [f"| {g.spec} | {g.params.cells_y}x{g.params.cells_z} | {g.unknowns} | "
                  f"{g.space['Vs']:.2e} | {g.space['Q']:.2e} | {g.reference.how['rtol']:g} |"
                  for g in grids]
    (tmp / "work_precision.md").write_text(
        f"# Work-precision study: {title}\n\n"
        f"Generated by `{' '.join(command)}`.\n\n"
        "Three errors per run, each the largest relative error of Vs(t) or Q(t):\n\n"
        f"* **total**: against the converged solution of the PDE ({converged.source}; its own "
        f"relative uncertainty from t = {pde.ERROR_FROM:g}: Vs {uncertainty['Vs']:.1e}, "
        f"Q {uncertainty['Q']:.1e}), over the output times from t = {pde.ERROR_FROM:g};\n"
        "* **space**: the grid's time reference against the converged solution, over the same "
        "times (the grid's space error, regularisation included);\n"
        "* **time**: against the grid's time reference (CVODE, a decade below the tightest "
        "tolerance), over every output time "
        f"{', '.join(f'{t:g}' for t in times[1:])}: the time-integration error alone.\n\n"
        f"Solve time: minimum of up to {args.repeats} runs while a run takes < 2 s.\n\n"
        "## Grids\n\n| grid | cells | unknowns | space error Vs | space error Q | "
        "time reference rtol |\n|---|---|---|---|---|---|\n" + "\n".join(grid_lines) + "\n\n"
        "## The cheapest way to each target (total error)\n\n"
        + summary["headline_line"] + "\n\n" + "\n".join(summary["lines"]) + "\n\n"
        "## Pareto front (total error against solve time)\n\n" + "\n".join(front_lines)
        + "\n\n## Time integration alone\n\n" + ("\n".join(summary["time_lines"]) or "-")
        + "\n\n## Every run\n\n" + study_report.markdown_table(rows) + "\n")
    write_json([r.point for r in rows], own.reference, tmp / "work_precision.json",
               {"command": command, "scene": params.describe(), "times": list(times),
                "converged": {"source": converged.source, "relative_uncertainty": uncertainty,
                              "Vs": list(converged["Vs"]), "Q": list(converged["Q"])},
                "grids": [{"spec": g.spec, "cells": [g.params.cells_y, g.params.cells_z],
                           "unknowns": g.unknowns, "error_space": g.space,
                           "reference": {"how": g.reference.how,
                                         "estimated_error": g.reference.estimated_error}}
                          for g in grids],
                "rows": [{"grid": r.grid.spec, "method": r.point.method,
                          "setting": r.point.setting, "error_total": r.total}
                         for r in rows],
                "summary": {k: summary[k] for k in ("targets", "headline", "time_alone")},
                "versions": _versions()})


def budget_command(args, command) -> int:
    t_end, params = _scene(args, scale=4)     # the refined grid of its space part
    cache = _cache(args)
    with claim_out(args.out, overwrite=args.overwrite, names=BUDGET_FILES,
                   default=f"budget_theta_{folder_label(args.angle)}") as folder:
        return _budget(t_end, command, params, cache, folder)


def _budget(t_end, command, params, cache, folder) -> int:
    out = folder.path
    times = study.study_times(t_end)
    ref, _ = study.get_time_reference(params, times, cache)
    converged = pde.converged(params, times, cache.directory / "converged")
    result = budget.error_budget(params, times, ref, converged)
    title = (f"{params.angle_deg:g} deg, grid {params.cells_y}x{params.cells_z}, H = "
             f"{params.H:g} d, delta = eps = {params.delta:g}, t = 0..{t_end:g}")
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
