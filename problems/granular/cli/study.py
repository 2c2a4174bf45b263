"""``granular-flow study``: the work-precision study of a scene, error
against run time per method, grid and tolerance (times in sqrt(d/g))."""
from __future__ import annotations

import math
import sys

import mol
from mol.accuracy import plot, write_json

from ..app.provenance import generated_by
from ..errors import InputError
from ..studies import converged as pde
from ..studies import study, study_report
from ..app.output_folder import LOG_NAME, claim_out, folder_label, record_of
from ..app.runner import _versions
from ..app.run_command import Aborted
from ..app.size_guard import check_size
from ..app.solver_log import SolverLog, petsc_of_methods
from .common import cache_of, cache_writes, check_adaptive, checked_scene

#: The files the command writes into its --out folder (what --overwrite replaces).
STUDY_FILES = ("work_precision.csv", "work_precision.png", "work_precision_time.png",
               "work_precision.md", "work_precision.json")
#: The study's record: ``"files"`` lists what a later --overwrite may replace.
STUDY_RECORD = "work_precision.json"


def _check_study_args(args, t_end: float) -> tuple[list, list, list, list]:
    adaptive = list(args.methods) if args.methods is not None else list(study.ADAPTIVE)
    fixed = list(args.fixed) if args.fixed is not None else list(study.FIXED)
    for spec in adaptive:
        check_adaptive("--methods", spec, named=args.methods is not None)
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
    t_end, params = checked_scene(args)
    adaptive, fixed, tolerances, dts = _check_study_args(args, t_end)
    specs = _check_grids(args, params)
    cache = cache_of(args)
    with claim_out(args.out, overwrite=args.overwrite, names=(*STUDY_FILES, LOG_NAME),
                   record=STUDY_RECORD,
                   default=f"study_theta_{folder_label(args.angle)}") as folder, \
            SolverLog(folder.path, petsc=petsc_of_methods(adaptive), replace=args.overwrite), \
            cache_writes(cache):
        return _study(args, t_end, command, params, specs, adaptive, fixed, tolerances, dts,
                      cache, folder)


def _study(args, t_end, command, params, specs, adaptive, fixed, tolerances, dts, cache,
           folder) -> int:
    from ..studies import durations
    from ..app.long_run import Progress, RowSignals, announce, exit_of, interrupted_words

    out = folder.path
    times = study.study_times(t_end)
    ref_rtol = study.reference_rtol(tolerances)
    estimate, row_seconds, _ = durations.study(
        params, specs, times, cache, adaptive=adaptive, fixed=fixed, tolerances=tolerances,
        dts=dts, repeats=args.repeats, ref_rtol=ref_rtol)
    progress = Progress(row_seconds, quiet=args.quiet, what="run")

    def note(text):
        if not args.quiet:
            print(f"  {text}", file=sys.stderr, flush=True)

    grids, rows, converged = [], [], None
    with RowSignals() as signals:
        def report(row):
            if signals.received is not None:   # cut short by the signal: not a finished row
                raise Aborted(signals.received)
            rows.append(row)
            p = row.point
            err = (f"total Vs {row.error('total', 'Vs'):.2e} Q {row.error('total', 'Q'):.2e}, "
                   f"time Vs {p.error('Vs'):.2e}") if p.ok else p.status
            progress.step(f"{row.grid.spec:>10} {p.method:>10} {p.setting:<12} "
                          f"{p.seconds:8.3g} s  {err}")

        try:
            # after the handlers are in place: a signal from here on keeps what finished
            announce("study", estimate)
            converged = pde.converged(params, times, cache.directory / "converged",
                                      progress=note)
            uncertainty = {k: converged.relative_uncertainty(k) for k in study.KEYS}
            grids = study.prepare_grids(params, specs, times, cache, converged, ref_rtol,
                                        progress=note)
            progress.begin()
            study.run_study(grids, times, converged, adaptive=adaptive, fixed=fixed,
                            tolerances=tolerances, steps=dts, repeats=args.repeats,
                            progress=report)
        except BaseException as exc:
            # a signal's exception may reach here wrapped by compiled code
            if signals.received is None and not isinstance(exc, KeyboardInterrupt):
                raise
            signum = signals.received or getattr(exc, "signum", None)
            with signals.deferred():
                return _interrupted(args, command, params, grids, rows, converged, times,
                                    folder, signum, progress.total)
        with signals.deferred():
            summary = _summarise(rows, uncertainty, specs)
            with folder.staged() as tmp:
                _write_study(args, command, params, grids, rows, summary, converged,
                             uncertainty, times, tmp)
    print(summary["headline_line"])
    print("\n".join(summary["lines"]))
    print("\n".join(summary["time_lines"]))
    print(f"outputs in {out}")
    if signals.received is not None:
        print(f"granular-flow: {interrupted_words(signals.received)} while the tables were "
              f"written: every run had finished; outputs in {out}", file=sys.stderr)
        return exit_of(signals.received)
    return 0


def _summarise(rows, uncertainty, specs) -> dict:
    own = "x1" if "x1" in specs and any(r.grid.spec == "x1" for r in rows) else None
    return study_report.summarise(rows, uncertainty, scene_grid=own)


def _interrupted(args, command, params, grids, rows, converged, times, folder, signum,
                 planned) -> int:
    """The tables of the runs that finished before ``signum``, marked as
    interrupted; nothing is written when none had."""
    from ..app.long_run import exit_of, interrupted_words

    what = interrupted_words(signum)
    if not rows:
        print(f"granular-flow: interrupted ({what}) before the first run finished; nothing "
              f"was kept", file=sys.stderr)
        return exit_of(signum)
    uncertainty = {k: converged.relative_uncertainty(k) for k in study.KEYS}
    done = [g for g in grids if any(r.grid is g for r in rows)]
    summary = _summarise(rows, uncertainty, [g.spec for g in done])
    state = {"state": "interrupted", "signal": what, "runs_finished": len(rows),
             "runs_planned": planned}
    with folder.staged() as tmp:
        _write_study(args, command, params, done, rows, summary, converged, uncertainty,
                     times, tmp, state=state)
    print(f"granular-flow: interrupted ({what}) after {len(rows)} of {planned} runs; kept "
          f"the finished runs and their tables ({', '.join(STUDY_FILES)}) in {folder.path}",
          file=sys.stderr)
    return exit_of(signum)


def _write_study(args, command, params, grids, rows, summary, converged, uncertainty, times,
                 tmp, state=None) -> None:
    """The study's files into ``tmp``; ``state``: how an interrupted study
    ended (the tables then hold its finished runs only)."""
    state = state or {"state": "finished"}
    stopped = (f"**Interrupted** ({state['signal']}) after {state['runs_finished']} of "
               f"{state['runs_planned']} runs: the tables hold the finished runs only.\n\n"
               if state["state"] == "interrupted" else "")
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
        f"{generated_by(command)}\n\n" + stopped +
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
               {**record_of(command, (*STUDY_FILES, LOG_NAME)), **state,
                "scene": params.describe(), "times": list(times),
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
