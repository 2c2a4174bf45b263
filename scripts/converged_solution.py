#!/usr/bin/env python3
"""The converged solution of the channel PDE at the paper's angles: Vs(t),
Q(t) and h(t) from two independent grid families (``problems.granular.studies.converged``).

* The reference family (r = 2, 3, 4): Richardson extrapolation with the order
  solved per output time.
* The check family: the default grid refined by ``CHECK_FACTOR`` (its flowing
  layer is finer than the reference family's finest grid).

The converged value is the mean of the two estimates carried to delta, eps ->
0 (the default grid at delta = eps and at a tenth of them); its uncertainty the
larger of half their difference and the reference family's own margin, plus a
quarter of the regularisation correction.

    .venv/bin/python scripts/converged_solution.py --overwrite [--angles A ...] [--jobs 2]

Writes ``problems/granular/data/converged.json`` (read by the product, the
tests and the accuracy tables) and ``docs/accuracy/converged.md``; each grid's
run is kept in ``--cache`` (default ``.cache/converged``), so an interrupted
computation resumes where it stopped.
"""
from __future__ import annotations

import argparse
import json
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from problems.granular import ChannelParams
from problems.granular.app.provenance import generated_by
from problems.granular.studies import converged as pde

ROOT = Path(__file__).resolve().parents[1]


def run_one(angle: float, kind: str, r: float, cache: str) -> dict:
    """``kind``: "reference" (r: the family's factor), "check" (r: the
    refinement of the default grid) or "regularisation" (r: delta = eps on the
    default grid)."""
    name = {"reference": f"theta_{angle!r}_r{r!r}.json",
            "check": f"theta_{angle!r}_default_x{r!r}.json",
            "regularisation": f"theta_{angle!r}_delta{r!r}.json"}[kind]
    path = Path(cache) / name
    if path.exists():
        return {"kind": kind, **json.loads(path.read_text())}
    if kind == "reference":
        params, integrator = pde.family(angle, r), None
    elif kind == "check":
        params, integrator = ChannelParams(angle).refined(r), None
    else:
        params, integrator = ChannelParams(angle).with_(delta=r, eps=r), pde.REGULARISATION_INTEGRATOR
    out = {"angle": angle, "kind": kind, "r": r,
           **pde.run_family_grid(params, pde.TIMES, integrator)}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".partial")
    tmp.write_text(json.dumps(out))
    tmp.replace(path)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=list(pde.ANGLES))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default=str(ROOT / ".cache" / "converged"))
    ap.add_argument("--json", default=str(ROOT / "problems/granular/data/converged.json"),
                    help="where the values go (default: the package's data)")
    ap.add_argument("--table", default=str(ROOT / "docs/accuracy/converged.md"),
                    help="where the markdown table goes")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace --json and --table if they exist (never done otherwise)")
    args = ap.parse_args(argv)
    existing = [p for p in (args.json, args.table) if Path(p).exists()]
    if existing and not args.overwrite:
        ap.error(f"{', '.join(existing)} exist: give --overwrite to replace them")
    delta = ChannelParams(28.0).delta
    jobs = ([(a, "regularisation", d) for a in args.angles
             for d in (delta, delta / pde.REGULARISATION_FACTOR)]
            + [(a, "check", pde.CHECK_FACTOR) for a in args.angles]
            + [(a, "reference", r) for a in args.angles for r in sorted(pde.FACTORS, reverse=True)])
    with ProcessPoolExecutor(args.jobs) as pool:
        runs = list(pool.map(run_one, *zip(*jobs), [args.cache] * len(jobs)))
    by = {(d["angle"], d["kind"], d["r"]): d for d in runs}
    out = {"method": pde.METHOD, "family": pde.FAMILY,
           "check": f"the default grid refined by {pde.CHECK_FACTOR:g}",
           "regularisation": f"the default grid at delta = eps = {delta:g} and "
                             f"{delta / pde.REGULARISATION_FACTOR:g}, "
                             f"{pde.REGULARISATION_INTEGRATOR}",
           "factors": list(pde.FACTORS), "integrator": pde.INTEGRATOR, "t": list(pde.TIMES),
           "angles": {}}
    lines = ["| angle | t | Vs | +- | reference | check | delta -> 0 | Q | +- | reference | check "
             "| delta -> 0 |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for a in args.angles:
        refs = {r: by[(a, "reference", r)] for r in pde.FACTORS}
        check = by[(a, "check", pde.CHECK_FACTOR)]
        reg = (by[(a, "regularisation", delta)],
               by[(a, "regularisation", delta / pde.REGULARISATION_FACTOR)])
        entry = {"grids": {f"{r:g}": {k: refs[r][k] for k in ("n", "cells", "seconds")}
                           for r in pde.FACTORS},
                 "check_grid": {k: check[k] for k in ("n", "cells", "seconds")}}
        for key in pde.KEYS:
            combined = pde.combine(pde.FACTORS, refs, check, key, pde.TIMES, regularisation=reg)
            entry.update({f"{key}{suffix}" if suffix else key: v
                          for suffix, v in combined.items()})
        out["angles"][f"{a:g}"] = entry
        for j, t in enumerate(pde.TIMES):
            if t in (1.0, 5.0, 50.0, 200.0):
                cells = []
                for key in ("Vs", "Q"):
                    v = entry[key][j]
                    cells += [f"{v:.6g}", f"{100 * entry[f'{key}_uncertainty'][j] / abs(v):.3f} %",
                              f"{entry[f'{key}_reference'][j]:.6g}",
                              f"{entry[f'{key}_check'][j]:.6g}",
                              f"{entry[f'{key}_regularisation'][j]:+.1e}"]
                lines.append(f"| {a:g} | {t:g} | " + " | ".join(cells) + " |")
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    Path(args.table).parent.mkdir(parents=True, exist_ok=True)
    Path(args.table).write_text(
        "# The converged solution at the paper's angles\n\n"
        + generated_by(".venv/bin/python scripts/converged_solution.py --overwrite") + "\n\n"
        f"{pde.METHOD}. Reference family: {pde.FAMILY}, r = {', '.join(f'{r:g}' for r in pde.FACTORS)}"
        f" (Richardson, order solved per time); check: the default grid refined by "
        f"{pde.CHECK_FACTOR:g}; integrator {pde.INTEGRATOR['method']} at rtol "
        f"{pde.INTEGRATOR['rtol']:g}.\n"
        "Made by `.venv/bin/python scripts/converged_solution.py --overwrite`. Columns: the "
        "converged value, its relative uncertainty, the reference family's extrapolation, "
        "the check grid's value and the relative correction to delta, eps -> 0 (applied to "
        "the mean of the two).\n\n" + "\n".join(lines) +
        "\n\nWhy two families, and how they compare: `docs/accuracy/space.md`. The default run "
        "against these values: `docs/accuracy/default_run.md`.\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
