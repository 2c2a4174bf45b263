"""Cost per step of the implicit fixed-step methods against IDA's, measured
side by side in one run on the default graded grid (28 deg, 3,040 unknowns),
and their error at t_end against a tight IDA reference.

    .venv/bin/python benchmarks/fixed_step_cost.py [--t-end 5] [--dt 0.05 0.01]

Three tables:

1. the linear algebra of one Newton matrix ``I - 0.05 J`` (J at rest): SuperLU
   (``splu``) under three column orderings against LAPACK's band LU
   (``dgbtrf``/``dgbtrs``), factorisation and one solve (mean of 20);
2. whole runs from rest to ``t_end``: IDA at its default tolerances (rtol
   1e-4, atol 1e-8) and each fixed-step method at each dt (rtol 1e-6, atol
   1e-10, the command line's defaults for them): steps, wall time per step,
   its ratio to IDA's, Newton iterations and Jacobians per step, and the
   relative error of Vs and Q at ``t_end`` against IDA at rtol 1e-8;
3. the same from the flowing state at t = 1 (from the reference) to
   ``t_end``: the cost per step without the start from rest, whose Newton
   iterations cross the regularised threshold in every cell.

A short run first compiles the model's kernels, so that no row pays for it.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import mol
from problems.granular import ChannelParams
from problems.granular.app.runner import build_system

METHODS = ("beuler", "bdf2", "cn", "trbdf2")


def mean_time(fn, repeat: int = 20) -> float:
    start = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - start) / repeat


def linear_algebra(system) -> None:
    import scipy.sparse as sp
    from scipy.linalg import lapack
    from scipy.sparse.linalg import splu

    u = system.initial_state()
    jac = system.jacobian(0.0, u)
    A = (sp.identity(system.n, format="csc") - 0.05 * system.pattern.to_csc(jac)).tocsc()
    b = np.ones(system.n)
    lower, upper = system.pattern.bandwidths()
    print(f"\nLinear algebra of I - 0.05 J ({system.n} unknowns, bandwidths {lower}, {upper})")
    print(f"{'solver':<26}{'factor ms':>10}{'solve ms':>10}")
    for order in ("COLAMD", "NATURAL", "MMD_AT_PLUS_A"):
        lu = splu(A, permc_spec=order)
        print(f"{'splu ' + order:<26}{1e3 * mean_time(lambda: splu(A, permc_spec=order)):>10.2f}"
              f"{1e3 * mean_time(lambda: lu.solve(b), 100):>10.2f}")
    ab = np.zeros((2 * lower + upper + 1, system.n))
    rows = lower + upper + system.pattern.indices.astype(np.int64) - system.pattern.cols

    def factor():
        ab[:] = 0.0
        ab[rows, system.pattern.cols] = -0.05 * jac
        ab[lower + upper] += 1.0
        return lapack.dgbtrf(ab, lower, upper)

    lub, piv, _ = factor()
    print(f"{'band dgbtrf/dgbtrs':<26}{1e3 * mean_time(factor):>10.2f}"
          f"{1e3 * mean_time(lambda: lapack.dgbtrs(lub, lower, upper, b, piv), 100):>10.2f}")


def rel_error(sol, ref, key) -> float:
    return float(abs(sol[key][-1] - ref[key][-1]) / abs(ref[key][-1]))


def table(title, system, times, u0, dts, ref) -> None:
    print(f"\n{title}")
    print(f"{'method':<8}{'dt':>7}{'steps':>7}{'wall s':>8}{'ms/step':>9}{'x IDA':>7}"
          f"{'it/step':>8}{'jac/step':>9}{'err Vs':>10}{'err Q':>10}")
    rows = [("ida", None)] + [(m, dt) for dt in dts for m in METHODS]
    ida_cost = None
    for method, dt in rows:
        if dt is None:
            sol = mol.solve(system, times, method="ida", rtol=1e-4, atol=1e-8, u0=u0)
        else:
            sol = mol.solve(system, times, method=method, dt=dt, rtol=1e-6, atol=1e-10, u0=u0)
        st = sol.stats
        if not sol.success:
            print(f"{method:<8}{dt or '':>7} failed: {sol.message}")
            continue
        cost = st.wall_time / st.n_steps
        ida_cost = ida_cost or cost
        iters = f"{st.n_nonlin_iters / st.n_steps:8.2f}" if st.n_nonlin_iters else f"{'n/a':>8}"
        print(f"{method:<8}{dt if dt else 'adapt':>7}{st.n_steps:>7}{st.wall_time:>8.2f}"
              f"{1e3 * cost:>9.2f}{cost / ida_cost:>7.2f}{iters}{st.n_jac / st.n_steps:>9.2f}"
              f"{rel_error(sol, ref, 'Vs'):>10.2e}{rel_error(sol, ref, 'Q'):>10.2e}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-end", type=float, default=5.0)
    parser.add_argument("--dt", type=float, nargs="+", default=[0.05, 0.01])
    args = parser.parse_args()
    if not args.t_end > 1.0:
        parser.error(f"--t-end = {args.t_end} is invalid: allowed a number > 1")
    system = build_system(ChannelParams(28.0))
    mol.solve(system, [0.0, 0.01], method="ida")          # compile the kernels
    mol.solve(system, [0.0, 0.01], method="beuler", dt=0.01)
    linear_algebra(system)
    ref_times = np.array([0.0, 1.0, args.t_end])
    ref = mol.solve(system, ref_times, method="ida", rtol=1e-8, atol=1e-12, keep_fields=True)
    assert ref.success, ref.message
    table(f"From rest to t = {args.t_end:g} (errors at t = {args.t_end:g} against IDA at "
          f"rtol 1e-8)", system, np.array([0.0, args.t_end]), None, args.dt, ref)
    table(f"From the flowing state at t = 1 to t = {args.t_end:g}", system,
          np.array([1.0, args.t_end]), ref.fields[1], args.dt, ref)


if __name__ == "__main__":
    main()
