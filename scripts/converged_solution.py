#!/usr/bin/env python3
"""The converged solution of the channel PDE at the paper's angles: Vs(t),
Q(t) and h(t) Richardson-extrapolated from three grids of one graded family.

The family is finer than the default grid everywhere (cells of 0.25 / r d
through a flowing layer of 1.5 z_c + 2 d, 0.05 / r d at the surface and at the
wall, 0.5 / r d toward the symmetry plane, 1 / r d in the bed, growth
1.1^(1/r)), so that each grid's error is one smooth expansion in 1 / r.  For
each output time the order p is solved from the three values; the estimate is
the extrapolation with that p, and its uncertainty the largest change of the
extrapolation's correction to the finest grid times 0.25 (a margin beyond
the extrapolation, not a grid convergence index: that would be 1.25 times the
correction, around the finest value); where the three values are not
monotone, the finest value with the spread of the three.  At 28 deg the
triples (1.5, 2, 3) and (2, 3, 4) give Q(1) 0.31719 and 0.31702: 0.05 % apart,
the scale of this margin.  The time error (IDA at rtol
1e-6) is below 1e-5 relative, far below the space error.

    .venv/bin/python scripts/converged_solution.py --overwrite [--angles A ...] [--factors 2 3 4] [--jobs 2]

Writes ``problems/granular/data/converged.json`` (read by the tests and the
accuracy tables) and ``docs/accuracy/converged.md``; each grid's run is kept
in ``--cache`` (default ``.cache/converged``), so an interrupted computation
resumes where it stopped.
"""
from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)
TIMES = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 150.0, 200.0)
ROOT = Path(__file__).resolve().parents[1]


def family(angle: float, r: float):
    """The reference grid ``r`` times finer than its base (see the docstring)."""
    from problems.granular import ChannelParams

    base = ChannelParams(angle)
    return ChannelParams(angle, spacing=0.25 / r, surface_spacing=0.05 / r, wall_spacing=0.05 / r,
                         centre_spacing=0.5 / r, bed_spacing=1.0 / r, growth=1.1 ** (1 / r),
                         layer=1.5 * base.flowing_depth_estimate + 2.0)


def run_one(angle: float, r: float, cache: str) -> dict:
    path = Path(cache) / f"theta_{angle!r}_r{r!r}.json"
    if path.exists():
        return json.loads(path.read_text())
    import mol
    from problems.granular import GranularChannel

    system = GranularChannel(family(angle, r))
    system.select_observables(["Vs", "Q", "h"])
    start = time.perf_counter()
    sol = mol.solve(system, list(TIMES), method="ida", rtol=1e-6, atol=1e-10)
    if not sol.success:
        raise RuntimeError(f"{angle} deg, r = {r}: {sol.message}")
    out = {"angle": angle, "r": r, "n": system.n, "cells": [system.grid.ny, system.grid.nz],
           "seconds": time.perf_counter() - start, "t": list(TIMES),
           **{k: [float(v) for v in sol[k]] for k in ("Vs", "Q", "h")}}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)
    return out


def extrapolate(r, v) -> tuple[float, float, float]:
    """``(value, order, uncertainty)`` from values ``v`` on grids ``r``
    (increasing): ``v = X + C r^-p``."""
    (r1, r2, r3), (v1, v2, v3) = r, v
    if v2 == v3:
        return v3, math.nan, abs(v2 - v1)

    def value(p):
        c = (v2 - v3) / (r2 ** -p - r3 ** -p)
        return v3 - c * r3 ** -p

    def mismatch(p):
        return (v1 - v2) / (v2 - v3) - (r1 ** -p - r2 ** -p) / (r2 ** -p - r3 ** -p)

    try:
        p = brentq(mismatch, 0.3, 6.0)
    except ValueError:                       # not monotone: no order fits
        p = math.nan
    if math.isnan(p) or not 0.5 <= p <= 3.0:
        # no usable order: the finest value, within the spread of the three
        return v3, math.nan, max(abs(v3 - v2), abs(v3 - v1))
    x = value(p)
    # a margin beyond the extrapolation: a quarter of its correction to the
    # finest grid (the spread of two triples at 28 deg is of that size)
    return x, p, 0.25 * abs(x - v3)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=list(ANGLES))
    ap.add_argument("--factors", type=float, nargs=3, default=[2.0, 3.0, 4.0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "converged"))
    ap.add_argument("--json", default=str(ROOT / "problems/granular/data/converged.json"),
                    help="where the extrapolated values go (default: the package's data)")
    ap.add_argument("--table", default=str(ROOT / "docs/accuracy/converged.md"),
                    help="where the markdown table goes")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace --json and --table if they exist (never done otherwise)")
    args = ap.parse_args(argv)
    existing = [p for p in (args.json, args.table) if Path(p).exists()]
    if existing and not args.overwrite:
        ap.error(f"{', '.join(existing)} exist: give --overwrite to replace them")
    jobs = [(a, r) for a in args.angles for r in sorted(args.factors, reverse=True)]
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(run_one, *zip(*jobs), [args.cache] * len(jobs)))
    by = {(d["angle"], d["r"]): d for d in runs}
    factors = sorted(args.factors)
    out = {"method": "Richardson extrapolation over three grids of one graded family",
           "family": "spacing 0.25/r, surface 0.05/r, wall 0.05/r, centre 0.5/r, bed 1/r d, "
                     "growth 1.1^(1/r), layer 1.5 z_c + 2 d",
           "factors": factors, "integrator": "ida rtol 1e-6 atol 1e-10", "t": list(TIMES),
           "angles": {}}
    lines = ["| angle | t | Vs | order | +- | Q | order | +- |", "|---|---|---|---|---|---|---|---|"]
    for a in args.angles:
        entry = {"grids": {f"{r:g}": {k: by[(a, r)][k] for k in ("n", "cells", "seconds")}
                           for r in factors}}
        for key in ("Vs", "Q", "h"):
            vals, orders, unc = [], [], []
            for j, t in enumerate(TIMES):
                v = [by[(a, r)][key][j] for r in factors]
                x, p, u = extrapolate(factors, v) if t > 0 else (0.0, math.nan, 0.0)
                vals.append(x), orders.append(p), unc.append(u)
            entry[key] = vals
            entry[f"{key}_order"] = [None if math.isnan(p) else p for p in orders]
            entry[f"{key}_uncertainty"] = unc
        out["angles"][f"{a:g}"] = entry
        for j, t in enumerate(TIMES):
            if t in (0.5, 1.0, 5.0, 50.0, 200.0):
                cells = []
                for key in ("Vs", "Q"):
                    p = entry[f"{key}_order"][j]
                    cells += [f"{entry[key][j]:.5g}", "-" if p is None else f"{p:.2f}",
                              f"{100 * entry[f'{key}_uncertainty'][j] / abs(entry[key][j]):.2f} %"]
                lines.append(f"| {a:g} | {t:g} | " + " | ".join(cells) + " |")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    Path(args.table).parent.mkdir(parents=True, exist_ok=True)
    Path(args.table).write_text(
        "# The converged solution at the paper's angles\n\n"
        f"{out['method']}; family: {out['family']}; factors {factors}; {out['integrator']}.\n"
        "Made by `.venv/bin/python scripts/converged_solution.py --overwrite`. Order: the order p solved "
        "from the three grids ('-' where the three values are not monotone or the order is "
        "outside [0.5, 3]: the finest value is given, +- the spread of the three); +-: a "
        "quarter of the extrapolation's correction to the finest grid.\n\n" + "\n".join(lines) +
        "\n\nThe default run against these values: `docs/accuracy/default_run.md`.\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
