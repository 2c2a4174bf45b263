"""Default run (28 deg, default grid, rtol 1e-6, atol 1e-10, t = 0..200) on each
backend, side by side in one process, with the error of Vs and Q against a
tight CVODE reference (rtol 1e-10).  Prints a Markdown table.

    .venv/bin/python scripts/benchmark_backends.py [--angle 28] [--t-end 200]
        [--methods cvode scipy-bdf "petsc:-ts_type rosw" ...]

A method ``petsc:OPTIONS`` is the PETSc backend with those PETSc options;
plain ``petsc`` is its default (BDF order 4, LU).
"""
from __future__ import annotations

import argparse

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.runner import output_times


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--methods", nargs="+", default=[
        "cvode", "scipy-bdf", "scipy-radau", "scipy-lsoda",
        "petsc:-ts_type bdf", "petsc:-ts_type bdf -ts_bdf_order 3",
        "petsc", "petsc:-ksp_type gmres -pc_type ilu",
        "petsc:-ts_type arkimex -ts_arkimex_fully_implicit", "petsc:-ts_type rosw",
        "petsc:-ts_type rosw -ts_rosw_type ra34pw2",
        "petsc:-ts_type theta -ts_theta_theta 0.5 -ts_adapt_type basic",
        "petsc:-ts_type beuler -ts_adapt_type basic"])
    args = ap.parse_args()
    params = ChannelParams(args.angle)
    times = output_times(args.t_end)
    ref = mol.solve(GranularChannel(params), times, rtol=1e-10, atol=1e-14)
    assert ref.success, ref.message
    print(f"angle {args.angle} deg, grid {params.cells_y}x{params.cells_z} (half channel), "
          f"H = {params.H} d, delta = {params.delta:g}, eps = {params.eps:g}; "
          f"reference: CVODE rtol 1e-10 ({ref.stats.wall_time:.2f} s)")
    print("| backend | wall time [s] | steps | rejected | Newton its | RHS evals | Jacobians "
          "| max rel err Vs | max rel err Q |")
    print("|---|---|---|---|---|---|---|---|---|")
    base = None
    for spec in args.methods:
        method, _, petsc = spec.partition(":")
        extra = {"petsc": petsc} if method == "petsc" else {}
        sol = mol.solve(GranularChannel(params), times, method=method, rtol=1e-6, atol=1e-10,
                        **extra)
        st = sol.stats
        if not sol.success:
            print(f"| {spec} | failed: {sol.message} |")
            continue
        m = ref.t > 0
        ev = np.max(np.abs(sol["Vs"][m] - ref["Vs"][m]) / np.abs(ref["Vs"][m]))
        eq = np.max(np.abs(sol["Q"][m] - ref["Q"][m]) / np.abs(ref["Q"][m]))
        base = base or st.wall_time
        na = lambda v: "n/a" if v is None else v  # noqa: E731
        print(f"| {spec} | {st.wall_time:.2f} ({st.wall_time / base:.1f}x) | {st.n_steps} | "
              f"{na(st.n_err_test_fails)} | {na(st.n_nonlin_iters)} | {st.n_rhs} | {st.n_jac} | "
              f"{ev:.1e} | {eq:.1e} |", flush=True)


if __name__ == "__main__":
    main()
