"""Default run (28 deg, default grid, rtol 1e-6, atol 1e-10, t = 0..200) on each
backend, side by side in one process, with the error of Vs and Q against a
tight CVODE reference (rtol 1e-10).  Prints a Markdown table.

    .venv/bin/python scripts/benchmark_backends.py [--angle 28] [--t-end 200]
"""
from __future__ import annotations

import argparse

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.runner import output_times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--methods", nargs="+", default=["cvode", "scipy-bdf", "scipy-radau", "scipy-lsoda"])
    args = ap.parse_args()
    params = ChannelParams(args.angle)
    times = output_times(args.t_end)
    ref = mol.solve(GranularChannel(params), times, rtol=1e-10, atol=1e-14)
    assert ref.success, ref.message
    print(f"angle {args.angle} deg, grid {params.cells_y}x{params.cells_z} (half channel), "
          f"H = {params.H} d, delta = {params.delta:g}, eps = {params.eps:g}; "
          f"reference: CVODE rtol 1e-10 ({ref.stats.wall_time:.2f} s)")
    print("| backend | wall time [s] | steps | RHS evals | Jacobians | LU setups | max rel err Vs | max rel err Q |")
    print("|---|---|---|---|---|---|---|---|")
    base = None
    for method in args.methods:
        sol = mol.solve(GranularChannel(params), times, method=method, rtol=1e-6, atol=1e-10)
        st = sol.stats
        if not sol.success:
            print(f"| {method} | failed: {sol.message} |")
            continue
        m = ref.t > 0
        ev = np.max(np.abs(sol["Vs"][m] - ref["Vs"][m]) / np.abs(ref["Vs"][m]))
        eq = np.max(np.abs(sol["Q"][m] - ref["Q"][m]) / np.abs(ref["Q"][m]))
        base = base or st.wall_time
        print(f"| {method} | {st.wall_time:.2f} ({st.wall_time / base:.1f}x) | {st.n_steps} | {st.n_rhs} | "
              f"{st.n_jac} | {st.n_lin_setups if st.n_lin_setups is not None else 'n/a'} | {ev:.1e} | {eq:.1e} |")


if __name__ == "__main__":
    main()
