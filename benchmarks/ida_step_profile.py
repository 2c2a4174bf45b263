"""Where IDA's time goes per step on the default grid (28 deg, 3,040
unknowns, t = 0..200, rtol 1e-4, atol 1e-8: what ``granular-flow run
--angle 28`` solves), for each linear solver of IDA.

    PYTHONPATH=. .venv/bin/python benchmarks/ida_step_profile.py [--repeats 3]
        [--solvers band band-gmres sparse sparse-gmres]

Each solve is :func:`mol.solve` on the system the command builds, with no
observers, after one warm-up solve.  The parts are timed inside the process
(CPU time of this thread, so that a loaded machine counts less; wall time
beside it):

* rhs, Jacobian, observables: ``SolverStats``' own timers (wall);
* linear set-up: the Jacobian's values written into the compact band the
  library copies its band matrix from (``band``), or the LU of ``c_j M - J``
  (``NewtonMatrix.factor``: LAPACK's band LU for ``band-gmres``, SuperLU in
  its ordering computed once for ``sparse-gmres``); SuperLU_MT's
  factorisation happens inside the library (``sparse``) and counts there;
* linear solve: the back-substitutions of ``band-gmres`` and
  ``sparse-gmres`` (``NewtonMatrix.solve``); the direct solvers' solves
  happen inside the library;
* library and callback glue: the rest: SUNDIALS' own work (its BDF steps,
  Newton iterations, GMRES, its direct LU), scikit-sundae's conversions
  between its vectors and numpy arrays, and the Python lines of the
  callbacks outside the parts above.

The table rows are medians over the repeats; each ends with the time per
step.  The last lines are ``band_gmres_over_band_cpu=R`` and
``sparse_gmres_over_band_cpu=R`` (CPU time against the band LU's).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

#: The command's tolerances for IDA (problems.granular.app.solver_tuning).
RTOL, ATOL = 1e-4, 1e-8


def _timed(owner, name: str, totals: dict, key: str):
    """Wrap ``owner.name`` so that its wall time adds into ``totals[key]``."""
    from step_floor import _timed as timed

    setattr(owner, name, timed(getattr(owner, name), totals, key))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--solvers", nargs="+",
                    default=["band", "band-gmres", "sparse", "sparse-gmres"])
    args = ap.parse_args(argv)

    import mol
    from mol.backends import sundials
    from mol.backends.newton_matrix import NewtonMatrix
    from problems.granular.app.runner import build_system, output_times_of
    from problems.granular.app.config import RunConfig
    from problems.granular.model.params import ChannelParams

    config = RunConfig.of(ChannelParams(angle_deg=28.0))
    times = output_times_of(config)
    totals = {"setup": 0.0, "solve": 0.0}
    _timed(NewtonMatrix, "factor", totals, "setup")
    _timed(NewtonMatrix, "solve", totals, "solve")
    plain_args = sundials.linear_solver_args

    def linear_solver_args(*a, **kw):
        solver_args, fill, band = plain_args(*a, **kw)

        def timed_fill(jj, values):
            start = time.perf_counter()
            fill(jj, values)
            totals["setup"] += time.perf_counter() - start
        return solver_args, timed_fill, band
    sundials.linear_solver_args = linear_solver_args

    # the solvers take turns in each round (round 0 the warm-up), so that a
    # change of the machine's load falls on all of them alike
    runs = {solver: [] for solver in args.solvers}
    info = {}
    for k in range(args.repeats + 1):
        for solver in args.solvers:
            system = build_system(ChannelParams(angle_deg=28.0), "ode")
            totals.update(setup=0.0, solve=0.0)
            start, cpu = time.perf_counter(), time.thread_time()
            sol = mol.solve(system, times, method="ida", rtol=RTOL, atol=ATOL,
                            linear_solver=solver)
            wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
            info[solver] = sol.info.get("linear_solver", "")
            if k == 0:
                continue                    # the warm-up
            s = sol.stats
            rest = wall - s.rhs_time - s.jac_time - s.observables_time - totals["setup"] \
                - totals["solve"]
            runs[solver].append({"wall": wall, "cpu": cpu, "rhs": s.rhs_time,
                                 "jac": s.jac_time, "setup": totals["setup"],
                                 "solve": totals["solve"], "obs": s.observables_time,
                                 "rest": rest, "steps": s.n_steps, "n_rhs": s.n_rhs,
                                 "n_jac": s.n_jac, "Vs": float(sol["Vs"][-1]),
                                 "Q": float(sol["Q"][-1])})
    rows = {}
    for solver, mine in runs.items():
        rows[solver] = {key: statistics.median(r[key] for r in mine) for key in mine[0]}
        rows[solver]["info"] = info[solver]

    print(f"unknowns {system.n}; IDA, rtol {RTOL:g}, atol {ATOL:g}, t = {times[0]:g}.."
          f"{times[-1]:g}, {len(times)} outputs; medians of {args.repeats}")
    print("| linear solver | steps | CPU [s] | wall [s] | rhs [s] | Jacobian [s] | linear set-up [s]"
          " | linear solve [s] | observables [s] | library and glue [s] | per step [ms] |"
          " Vs(200) | Q(200) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for solver, r in rows.items():
        print(f"| {solver} | {r['steps']:.0f} | {r['cpu']:.3f} | {r['wall']:.3f} | "
              f"{r['rhs']:.3f} ({r['n_rhs']:.0f}) | {r['jac']:.3f} ({r['n_jac']:.0f}) | "
              f"{r['setup']:.3f} | {r['solve']:.3f} | {r['obs']:.3f} | {r['rest']:.3f} | "
              f"{1e3 * r['wall'] / r['steps']:.2f} | {r['Vs']:.6f} | {r['Q']:.5f} |")
    for solver, r in rows.items():
        print(f"{solver}: {r['info']}")
    for other in ("band-gmres", "sparse-gmres"):
        if "band" in rows and other in rows:
            print(f"{other.replace('-', '_')}_over_band_cpu="
                  f"{rows[other]['cpu'] / rows['band']['cpu']:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
