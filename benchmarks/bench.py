"""Speed against what a user would write by hand, side by side in one process.

    .venv/bin/python scripts/bench.py [--angle 28] [--t-end 200] [--spacing 0.5] [--repeats 3]

(a) the hand-written baseline: scipy ``solve_ivp(method="BDF")`` given our RHS
    and only the stencil's sparsity pattern (scipy builds its own
    finite-difference Jacobian);
(b) scipy BDF with our analytic Jacobian (``mol`` method ``scipy-bdf``);
(c) the default CVODE path; (d) IDA on the same ODE form; (e) PETSc BDF when
    petsc4py is installed.

All at rtol 1e-6, atol 1e-10, t = 0..200 on the default scene.  Each wall
time is the minimum of ``--repeats`` runs (system set-up excluded, the
observables at the output times included for every solver).  Errors:
max over the output times (t > 0) of the relative error of Vs and Q against
CVODE at rtol 1e-10.  A last table row gives CVODE at the loosest tighter
rtol (5e-7, 2e-7, 1e-7, 5e-8, 2e-8, 1e-8, 1e-9; atol scaled alike) whose error in Vs is at most the
baseline's: the comparison at equal error.  The last line is, for the
default backend (CVODE) at rtol 1e-6:

    speedup_vs_handwritten=X error_Vs=E baseline_error_Vs=B
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

import mol
from mol.backends.cvode import OPTIONS as CVODE_OPTIONS
from problems.granular import ChannelParams, GranularChannel
from problems.granular.runner import output_times

RTOL, ATOL = 1e-6, 1e-10


def handwritten(params, times):
    """The baseline: scipy BDF, our RHS, the stencil's sparsity only."""
    system = GranularChannel(params)
    sparsity = system.pattern.to_csc(np.ones(system.pattern.nnz))
    calls = [0]

    def rhs(t, u):
        calls[0] += 1
        return system.rhs(t, u)

    start = time.perf_counter()
    res = solve_ivp(rhs, (times[0], times[-1]), system.initial_state(), method="BDF",
                    t_eval=times, rtol=RTOL, atol=ATOL, jac_sparsity=sparsity)
    # The observables count in the time, as they do in ours (computed at each
    # output time during the solve).
    obs = [system.observables(t, res.y[:, j]) for j, t in enumerate(res.t)]
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "ok": res.status == 0, "steps": None, "rhs": calls[0],
            "jac": res.njev, "Vs": np.array([o["Vs"] for o in obs]),
            "Q": np.array([o["Q"] for o in obs])}


def ours(params, times, method, rtol=RTOL, **options):
    sol = mol.solve(GranularChannel(params), times, method=method, rtol=rtol,
                    atol=ATOL * rtol / RTOL, **options)
    return {"seconds": sol.stats.wall_time, "ok": sol.success, "steps": sol.stats.n_steps,
            "rhs": sol.stats.n_rhs, "jac": sol.stats.n_jac, "Vs": sol["Vs"], "Q": sol["Q"]}


def where_time_goes(params, times, method) -> dict:
    """Split one solve's wall time (``SolverStats``): inside the model's RHS,
    Jacobian and observables (Python with the numba kernels), and the rest
    (the integrator, its linear solver and the callback glue, in C/Cython)."""
    sol = mol.solve(GranularChannel(params), times, method=method, rtol=RTOL, atol=ATOL)
    st = sol.stats
    spent = {"rhs": st.rhs_time, "jacobian": st.jac_time, "observables": st.observables_time}
    spent["integrator, linear solver, glue"] = st.wall_time - sum(spent.values())
    return {"wall": st.wall_time, "calls": (st.n_rhs, st.n_jac, times.size), **spent}


def integrator_floor(n: int, lower: int, upper: int, t_end: float = 200.0) -> dict:
    """CVODE's own cost per step, apart from any model: a diagonal linear
    system ``u' = -k u`` of the same size (k from 1 to 1e4, stiff), on the
    band LU of the default run's bandwidths, with its exact Jacobian, rtol
    1e-6, atol 1e-10.  What is left per step is SUNDIALS' vector operations,
    its band factorisations and solves, and scikit-sundae's callbacks."""
    import sksundae as sun

    rate = np.linspace(1.0, 1e4, n)
    diag = np.arange(n)

    def rhsfn(t, u, du):
        np.multiply(rate, u, out=du)
        du *= -1.0

    def jacfn(t, u, du, jj):
        jj[diag, diag] = -rate

    solver = sun.cvode.CVODE(rhsfn, method="BDF", jacfn=jacfn, linsolver="band", lband=lower,
                             uband=upper, rtol=RTOL, atol=ATOL, max_order=CVODE_OPTIONS["max_order"],
                             max_num_steps=1_000_000)
    solver.init_step(0.0, np.ones(n))
    steps, t = 0, 0.0
    start = time.perf_counter()
    while t < t_end:
        t = float(solver.step(t_end, method="onestep", tstop=t_end).t)
        steps += 1
    return {"steps": steps, "per_step": (time.perf_counter() - start) / steps}


def error(run, ref, key) -> float:
    return float(np.max(np.abs(run[key][1:] - ref[key][1:]) / np.abs(ref[key][1:])))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--spacing", type=float, default=0.5, help="grid spacing in d")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    base = ChannelParams(args.angle)
    params = base.with_(ny=math.ceil(base.width / 2 / args.spacing - 1e-9),
                        nz=math.ceil(base.H / args.spacing - 1e-9))
    times = output_times(args.t_end)
    ref = mol.solve(GranularChannel(params), times, rtol=1e-10, atol=1e-14)
    assert ref.success, ref.message
    rows = [("(a) hand-written: scipy BDF, FD Jacobian on the pattern",
             lambda: handwritten(params, times)),
            ("(b) scipy BDF, analytic Jacobian", lambda: ours(params, times, "scipy-bdf")),
            ("(c) CVODE (default)", lambda: ours(params, times, "cvode")),
            ("(d) IDA, ODE form", lambda: ours(params, times, "ida"))]
    try:
        import petsc4py  # noqa: F401
        rows.append(("(e) PETSc BDF 4", lambda: ours(params, times, "petsc")))
    except ImportError:
        pass
    print(f"angle {args.angle} deg, grid {params.cells_y}x{params.cells_z} "
          f"({params.cells_y * params.cells_z} unknowns), t = 0..{args.t_end:g}, rtol {RTOL:g}, "
          f"atol {ATOL:g}; min of {args.repeats} runs")
    print("| solver | wall time [s] | steps | RHS | Jacobians | err Vs | err Q | speed-up vs (a) |")
    print("|---|---|---|---|---|---|---|---|")
    results = {}
    for label, fn in rows:
        runs = [fn() for _ in range(args.repeats)]
        best = min(runs, key=lambda r: r["seconds"])
        results[label] = best
        if not best["ok"]:
            print(f"| {label} | failed |")
            continue
        base_s = results[rows[0][0]]["seconds"]
        print(f"| {label} | {best['seconds']:.3f} | {best['steps'] or '—'} | {best['rhs']} | "
              f"{best['jac']} | {error(best, ref, 'Vs'):.1e} | {error(best, ref, 'Q'):.1e} | "
              f"{base_s / best['seconds']:.2f} |", flush=True)
    a, c = results[rows[0][0]], results["(c) CVODE (default)"]
    # At equal error: the loosest tighter tolerance at which the default's
    # error in Vs is at most the baseline's.
    for rtol in (5e-7, 2e-7, 1e-7, 5e-8, 2e-8, 1e-8, 1e-9):
        if error(c, ref, "Vs") <= error(a, ref, "Vs"):
            break
        runs = [ours(params, times, "cvode", rtol=rtol) for _ in range(args.repeats)]
        best = min(runs, key=lambda r: r["seconds"])
        if best["ok"] and error(best, ref, "Vs") <= error(a, ref, "Vs"):
            print(f"| (c) CVODE at rtol {rtol:g} (error <= the baseline's) | {best['seconds']:.3f} | "
                  f"{best['steps']} | {best['rhs']} | {best['jac']} | {error(best, ref, 'Vs'):.1e} | "
                  f"{error(best, ref, 'Q'):.1e} | {a['seconds'] / best['seconds']:.2f} |")
            break
    print("\nwhere the time goes (one run each):")
    print("| backend | wall [s] | RHS [s] | Jacobian [s] | observables [s] | integrator, "
          "linear solver, glue [s] |")
    print("|---|---|---|---|---|---|")
    for method in ("cvode", "ida"):
        w = where_time_goes(params, times, method)
        n_rhs, n_jac, n_out = w["calls"]
        print(f"| {method} | {w['wall']:.3f} | {w['rhs']:.3f} ({n_rhs} calls) | "
              f"{w['jacobian']:.3f} ({n_jac}) | {w['observables']:.3f} ({n_out}) | "
              f"{w['integrator, linear solver, glue']:.3f} |")
    lower, upper = GranularChannel(params).pattern.bandwidths()
    if params.cells_y * params.cells_z <= 6000:      # CVODE's band limit (band_max_unknowns)
        floor = integrator_floor(params.cells_y * params.cells_z, lower, upper)
        print(f"\nCVODE's own cost per step (diagonal system of {params.cells_y * params.cells_z} "
              f"unknowns, band LU with bandwidths {lower}, {upper}, trivial RHS): "
              f"{floor['per_step'] * 1e6:.0f} us over {floor['steps']} steps; times the default "
              f"run's {c['steps']} steps: {floor['per_step'] * c['steps']:.3f} s of its "
              f"{c['seconds']:.3f} s")
    print(f"speedup_vs_handwritten={a['seconds'] / c['seconds']:.3f} "
          f"error_Vs={error(c, ref, 'Vs'):.3e} baseline_error_Vs={error(a, ref, 'Vs'):.3e}")


if __name__ == "__main__":
    main()
