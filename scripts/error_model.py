#!/usr/bin/env python3
"""The measured error model of the default grid family, stored with the
package for ``granular-flow run --target-error`` (``problems.granular.app.error_model``).

For each of the paper's angles and each refinement R of the default grid
(``ChannelParams(angle).refined(R)``), Vs(t) and Q(t) at the converged
solution's output times: by IDA at rtol 1e-7 (the grid's space error, its
time error below 1e-6) and at the rtol ladder of ``error_model.RTOLS`` (their
time errors).  The errors themselves are taken against the converged
solution when the model is loaded, so they follow ``data/converged.json``.

    .venv/bin/python scripts/error_model.py --overwrite [--angles A ...] [--jobs 2]

Writes ``problems/granular/data/error_model.json``; each run is kept in
``--cache`` (default ``.cache/error_model``), so an interrupted computation
resumes where it stopped.

    .venv/bin/python scripts/error_model.py --estimate --overwrite [--angles A ...]

writes ``problems/granular/data/error_estimate.json`` instead: the runs
``run --error-estimate`` repeats for each grid and rtol of the model (the
grid coarsened by 2 and by 4, rtol x 10), on which the tests check that the
estimate's bracket holds the true error.

    .venv/bin/python scripts/error_model.py --reachable

prints the table of the smallest target ``--target-error`` accepts per angle
(``error_model.smallest_predicted``).
"""
from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from problems.granular.app.provenance import generated_by

ROOT = Path(__file__).resolve().parents[1]


def run_one(angle: float, factor: float, rtol: float, cache: str) -> dict:
    from problems.granular.app.error_model import atol_of

    atol = atol_of(rtol)
    path = Path(cache) / f"theta_{angle!r}_x{factor!r}_rtol{rtol!r}_atol{atol!r}.json"
    if path.exists():
        return json.loads(path.read_text())
    import mol
    from problems.granular import ChannelParams, GranularChannel
    from problems.granular.studies.converged import TIMES

    system = GranularChannel(ChannelParams(angle).refined(factor))
    system.select_observables(["Vs", "Q"])
    start = time.perf_counter()
    sol = mol.solve(system, list(TIMES), method="ida", rtol=rtol, atol=atol)
    out = {"angle": angle, "refine": factor, "rtol": rtol, "atol": atol, "n": system.n,
           "cells": [system.grid.ny, system.grid.nz], "success": bool(sol.success),
           "message": sol.message, "seconds": time.perf_counter() - start,
           "steps": sol.stats.n_steps,
           **({k: [float(v) for v in sol[k]] for k in ("Vs", "Q")} if sol.success else {})}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)
    return out


def main(argv=None) -> int:
    from problems.granular.app import error_model
    from problems.granular.studies.converged import ANGLES, TIMES

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=list(ANGLES))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "error_model"))
    ap.add_argument("--json", default=str(ROOT / "problems/granular/data/error_model.json"))
    ap.add_argument("--table", default=str(ROOT / "docs/accuracy/error_model.md"),
                    help="where the markdown tables go")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace --json and --table if they exist (never done otherwise)")
    ap.add_argument("--estimate", action="store_true",
                    help="compute the estimate's runs into --estimate-json instead")
    ap.add_argument("--estimate-json",
                    default=str(ROOT / "problems/granular/data/error_estimate.json"))
    ap.add_argument("--reachable", action="store_true",
                    help="print the reachable targets and the brackets; compute nothing")
    args = ap.parse_args(argv)
    if args.reachable:
        print(reachable(error_model))
        return 0
    if args.estimate:
        return estimate_runs(error_model, args)
    existing = [p for p in (args.json, args.table) if Path(p).exists()]
    if existing and not args.overwrite:
        ap.error(f"{', '.join(existing)} exist: give --overwrite to replace them")
    jobs = [(a, f, r) for a in args.angles for f in sorted(error_model.FACTORS, reverse=True)
            for r in (error_model.SPACE_RTOL,) + error_model.RTOLS]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(run_one, *zip(*jobs), [args.cache] * len(jobs)))
    out = {"what": "Vs(t), Q(t) of the default grid refined by R, by IDA at rtol "
                   f"{error_model.SPACE_RTOL:g} and at the rtol ladder, atol = min(1e-4 rtol, 1e-8)",
           "t": list(TIMES), "factors": list(error_model.FACTORS),
           "space_rtol": error_model.SPACE_RTOL, "rtols": list(error_model.RTOLS),
           "runs": runs}
    Path(args.json).write_text(json.dumps(out, indent=0) + "\n")
    error_model.table.cache_clear()
    Path(args.table).write_text(markdown(error_model, Path(args.json)))
    return 0


def estimate_runs(error_model, args) -> int:
    """The estimate's runs of every grid and rtol of the model into ``--estimate-json``."""
    from problems.granular.studies.converged import TIMES

    if Path(args.estimate_json).exists() and not args.overwrite:
        raise SystemExit(f"{args.estimate_json} exists: give --overwrite to replace it")
    model = {(f, r) for f in error_model.FACTORS
             for r in (error_model.SPACE_RTOL,) + error_model.RTOLS}
    needed = sorted({run for f in error_model.FACTORS for r in error_model.RTOLS
                     for run in error_model.estimate_runs_needed(f, r)} - model)
    jobs = [(a, f, r) for a in args.angles for f, r in needed]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(run_one, *zip(*jobs), [args.cache] * len(jobs)))
    out = {"what": "the runs run --error-estimate repeats for the error model's grids and rtols: "
                   "the default grid refined by R/2 and R/4 at each rtol, and R at 10 rtol; "
                   "atol = min(1e-4 rtol, 1e-8)", "t": list(TIMES), "runs": runs}
    Path(args.estimate_json).write_text(json.dumps(out, indent=0) + "\n")
    return 0


def reachable(error_model) -> str:
    """Markdown: the smallest target per tabulated angle, and the estimate's
    bracket beside the true error at 28 deg."""
    from problems import __version__

    lines = ["| angle | smallest target | grid it takes | predicted Vs | predicted Q |",
             "|---|---|---|---|---|"]
    for angle in error_model.table():
        a = float(angle)
        best = error_model.smallest_predicted(a)
        c = error_model.choose(a, best * (1 + 1e-9))
        lines.append(f"| {angle} | {best:.2e} | R = {c.refine:g}, rtol {c.rtol:g} | "
                     f"{c.predicted['Vs']:.1e} | {c.predicted['Q']:.1e} |")
    lines += ["", f"(version {__version__}; `.venv/bin/python scripts/error_model.py --reachable`)"]
    return "\n".join(lines)


def markdown(error_model, path: Path) -> str:
    """The model's tables: space and time errors per angle and grid, and
    what --target-error chooses."""
    tab = error_model.table(path)
    lines = ["# The error model of the default grid family", "",
             "Largest relative error over the output times from t = 1 to 200 against the "
             "converged solution (`docs/accuracy/converged.md`). Space: the default grid refined "
             f"by R, IDA at rtol {error_model.SPACE_RTOL:g}. Time: IDA at rtol 1e-4 against that "
             "run on the same grid.", "",
             generated_by(".venv/bin/python scripts/error_model.py --overwrite"), "",
             "| angle | R | unknowns | space Vs | space Q | time Vs (1e-4) | time Q (1e-4) | "
             "solve at rtol 1e-4 |", "|---|---|---|---|---|---|---|---|"]
    for angle, entry in tab.items():
        for factor in error_model.FACTORS:
            if factor not in entry["space"]:
                continue
            sp, tm = entry["space"][factor], entry["time"].get((factor, 1e-4))
            secs = entry["seconds"].get((factor, 1e-4))
            lines.append(f"| {angle} | {factor:g} | {entry['cells'][factor]} | {sp['Vs']:.1e} | "
                         f"{sp['Q']:.1e} | " + (f"{tm['Vs']:.1e} | {tm['Q']:.1e} | "
                                                if tm else "failed | failed | ")
                         + (f"{secs:.2g} s |" if secs else "— |"))
    lines += ["", "What `granular-flow run --target-error E` chooses (predicted: space + time + "
              "the converged solution's uncertainty, the worse of Vs and Q):", "",
              "| angle | E | refine | rtol | predicted Vs | predicted Q |", "|---|---|---|---|---|---|"]
    for angle in tab:
        for target in (1e-2, 5e-3, 3e-3, 1e-3):
            try:
                c = error_model.choose(float(angle), target, path)
            except ValueError:
                lines.append(f"| {angle} | {target:g} | none | | | |")
                continue
            lines.append(f"| {angle} | {target:g} | {c.refine:g} | {c.rtol:g} | "
                         f"{c.predicted['Vs']:.1e} | {c.predicted['Q']:.1e} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
