"""Speed against what a user would write by hand, side by side in one process.

    PYTHONPATH=. .venv/bin/python benchmarks/bench.py [--section all|time|pde] [--angle 28]
        [--t-end 200] [--spacing 0.5] [--repeats 3] [--target 0.005] [--grids 0.5 0.25 0.125 0.1]
        [--pde-repeats 5] [--baseline-repeats 3]

Two sections (``--section all`` runs both, the time section first).

Section ``time``: the time-integration error on one grid
-----------------------------------------------------------
Every solver integrates the product's own semi-discrete system on one uniform
grid (``--spacing``, 0.5 d by default), so its error is the time-integration
error alone, against CVODE at rtol 1e-10 on the same grid; the space error of
that grid is not in it.

(a) scipy ``solve_ivp(method="BDF")`` given the product's RHS and only the
    stencil's sparsity pattern (scipy builds its own finite-difference
    Jacobian);
(b) scipy BDF with our analytic Jacobian (``mol`` method ``scipy-bdf``);
(c) the CVODE path; (d) IDA on the same ODE form; (e) PETSc BDF when
    petsc4py is installed.

All at rtol 1e-6, atol 1e-10, t = 0..200 on the default scene.  Each wall
time is the minimum of ``--repeats`` runs (system set-up excluded, the
observables at the output times included for every solver).  Errors:
max over the output times (t > 0) of the relative error of Vs and Q against
CVODE at rtol 1e-10.  A last table row gives CVODE at the loosest tighter
rtol (5e-7, 2e-7, 1e-7, 5e-8, 2e-8, 1e-8, 1e-9; atol scaled alike) whose error in Vs is at most the
(a)'s: the comparison at equal time-integration error.  The section's last
line is, for CVODE at rtol 1e-6:

    speedup_vs_handwritten=X error_Vs=E baseline_error_Vs=B

Section ``pde``: speed at equal error against the PDE
-------------------------------------------------------
The error of a run is the largest relative error of Vs and of Q over the
output times t in [1, 200] at ``--angle`` against the converged solution of the
PDE (``problems/granular/data/converged.json``), space and time errors
together.  For the target ``--target`` (0.5 %):

* the product: :func:`product_run` (what ``run --target-error`` chooses: the
  default grid refined by R and IDA's rtol from the measured error model),
  timed from the system build to the end of the solve, the median
  of ``--pde-repeats`` runs after a warm-up; it must meet the target;
* the baseline, ``benchmarks/handwritten_channel.py`` (a textbook finite-volume
  scheme on a uniform grid, numpy RHS, scipy BDF with ``jac_sparsity``, rtol
  1e-3 (solve_ivp's default), atol 1e-8, one BLAS thread: its better settings),
  on each of ``--grids`` (cell sizes in d), timed from the grid
  set-up to the observables, the median of ``--baseline-repeats`` runs for a
  grid whose first run takes under 10 s, else that one run;
* the baseline's time at the target: log(time) interpolated linearly in
  log(error) between the two grids whose errors bracket the target, or
  extrapolated from the two finest grids if none reaches it (the output says
  which).

The section's last line is

    speedup_at_equal_pde_error=X product_seconds=A baseline_seconds=B target=0.005
"""
from __future__ import annotations

import os

# One BLAS thread unless told otherwise: the baseline's vector norms and
# sparse factorisations run about 1.6 times faster on one thread on 2 cores
# (the product's time does not change), so this is the baseline's better setting.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json
import math
import statistics
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import scipy.integrate._ivp.bdf as scipy_bdf
from scipy.integrate import solve_ivp

import handwritten_channel as hc
import mol
from mol.backends.cvode import OPTIONS as CVODE_OPTIONS
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.provenance import generated_by
from problems.granular.app.solver_tuning import tuned
from problems.granular.app.runner import output_times

RTOL, ATOL = 1e-6, 1e-10
CONVERGED = Path(__file__).resolve().parents[1] / "problems/granular/data/converged.json"


def handwritten(params, times):
    """Section time's (a): scipy BDF, our RHS, the stencil's sparsity only."""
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
                    atol=ATOL * rtol / RTOL, **tuned(method, options))
    return {"seconds": sol.stats.wall_time, "ok": sol.success, "steps": sol.stats.n_steps,
            "rhs": sol.stats.n_rhs, "jac": sol.stats.n_jac, "Vs": sol["Vs"], "Q": sol["Q"]}


def where_time_goes(params, times, method) -> dict:
    """Split one solve's wall time (``SolverStats``): inside the model's RHS,
    Jacobian and observables (Python with the numba kernels), and the rest
    (the integrator, its linear solver and the callback glue, in C/Cython)."""
    sol = mol.solve(GranularChannel(params), times, method=method, rtol=RTOL, atol=ATOL,
                    **tuned(method))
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


def time_section(args) -> None:
    """The time-integration error on one uniform grid, and the time it costs."""
    base = ChannelParams(args.angle)
    params = base.with_(ny=math.ceil(base.width / 2 / args.spacing - 1e-9),
                        nz=math.ceil(base.H / args.spacing - 1e-9))
    times = output_times(args.t_end)
    ref = mol.solve(GranularChannel(params), times, rtol=1e-10, atol=1e-14, **tuned("cvode"))
    assert ref.success, ref.message
    rows = [("(a) scipy BDF on the product's RHS, FD Jacobian on the pattern",
             lambda: handwritten(params, times)),
            ("(b) scipy BDF, analytic Jacobian", lambda: ours(params, times, "scipy-bdf")),
            ("(c) CVODE", lambda: ours(params, times, "cvode")),
            ("(d) IDA, ODE form", lambda: ours(params, times, "ida"))]
    try:
        import petsc4py  # noqa: F401
        rows.append(("(e) PETSc BDF 4", lambda: ours(params, times, "petsc")))
    except ImportError:
        pass
    print("## Section time: the time-integration error on one grid\n")
    print(f"angle {args.angle} deg, the product's semi-discrete system on the uniform grid "
          f"{params.cells_y}x{params.cells_z} ({params.cells_y * params.cells_z} unknowns), "
          f"t = 0..{args.t_end:g}, rtol {RTOL:g}, atol {ATOL:g}; min of {args.repeats} runs. "
          f"Errors: time-integration error alone, against CVODE at rtol 1e-10 on the same grid "
          f"(not against the PDE)")
    print("| solver | wall time [s] | steps | RHS | Jacobians | time err Vs | time err Q | "
          "speed-up vs (a) |")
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
    a, c = results[rows[0][0]], results["(c) CVODE"]
    # At equal error: the loosest tighter tolerance at which the default's
    # error in Vs is at most the baseline's.
    for rtol in (5e-7, 2e-7, 1e-7, 5e-8, 2e-8, 1e-8, 1e-9):
        if error(c, ref, "Vs") <= error(a, ref, "Vs"):
            break
        runs = [ours(params, times, "cvode", rtol=rtol) for _ in range(args.repeats)]
        best = min(runs, key=lambda r: r["seconds"])
        if best["ok"] and error(best, ref, "Vs") <= error(a, ref, "Vs"):
            print(f"| (c) CVODE at rtol {rtol:g} (error <= (a)'s) | {best['seconds']:.3f} | "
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




# ------------------------------------------------ section pde: equal PDE error
def product_run(angle: float, target: float, times) -> "mol.Solution":
    """The product's fastest run for a largest relative error ``target`` in Vs
    and Q from t = 1 to 200: what ``granular-flow run --target-error`` chooses
    (the default grid refined by R and IDA's rtol, from the measured error
    model).  Builds the system and solves; the whole call is what the bench
    times."""
    from problems.granular.app import error_model

    choice = error_model.choose(angle, target)
    return mol.solve(GranularChannel(ChannelParams(angle).refined(choice.refine)), times,
                     method="ida", rtol=choice.rtol, atol=choice.atol)


def product_label(angle: float, target: float) -> str:
    from problems.granular.app import error_model

    c = error_model.choose(angle, target)
    return f"product: --target-error {target:g} (default grid x{c.refine:g}, IDA rtol {c.rtol:g})"


def error_model_choice(angle: float, target: float) -> float:
    from problems.granular.app import error_model

    return error_model.choose(angle, target).refine


def _sci(x: float) -> str:
    """``1e-4`` for 0.0001."""
    m, e = f"{x:.0e}".split("e")
    return f"{m}e{int(e)}"


def pde_errors(run, ref, times, since=1.0) -> dict:
    """Largest relative error of Vs and of Q over the output times >= ``since``
    against the converged solution, and their max (``"max"``)."""
    sel = np.asarray(times) >= since
    out = {k: float(np.max(np.abs(np.asarray(run[k])[sel] / np.asarray(ref[k])[sel] - 1)))
           for k in ("Vs", "Q")}
    out["max"] = max(out["Vs"], out["Q"])
    return out


class _TimedLU:
    """A SuperLU factor whose solves are timed (for the baseline's split)."""

    def __init__(self, lu, spent) -> None:
        self.lu, self.spent = lu, spent

    def solve(self, b):
        start = time.perf_counter()
        try:
            return self.lu.solve(b)
        finally:
            self.spent["LU solves"] += time.perf_counter() - start
            self.spent["n_solves"] += 1


@contextmanager
def baseline_split():
    """Splits the baseline's time: its RHS calls (those of the FD Jacobian
    included), the FD Jacobian's own work, scipy's sparse LU factorisations and
    solves; the rest is scipy's BDF step logic in Python.  Wraps the calls with
    a timer (microseconds per call, against milliseconds per call timed)."""
    spent = dict.fromkeys(("RHS", "RHS in FD Jacobian", "FD Jacobian", "LU factorisations",
                           "LU solves", "n_rhs", "n_jac", "n_lu", "n_solves"), 0)
    rhs, num_jac, splu = hc.Channel.rhs, scipy_bdf.num_jac, scipy_bdf.splu
    in_jac = [False]

    def timed_rhs(self, t, u):
        start = time.perf_counter()
        try:
            return rhs(self, t, u)
        finally:
            spent["RHS in FD Jacobian" if in_jac[0] else "RHS"] += time.perf_counter() - start
            spent["n_rhs"] += 1

    def timed_num_jac(*a, **k):
        start, in_jac[0] = time.perf_counter(), True
        try:
            return num_jac(*a, **k)
        finally:
            in_jac[0] = False
            spent["FD Jacobian"] += time.perf_counter() - start
            spent["n_jac"] += 1

    def timed_splu(A, *a, **k):
        start = time.perf_counter()
        try:
            return _TimedLU(splu(A, *a, **k), spent)
        finally:
            spent["LU factorisations"] += time.perf_counter() - start
            spent["n_lu"] += 1

    hc.Channel.rhs, scipy_bdf.num_jac, scipy_bdf.splu = timed_rhs, timed_num_jac, timed_splu
    try:
        yield spent
    finally:
        hc.Channel.rhs, scipy_bdf.num_jac, scipy_bdf.splu = rhs, num_jac, splu


def time_at_error(grids, errors, seconds, target) -> tuple[float, str]:
    """The baseline's time at ``target``: log(time) linear in log(error)
    between the two neighbouring grids (coarse to fine) whose errors bracket
    the target; from the two finest if none reaches it, the two coarsest if
    all do.  Returns ``(seconds, how)``."""
    pairs = list(zip(range(len(grids) - 1), range(1, len(grids))))
    how = None
    for i, j in pairs:
        if errors[i] >= target >= errors[j]:
            how = f"interpolated between {grids[i]:g} d and {grids[j]:g} d"
            break
    else:
        if all(e > target for e in errors):
            i, j = pairs[-1]
            how = (f"EXTRAPOLATED from {grids[i]:g} d and {grids[j]:g} d: no grid reaches "
                   f"the target")
        else:
            i, j = pairs[0]
            how = (f"extrapolated from {grids[i]:g} d and {grids[j]:g} d: every grid meets "
                   f"the target")
    slope = math.log(seconds[j] / seconds[i]) / math.log(errors[j] / errors[i])
    return seconds[i] * (target / errors[i]) ** slope, how


def pde_section(args) -> None:
    """Speed at equal error against the PDE (the converged solution)."""
    data = json.loads(CONVERGED.read_text())
    key = f"{args.angle:g}"
    if key not in data["angles"]:
        raise SystemExit(f"no converged solution at {args.angle:g} deg: "
                         f"{', '.join(data['angles'])}")
    ref, times = data["angles"][key], np.asarray(data["t"], dtype=float)
    target = args.target
    print(f"\n## Section pde: speed at equal error against the PDE\n")
    print(f"angle {args.angle:g} deg, t = 0..{times[-1]:g}; error = the largest relative error "
          f"of Vs and of Q over the output times t in [1, {times[-1]:g}] against the converged "
          f"solution ({CONVERGED.name}); target {target:g}")

    # The product: a warm-up (numba compiles the kernels), then the timed runs.
    product_run(args.angle, target, [0.0, 0.1])
    runs = []
    for _ in range(args.pde_repeats):
        start = time.perf_counter()
        sol = product_run(args.angle, target, times)
        runs.append((time.perf_counter() - start, sol))
        if not sol.success:
            raise SystemExit(f"product run failed: {sol.message}")
    prod_s = statistics.median(r[0] for r in runs)
    sol = runs[-1][1]
    prod_err = pde_errors(sol, ref, times)
    p = ChannelParams(args.angle)

    # The baseline on each grid.
    hc.solve(args.angle, max(args.grids), [0.0, 0.1])                 # warm-up
    base = []
    for h in args.grids:
        timed = []
        while True:
            with baseline_split() as spent:
                out = hc.solve(args.angle, h, times, rtol=args.baseline_rtol,
                               atol=args.baseline_atol)
            timed.append((out["seconds"], out, spent))
            if len(timed) >= args.baseline_repeats or timed[0][0] >= 10.0:
                break
        med = statistics.median(t for t, _, _ in timed)
        out, spent = min(timed, key=lambda r: abs(r[0] - med))[1:]
        base.append({"h": h, "seconds": med, "runs": len(timed), "out": out, "spent": spent,
                     "err": pde_errors(out, ref, times)})
        print(f"  baseline {h:g} d: {out['ny']}x{out['nz']}, {med:.2f} s "
              f"({len(timed)} run{'s' if len(timed) > 1 else ''}), error "
              f"{100 * base[-1]['err']['max']:.3f} %", flush=True)
    errs = [b["err"]["max"] for b in base]
    if any(e2 >= e1 for e1, e2 in zip(errs, errs[1:])):
        print("  note: the baseline's error does not decrease monotonically with the grid")
    base_s, how = time_at_error([b["h"] for b in base], errs, [b["seconds"] for b in base],
                                target)

    print(f"\n| run | grid | unknowns | timed runs | time [s] | Vs error | Q error | error |")
    print("|---|---|---|---|---|---|---|---|")
    p = ChannelParams(args.angle).refined(error_model_choice(args.angle, target))
    print(f"| {product_label(args.angle, target)} | {p.cells_y}x{p.cells_z} graded "
          f"| {p.cells_y * p.cells_z} | median of {args.pde_repeats} | {prod_s:.3f} | "
          f"{100 * prod_err['Vs']:.3f} % | {100 * prod_err['Q']:.3f} % | "
          f"{100 * prod_err['max']:.3f} % |")
    for b in base:
        o, e = b["out"], b["err"]
        print(f"| baseline {b['h']:g} d (scipy BDF rtol {_sci(args.baseline_rtol)}) | {o['ny']}x{o['nz']} "
              f"uniform | {o['n']} | {'median of ' if b['runs'] > 1 else ''}{b['runs']} | "
              f"{b['seconds']:.3f} | {100 * e['Vs']:.3f} % | {100 * e['Q']:.3f} % | "
              f"{100 * e['max']:.3f} % |")
    print(f"| baseline at the target ({how}) | | | | {base_s:.3f} | | | "
          f"{100 * target:.3f} % |")
    if prod_err["max"] > target:
        raise SystemExit(f"the product's run misses the target: error {prod_err['max']:.3e} > "
                         f"{target:g}")

    print("\nwhere the time goes:")
    st = sol.stats
    build = runs[-1][0] - st.wall_time
    rest = st.wall_time - st.rhs_time - st.jac_time - st.observables_time
    print(f"  product (last timed run, {runs[-1][0]:.3f} s): system build {build:.3f} s, "
          f"RHS {st.rhs_time:.3f} s ({st.n_rhs} calls), analytic Jacobian {st.jac_time:.3f} s "
          f"({st.n_jac}), observables {st.observables_time:.3f} s, IDA with its linear solver "
          f"and glue {rest:.3f} s ({st.n_steps} steps)")
    for b in base:
        s_ = b["spent"]
        fd = s_["FD Jacobian"] - s_["RHS in FD Jacobian"]
        named = s_["RHS"] + s_["FD Jacobian"] + s_["LU factorisations"] + s_["LU solves"]
        print(f"  baseline {b['h']:g} d ({b['out']['seconds']:.3f} s): RHS {s_['RHS']:.3f} s "
              f"+ {s_['RHS in FD Jacobian']:.3f} s in the FD Jacobian ({s_['n_rhs']} calls), "
              f"FD Jacobian's own work {fd:.3f} s ({s_['n_jac']}), sparse LU factorisations "
              f"{s_['LU factorisations']:.3f} s ({s_['n_lu']}), LU solves {s_['LU solves']:.3f} s "
              f"({s_['n_solves']}), scipy's BDF step logic and the rest "
              f"{b['out']['seconds'] - named:.3f} s")
    print(f"speedup_at_equal_pde_error={base_s / prod_s:.2f} product_seconds={prod_s:.3f} "
          f"baseline_seconds={base_s:.3f} target={target:g}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--section", choices=("all", "time", "pde"), default="all")
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--t-end", type=float, default=200.0, help="section time: end time")
    ap.add_argument("--spacing", type=float, default=0.5, help="section time: grid spacing in d")
    ap.add_argument("--repeats", type=int, default=3, help="section time: runs per solver")
    ap.add_argument("--target", type=float, default=0.005,
                    help="section pde: the error to meet (relative, 0.005 = 0.5 %%)")
    ap.add_argument("--grids", type=float, nargs="+", default=[0.5, 0.25, 0.125, 0.1],
                    help="section pde: the baseline's cell sizes in d, coarse to fine")
    ap.add_argument("--pde-repeats", type=int, default=5,
                    help="section pde: timed runs of the product (median)")
    ap.add_argument("--baseline-repeats", type=int, default=3,
                    help="section pde: timed runs per baseline grid (median), one run for a "
                         "grid whose first run takes 10 s or more")
    ap.add_argument("--baseline-rtol", type=float, default=1e-3,
                    help="section pde: the baseline's rtol (default 1e-3, solve_ivp's own; its "
                         "errors are those of 1e-4 to three digits, and it is faster)")
    ap.add_argument("--baseline-atol", type=float, default=1e-8)
    args = ap.parse_args(argv)
    args.grids = sorted(args.grids, reverse=True)
    shown = argv if argv is not None else sys.argv[1:]
    print(generated_by(["PYTHONPATH=.", ".venv/bin/python", "benchmarks/bench.py", *shown]) + "\n")
    start = time.perf_counter()
    if args.section in ("all", "time"):
        time_section(args)
    if args.section in ("all", "pde"):
        pde_section(args)
    print(f"(bench wall time {time.perf_counter() - start:.1f} s)", file=sys.stderr, flush=True)


if __name__ == "__main__":
    main()
