"""How far the channel's solve is from what a step costs at all: the time per
step of IDA and CVODE on the default grid (28 deg, 3,040 unknowns, t =
0..200, the command's tolerances) beside the same integrators on a linear
problem of the same size and band whose right-hand side and Jacobian cost
next to nothing (the per-step floor of the library and of ``mol``'s glue).

    PYTHONPATH=. .venv/bin/python benchmarks/step_floor.py [--repeats 3]

The floor problem: ``u' = A u + sin(2 pi t / 20) b`` on a 20 x 152 grid of cells
(3,040 unknowns), ``A`` the 9-point box stencil's matrix (bandwidths 21 and
21, as the channel's 21 and 20), ``A = D L - I`` with ``L`` the discrete
Laplacian on the unit cell spacing and ``D = 50`` (stiff: eigenvalues down to
about -600), a fixed CSR matrix; its right-hand side is one sparse product
and its Jacobian a copy of fixed values.  Both problems run through
:func:`mol.solve` with the same options, no observers, after one warm-up
solve; the parts are ``SolverStats``' timers (wall), the CPU is this
thread's.  "library and glue" is the rest: SUNDIALS' own work (its steps,
Newton iterations, band LU and solves), scikit-sundae's conversions and the
callbacks' Python lines.  Units: seconds, milliseconds per step.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
import scipy.sparse as sp

#: The command's tolerances (problems.granular.app.solver_tuning).
TOLERANCES = {"ida": (1e-4, 1e-8), "cvode": (1e-6, 1e-10)}
NY, NZ, DIFFUSIVITY = 20, 152, 50.0


def floor_system():
    """The linear problem of the module docstring, as a ``mol`` system."""
    import mol

    n = NY * NZ
    k, i = np.divmod(np.arange(n), NY)
    rows, cols, vals = [], [], []
    for dk in (-1, 0, 1):
        for di in (-1, 0, 1):
            kk, ii = k + dk, i + di
            inside = (kk >= 0) & (kk < NZ) & (ii >= 0) & (ii < NY)
            weight = -8.0 if (dk, di) == (0, 0) else 1.0
            rows.append(np.arange(n)[inside])
            cols.append((kk * NY + ii)[inside])
            vals.append(np.full(inside.sum(), weight))
    rows, cols, vals = (np.concatenate(a) for a in (rows, cols, vals))
    # insulated walls: each row sums to zero in L, then A = D L - I
    lap = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    lap = lap - sp.diags(np.asarray(lap.sum(axis=1)).ravel())
    a = (DIFFUSIVITY / 8.0 * lap - sp.identity(n)).tocsc()
    a.sort_indices()
    pattern = mol.SparsityPattern(n, a.indptr, a.indices)
    a_csr = a.tocsr()
    b = np.cos(np.pi * (np.arange(n) % NY) / NY)

    class Floor(mol.SemiDiscreteSystem):
        def __init__(self):
            self.n = n
            self.pattern = pattern

        def rhs(self, t, u):
            return a_csr @ u + np.sin(np.pi * t / 10.0) * b

        def jacobian(self, t, u):
            return a.data.copy()

        def initial_state(self):
            return np.zeros(n)

    return Floor()


def _measure(system, times, method: str) -> dict:
    import mol

    rtol, atol = TOLERANCES[method]
    start, cpu = time.perf_counter(), time.thread_time()
    sol = mol.solve(system, times, method=method, rtol=rtol, atol=atol, linear_solver="band")
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    if not sol.success:
        raise SystemExit(f"{method} failed: {sol.message}")
    s = sol.stats
    return {"wall": wall, "cpu": cpu, "rhs": s.rhs_time, "jac": s.jac_time,
            "obs": s.observables_time, "steps": s.n_steps, "n_rhs": s.n_rhs, "n_jac": s.n_jac,
            "rest": wall - s.rhs_time - s.jac_time - s.observables_time}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)

    from problems.granular.app.config import RunConfig
    from problems.granular.app.runner import build_system, output_times_of
    from problems.granular.model.params import ChannelParams

    config = RunConfig.of(ChannelParams(angle_deg=28.0))
    times = output_times_of(config)
    problems = {"channel": lambda: build_system(ChannelParams(angle_deg=28.0), "ode"),
                "floor": floor_system}
    rows = {}
    for method in ("ida", "cvode"):
        for name, build in problems.items():
            runs = [_measure(build(), times, method) for _ in range(args.repeats + 1)][1:]
            rows[method, name] = {key: statistics.median(r[key] for r in runs) for key in runs[0]}
    n = build_system(ChannelParams(angle_deg=28.0), "ode").n
    print(f"unknowns {n} (floor {NY * NZ}); band LU; t = {times[0]:g}..{times[-1]:g}, "
          f"{len(times)} outputs; medians of {args.repeats}")
    print("| method | problem | rtol, atol | steps | RHS / step | Jacobians / step | CPU [s] |"
          " wall [s] | rhs [ms/step] | Jacobian [ms/step] | observables [ms/step] |"
          " library and glue [ms/step] |"
          " per step [ms] | CPU per step [ms] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (method, name), r in rows.items():
        steps = r["steps"]
        rtol, atol = TOLERANCES[method]
        print(f"| {method} | {name} | {rtol:g}, {atol:g} | {steps:.0f} | "
              f"{r['n_rhs'] / steps:.2f} | {r['n_jac'] / steps:.3f} | {r['cpu']:.3f} | "
              f"{r['wall']:.3f} | {1e3 * r['rhs'] / steps:.3f} | {1e3 * r['jac'] / steps:.3f} | "
              f"{1e3 * r['obs'] / steps:.3f} | {1e3 * r['rest'] / steps:.3f} | {1e3 * r['wall'] / steps:.3f} | "
              f"{1e3 * r['cpu'] / steps:.3f} |")
    for method in ("ida", "cvode"):
        ch, fl = rows[method, "channel"], rows[method, "floor"]
        print(f"{method}_channel_over_floor_per_step_cpu="
              f"{(ch['cpu'] / ch['steps']) / (fl['cpu'] / fl['steps']):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
