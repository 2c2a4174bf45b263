#!/usr/bin/env python3
"""Steps of CVODE (its default, Newton on the Jacobian at the current
iterate) against IDA's through the start from rest of the granular channel:
per angle and rtol, at atol 1e-8, t = 0..T (default 200), on the default
graded grid or on the grid refined by ``--refine``.  Both backends with
their default options; a run that fails or restarts after a failed step is
marked in the table (the last line counts both backends' failed and
restarted runs).  Times in sqrt(d/g).

    .venv/bin/python benchmarks/cvode_onset.py [--refine 1] [--t-end 200]
        [--angles 26.1,27.03,28,28.85,29.5,31.2,32.15]
        [--rtols 1e-3,1e-4,1e-5,1e-6,1e-7,1e-8]

Prints a Markdown table (docs/numerics.md "CVODE through the onset") and a
last line ``worst_ratio=... failed=... restarted=...``.
"""
from __future__ import annotations

import argparse
import math

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.solver_tuning import tuned

ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
ATOL = 1e-8


def run(angle: float, rtol: float, method: str, refine: float, t_end: float):
    """``(steps, finished, restarts)`` of ``method`` on the channel at
    ``angle`` (deg)."""
    params = ChannelParams(angle)
    if refine != 1:
        params = params.refined(refine)
    sol = mol.solve(GranularChannel(params), np.linspace(0.0, t_end, 21), method=method,
                    rtol=rtol, atol=ATOL, **tuned(method))
    return sol.stats.n_steps, sol.success, len(sol.info.get("restarts", []))


def shown(rtol: float) -> str:
    """``1e-3`` for 0.001: a power of ten as the docs write it."""
    exponent = round(math.log10(rtol))
    return f"1e{exponent}" if math.isclose(rtol, 10.0 ** exponent) else f"{rtol:g}"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--refine", type=float, default=1.0)
    parser.add_argument("--t-end", type=float, default=200.0)
    parser.add_argument("--angles", default=",".join(f"{a:g}" for a in ANGLES))
    parser.add_argument("--rtols", default=",".join(f"{r:g}" for r in RTOLS))
    args = parser.parse_args(argv)
    angles = [float(a) for a in args.angles.split(",")]
    rtols = [float(r) for r in args.rtols.split(",")]
    print("| angle (deg) | rtol | CVODE steps | IDA steps | CVODE / IDA |")
    print("|---|---|---|---|---|")
    worst, failed, restarted = 0.0, 0, 0
    for angle in angles:
        for rtol in rtols:
            cells = []
            for method in ("cvode", "ida"):
                steps, ok, restarts = run(angle, rtol, method, args.refine, args.t_end)
                failed += not ok
                restarted += restarts > 0
                note = "" if ok else " (failed)"
                note += f" ({restarts} restart{'s' * (restarts > 1)})" if restarts else ""
                cells.append((steps, note))
            ratio = cells[0][0] / cells[1][0]
            worst = max(worst, ratio)
            print(f"| {angle:g} | {shown(rtol)} | {cells[0][0]:,}{cells[0][1]} | "
                  f"{cells[1][0]:,}{cells[1][1]} | {ratio:.2f} |", flush=True)
    print(f"worst_ratio={worst:.2f} failed={failed} restarted={restarted}")


if __name__ == "__main__":
    main()
