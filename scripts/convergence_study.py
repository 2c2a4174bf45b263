"""Measured convergence of the channel observables (28 deg unless --angle):

1. grid refinement (spacing 1, 0.5, 0.25 d) of Vs, Q, h at key times, with the
   observed order from the three grids (Richardson: log2 of successive differences);
2. regularisation: delta = eps = 1e-6, 1e-7 (default), 1e-8 on the default grid.

    .venv/bin/python scripts/convergence_study.py [--angle 28] [--t-end 20]
"""
from __future__ import annotations

import argparse
import math

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel

KEYS = ("Vs", "Q", "h")


def solved(params, times, atol: float, label: str):
    """The scene at rtol 1e-8, with a line on its cost."""
    s = mol.solve(GranularChannel(params), times, rtol=1e-8, atol=atol)
    assert s.success, s.message
    print(f"{label}: {s.stats.wall_time:.1f} s, {s.stats.n_steps} steps, {s.stats.n_rhs} RHS")
    return s


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--t-end", type=float, default=20.0)
    args = ap.parse_args()
    times = np.array([0, 0.5, 1, 2, 5, 10, 20, 40, 100, 200])
    times = times[times <= args.t_end]
    base = ChannelParams(args.angle)
    grids = [base.with_(ny=int(round(base.width / 2 / h)), nz=int(round(base.H / h)))
             for h in (1.0, 0.5, 0.25)]
    sols = [solved(p, times, 1e-12, f"grid {p.cells_y}x{p.cells_z}") for p in grids]
    print("\n| t | obs | 1 d | 0.5 d | 0.25 d | observed order |")
    print("|---|---|---|---|---|---|")
    for j in range(1, times.size):
        for key in KEYS:
            v = [s[key][j] for s in sols]
            d1, d2 = abs(v[1] - v[0]), abs(v[2] - v[1])
            order = math.log2(d1 / d2) if d2 > 0 and d1 > 0 else float("nan")
            print(f"| {times[j]:g} | {key} | {v[0]:.5f} | {v[1]:.5f} | {v[2]:.5f} | {order:.2f} |")
    print("\nregularisation (default grid):")
    regs = (1e-6, 1e-7, 1e-8)
    rs = [solved(base.with_(delta=r, eps=r), times, 1e-13, f"delta = eps = {r:g}") for r in regs]
    print("\n| t | obs | 1e-6 vs 1e-7 | 1e-7 vs 1e-8 |")
    print("|---|---|---|---|")
    for j in range(1, times.size):
        for key in KEYS:
            a, b, c = (s[key][j] for s in rs)
            print(f"| {times[j]:g} | {key} | {abs(a - b) / abs(c):.1e} | {abs(b - c) / abs(c):.1e} |")


if __name__ == "__main__":
    main()
