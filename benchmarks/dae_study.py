"""ODE form against DAE form of the channel, measured side by side in one run.

1. The default run (28 deg, default grid, t = 0..200, rtol 1e-6): each
   form/backend, wall time, steps, error of Vs, Q and of the wall profile
   V_wall(z) against a tight CVODE reference (rtol 1e-10) of the ODE form.
2. Tolerance sweep: which (form, backend) finishes at rtol 1e-3 .. 1e-8
   (at most 20,000 steps each).
3. The algebraic components in or out of the error test (PETSc, where a
   per-component atol can take them out; IDA through scikit-sundae cannot).
4. Grid refinement (1, 0.5, 0.25 d) of Vs(10) and Q(10) for both forms.

    .venv/bin/python benchmarks/dae_study.py [--t-end 200] [--skip-grid]
"""
from __future__ import annotations

import argparse

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel, GranularChannelDAE
from problems.granular.app.runner import output_times
from problems.granular.app.solver_tuning import tuned


def rel_err(sol, ref, key):
    m = ref.t > 0
    a, b = np.asarray(sol[key])[m], np.asarray(ref[key])[m]
    if a.ndim == 2:      # profiles: error relative to the surface value
        return float(np.max(np.abs(a - b).max(axis=1) / np.abs(b[:, 0])))
    return float(np.max(np.abs(a - b) / np.abs(b)))


CASES = [("ode", "cvode", {}), ("dae", "ida", {}), ("ode", "ida", {}),
         ("dae", "petsc", {}), ("dae", "petsc", {"petsc": "-ts_type rosw"}),
         ("ode", "petsc", {})]


def build(form, params):
    return GranularChannelDAE(params) if form == "dae" else GranularChannel(params)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--skip-grid", action="store_true")
    args = ap.parse_args()
    params = ChannelParams(28.0)
    times = output_times(args.t_end)
    ref = mol.solve(GranularChannel(params), times, rtol=1e-10, atol=1e-14, **tuned("cvode"))
    assert ref.success, ref.message
    print(f"## 1. default run: 28 deg, {params.cells_y}x{params.cells_z}, t = 0..{args.t_end:g}, "
          f"rtol 1e-6, atol 1e-10\n")
    print("| form | backend | wall time [s] | steps | RHS evals | Jacobians | err Vs | err Q "
          "| err V_wall(z) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for form, method, opts in CASES:
        sol = mol.solve(build(form, params), times, method=method, rtol=1e-6, atol=1e-10,
                        **tuned(method, opts))
        name = method + (f" `{opts['petsc']}`" if opts else "")
        if not sol.success:
            print(f"| {form} | {name} | failed: {sol.message} |")
            continue
        st = sol.stats
        print(f"| {form} | {name} | {st.wall_time:.2f} | {st.n_steps} | {st.n_rhs} | {st.n_jac} "
              f"| {rel_err(sol, ref, 'Vs'):.1e} | {rel_err(sol, ref, 'Q'):.1e} "
              f"| {rel_err(sol, ref, 'V_wall'):.1e} |", flush=True)

    print("\n## 2. tolerance sweep (same scene): finished, error of Vs\n")
    rtols = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
    print("| form | backend | " + " | ".join(f"rtol {r:g}" for r in rtols) + " |")
    print("|---|---|" + "---|" * len(rtols))
    for form, method, opts in CASES[:4]:
        cells = []
        for rtol in rtols:
            sol = mol.solve(build(form, params), times, method=method, rtol=rtol,
                            atol=rtol * 1e-4, max_steps=20_000, **tuned(method, opts))
            cells.append(f"{rel_err(sol, ref, 'Vs'):.1e} ({sol.stats.wall_time:.1f} s)"
                         if sol.success else f"failed at t = {sol.t_fail:.3g}")
        print(f"| {form} | {method} | " + " | ".join(cells) + " |", flush=True)

    print("\n## 3. algebraic components in / out of PETSc's error test (rtol 1e-6)\n")
    print("| algebraic atol | wall time [s] | steps | rejected | err Vs | err V_wall(z) |")
    print("|---|---|---|---|---|---|")
    dae = GranularChannelDAE(params)
    for label, big in (("1e-10 (in the test)", 1e-10), ("1e+6 (out of the test)", 1e6)):
        atol = np.full(dae.n, 1e-10)
        atol[dae.algebraic_mask] = big
        sol = mol.solve(GranularChannelDAE(params), times, method="petsc", rtol=1e-6, atol=atol,
                        **tuned("petsc"))
        if not sol.success:
            print(f"| {label} | failed: {sol.message} |")
            continue
        st = sol.stats
        print(f"| {label} | {st.wall_time:.2f} | {st.n_steps} | {st.n_err_test_fails} | "
              f"{rel_err(sol, ref, 'Vs'):.1e} | {rel_err(sol, ref, 'V_wall'):.1e} |", flush=True)

    if args.skip_grid:
        return
    print("\n## 4. grid refinement at 28 deg (t = 10): both forms, rtol 1e-8\n")
    print("| spacing [d] | grid | Vs(10) ODE/CVODE | Vs(10) DAE/IDA | Q(10) ODE | Q(10) DAE |")
    print("|---|---|---|---|---|---|")
    t10 = [0, 1, 5, 10]
    out = {"ode": [], "dae": []}
    for h in (1.0, 0.5, 0.25):
        ny, nz = int(round(9.5 / h)), int(round(params.H / h))
        p = params.with_(ny=ny, nz=nz)
        row = {}
        for form, method in (("ode", "cvode"), ("dae", "ida")):
            sol = mol.solve(build(form, p), t10, method=method, rtol=1e-8, atol=1e-12,
                            **tuned(method))
            assert sol.success, sol.message
            row[form] = (sol["Vs"][-1], sol["Q"][-1])
            out[form].append(row[form])
        print(f"| {h} | {ny}x{nz} | {row['ode'][0]:.6f} | {row['dae'][0]:.6f} | "
              f"{row['ode'][1]:.6f} | {row['dae'][1]:.6f} |", flush=True)
    for form in ("ode", "dae"):
        v = np.array(out[form])
        ratio = (v[0] - v[1]) / (v[1] - v[2])
        print(f"\n{form}: observed order from the three grids: Vs {np.log2(abs(ratio[0])):.2f}, "
              f"Q {np.log2(abs(ratio[1])):.2f}")


if __name__ == "__main__":
    main()
