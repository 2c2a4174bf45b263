#!/usr/bin/env python3
"""The default run against the former default, side by side in one process,
and both against the converged solution of the PDE.

For each angle: the default (graded grid, IDA rtol 1e-4) and the former
default (uniform 0.5 d grid, CVODE rtol 1e-6, atol 1e-10) are solved to
t = 200, alternately ``--repeats`` times each (the solve's own wall time,
after a warm-up run that compiles the kernels); the table gives the median
times, their ratio, and the largest relative errors in Vs and Q over the
output times t >= 1 and t >= 0.5 against ``problems/granular/data/converged.json``.

    .venv/bin/python benchmarks/bench_default_grid.py [--angles 28] [--repeats 5]

The last line is ``default_within_0.5pct=yes|no worst_error=... time_ratio=...``.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.provenance import generated_by
from problems.granular.app.solver_tuning import tuned

ROOT = Path(__file__).resolve().parents[1]
CONVERGED = ROOT / "problems/granular/data/converged.json"


def setups(angle):
    return {"default": (ChannelParams(angle), dict(method="ida", rtol=1e-4, atol=1e-8)),
            "former": (ChannelParams(angle, ny=19, nz=int(np.ceil(ChannelParams(angle).H / 0.5))),
                       dict(method="cvode", rtol=1e-6, atol=1e-10))}


def errors(sol, ref, times, since):
    out = {}
    for key in ("Vs", "Q"):
        r = np.array(ref[key])
        sel = (np.array(times) >= since)
        out[key] = float(np.max(np.abs(np.array(sol[key])[sel] / r[sel] - 1)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=[26.1, 27.03, 28.0, 28.85, 29.5,
                                                                31.2, 32.15])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    data = json.loads(CONVERGED.read_text())
    times = data["t"]
    shown = argv if argv is not None else sys.argv[1:]
    print(generated_by([".venv/bin/python", "benchmarks/bench_default_grid.py", *shown]) + "\n")
    print("| angle | run | unknowns | steps | solve (median) | Vs error t>=1 | Q error t>=1 "
          "| Vs error t>=0.5 | Q error t>=0.5 |")
    print("|---|---|---|---|---|---|---|---|---|")
    worst, ratios = 0.0, []
    for a in args.angles:
        ref = data["angles"][f"{a:g}"]
        med = {}
        for name, (params, kw) in setups(a).items():
            mol.solve(GranularChannel(params), [0, 0.1], **kw, **tuned(kw["method"]))            # warm-up
        runs = {name: [] for name in ("default", "former")}
        sols = {}
        for _ in range(args.repeats):
            for name, (params, kw) in setups(a).items():
                system = GranularChannel(params)
                system.select_observables(["Vs", "Q"])
                sol = mol.solve(system, times, **kw, **tuned(kw["method"]))
                if not sol.success:
                    raise SystemExit(f"{a} deg, {name}: {sol.message}")
                runs[name].append(sol.stats.wall_time)
                sols[name] = (sol, system.n)
        for name in ("default", "former"):
            sol, n = sols[name]
            med[name] = statistics.median(runs[name])
            e1, e05 = errors(sol, ref, times, 1.0), errors(sol, ref, times, 0.5)
            if name == "default":
                worst = max(worst, e1["Vs"], e1["Q"])
            print(f"| {a:g} | {name} | {n} | {sol.stats.n_steps} | {med[name]:.3f} s | "
                  f"{100 * e1['Vs']:.2f} % | {100 * e1['Q']:.2f} % | {100 * e05['Vs']:.2f} % | "
                  f"{100 * e05['Q']:.2f} % |")
        ratios.append(med["default"] / med["former"])
    ratio = float(np.exp(np.mean(np.log(ratios))))
    print(f"default_within_0.5pct={'yes' if worst <= 5e-3 else 'no'} worst_error={worst:.2e} "
          f"time_ratio={ratio:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
