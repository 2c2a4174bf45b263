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
solve; the CPU is this thread's.  The parts of a step (wall times):

* rhs, Jacobian, observables: ``SolverStats``' timers (the model's own work);
* linear set-up, linear solve: ``mol``'s own LU of the iteration matrix
  (``NewtonMatrix.factor`` and ``.solve``: CVODE's preconditioner); IDA's
  direct band LU and its solves are SUNDIALS' own and count there;
* library: the time inside the library's calls (``init_step``, ``step``)
  less the time inside the callbacks it makes: SUNDIALS' own work (its BDF
  steps, Newton and Krylov iterations, band LU and solves) and
  scikit-sundae's conversions between its vectors and numpy arrays;
* callbacks' Python: the time inside the callbacks (residual or right-hand
  side, Jacobian, preconditioner, Jacobian-vector product) less the model's
  and ``mol``'s LU work in them: the glue's Python lines and numpy calls;
* driver: the rest, ``mol``'s loop outside the library's calls (steps,
  recording the outputs) less the observables.

The callbacks and the library's calls are timed by wrapping the
constructors of scikit-sundae's solvers (``sksundae.ida.IDA``,
``sksundae.cvode.CVODE``) for the benchmark's runs.  Units: seconds,
milliseconds per step.
"""
from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from contextlib import contextmanager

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


def _timed(fn, totals: dict, key: str):
    """``fn`` with its wall time added into ``totals[key]`` (None stays None;
    the signature is ``fn``'s, which scikit-sundae inspects)."""
    if fn is None:
        return None

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[key] += time.perf_counter() - start
    return wrapper


@contextmanager
def instrumented(totals: dict):
    """While inside: the solvers ``mol`` builds have their callbacks timed
    into ``totals["callbacks"]`` and their ``init_step`` and ``step`` into
    ``totals["library"]``; ``mol``'s LU into ``totals["setup"]`` and
    ``totals["solve"]``."""
    import sksundae.cvode
    import sksundae.ida
    from mol.backends.newton_matrix import NewtonMatrix

    plain = {(m, name): getattr(m, name) for m, name in
             ((sksundae.ida, "IDA"), (sksundae.cvode, "CVODE"))}
    lu = {name: getattr(NewtonMatrix, name) for name in ("factor", "solve")}

    def built(make):
        def constructor(fn, **options):
            for key in ("precond", "jactimes"):
                if options.get(key) is not None:
                    options[key].setupfn = _timed(options[key].setupfn, totals, "callbacks")
                    options[key].solvefn = _timed(options[key].solvefn, totals, "callbacks")
            if options.get("jacfn") is not None:
                options["jacfn"] = _timed(options["jacfn"], totals, "callbacks")
            solver = make(_timed(fn, totals, "callbacks"), **options)
            solver.init_step = _timed(solver.init_step, totals, "library")
            solver.step = _timed(solver.step, totals, "library")
            return solver
        return constructor

    try:
        for (module, name), make in plain.items():
            setattr(module, name, built(make))
        NewtonMatrix.factor = _timed(lu["factor"], totals, "setup")
        NewtonMatrix.solve = _timed(lu["solve"], totals, "solve")
        yield totals
    finally:
        for (module, name), make in plain.items():
            setattr(module, name, make)
        for name, fn in lu.items():
            setattr(NewtonMatrix, name, fn)


def _measure(system, times, method: str) -> dict:
    import mol

    rtol, atol = TOLERANCES[method]
    with instrumented(dict.fromkeys(("callbacks", "library", "setup", "solve"), 0.0)) as spent:
        start, cpu = time.perf_counter(), time.thread_time()
        sol = mol.solve(system, times, method=method, rtol=rtol, atol=atol,
                        linear_solver="band")
        wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    if not sol.success:
        raise SystemExit(f"{method} failed: {sol.message}")
    s = sol.stats
    model = s.rhs_time + s.jac_time
    return {"wall": wall, "cpu": cpu, "rhs": s.rhs_time, "jac": s.jac_time,
            "obs": s.observables_time, "steps": s.n_steps, "n_rhs": s.n_rhs, "n_jac": s.n_jac,
            "setup": spent["setup"], "solve": spent["solve"],
            "library": spent["library"] - spent["callbacks"],
            "python": spent["callbacks"] - model - spent["setup"] - spent["solve"],
            "driver": wall - spent["library"] - s.observables_time}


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
    parts = ("rhs", "jac", "obs", "setup", "solve", "library", "python", "driver")
    print("| method | problem | rtol, atol | steps | RHS / step | Jacobians / step | CPU [s] |"
          " wall [s] | rhs | Jacobian | observables | linear set-up | linear solve | library |"
          " callbacks' Python | driver | per step | CPU per step |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for (method, name), r in rows.items():
        steps = r["steps"]
        rtol, atol = TOLERANCES[method]
        per_step = " | ".join(f"{1e3 * r[k] / steps:.3f}" for k in parts)
        print(f"| {method} | {name} | {rtol:g}, {atol:g} | {steps:.0f} | "
              f"{r['n_rhs'] / steps:.2f} | {r['n_jac'] / steps:.3f} | {r['cpu']:.3f} | "
              f"{r['wall']:.3f} | {per_step} | {1e3 * r['wall'] / steps:.3f} | "
              f"{1e3 * r['cpu'] / steps:.3f} |")
    print("(the parts and the last two columns in ms per step)")
    for method in ("ida", "cvode"):
        ch, fl = rows[method, "channel"], rows[method, "floor"]
        print(f"{method}_channel_over_floor_per_step_cpu="
              f"{(ch['cpu'] / ch['steps']) / (fl['cpu'] / fl['steps']):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
