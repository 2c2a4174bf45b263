"""scipy's stiff integrators (BDF, Radau, LSODA) given the analytic Jacobian.

The ``OdeSolver`` classes are stepped directly (rather than through
``solve_ivp``) so that steps are counted, observers see each step, and output
times are filled from each step's dense output.  BDF and Radau take the sparse
CSC Jacobian; LSODA takes it in LAPACK banded storage, whose bandwidths come
from the pattern.

What rtol means: the local error per step in scipy's weighted RMS norm, as
for SUNDIALS.  Radau's error estimate is of a lower order than the solution
it propagates, and its global error per unit rtol is about 20 times below
the other methods' (measured on the linear problems of
:mod:`problems.verification.tolerance`, docs/numerics.md "What rtol
means"), so Radau is given ``RTOL_SCALE["Radau"] rtol`` (atol as given):
one rtol then buys about the error it buys elsewhere.
"""
from __future__ import annotations

import numpy as np

from ..option_specs import Choice, Integer, Real
from .base import BackendOutcome

OPTIONS = {
    "method": "BDF",
    "first_step": None,
    "max_step": np.inf,
    "max_steps": 500_000,
}
#: The factor on rtol per scipy method (module docstring); 1 where absent.
RTOL_SCALE = {"Radau": 20.0}
#: Allowed values of every option (:mod:`mol.option_specs`).
OPTION_SPECS = {
    "method": Choice("BDF", "Radau", "LSODA"),
    "first_step": Real(0.0, open_low=True, allow_none=True, note="None: scipy estimates it"),
    "max_step": Real(0.0, open_low=True, allow_inf=True, note="inf: unbounded"),
    "max_steps": Integer(1),
}


def tolerance_meaning(options, info) -> str:
    """Local error per step in scipy's weighted RMS norm; Radau's rtol scaled."""
    scale = RTOL_SCALE.get(options["method"], 1.0)
    given = f", scipy {options['method']} given rtol x {scale:g}" if scale != 1 else ""
    return ("local error per step, weighted RMS norm with weights 1/(rtol |u| + atol) "
            f"(scipy){given}")


def _banded(pattern, values, lower, upper):
    ab = np.zeros((lower + upper + 1, pattern.n))
    ab[upper + pattern.indices - pattern.cols, pattern.cols] = values
    return ab


def array_rtol(options) -> bool:
    """LSODA takes rtol per unknown; scipy's BDF and Radau compare it as one
    number in their step-size control (an array fails there)."""
    return options["method"] == "LSODA"


def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    from scipy.integrate import BDF, LSODA, Radau

    pattern = system.pattern
    method = options["method"]
    classes = {"BDF": BDF, "Radau": Radau, "LSODA": LSODA}
    scale = RTOL_SCALE.get(method, 1.0)
    kwargs = dict(rtol=rtol * scale, atol=atol, max_step=options["max_step"],
                  first_step=options["first_step"], vectorized=False)
    if method == "LSODA":
        lower, upper = pattern.bandwidths()

        def jac(t, u):
            return _banded(pattern, system.jacobian(t, u), lower, upper)

        kwargs.update(lband=lower, uband=upper)
    else:
        def jac(t, u):
            return pattern.to_csc(system.jacobian(t, u))

    solver = classes[method](system.rhs, float(times[0]), np.array(u0, dtype=float),
                             float(times[-1]), jac=jac, **kwargs)
    steps, j_next = 0, 1
    while j_next < times.size:
        t_before = solver.t
        if steps >= options["max_steps"]:
            return BackendOutcome(-1, f"scipy {method} stopped at t = {solver.t:.6g} after "
                                  f"max_steps = {steps} steps", n_steps=steps,
                                  n_lin_setups=getattr(solver, "nlu", None),
                                  t_fail=solver.t, last_step=solver.step_size)
        message = solver.step()
        if solver.status == "failed":
            return BackendOutcome(-2, f"scipy {method} failed after t = {t_before:.6g} "
                                  f"(last step {solver.step_size}): {message}",
                                  n_steps=steps, n_lin_setups=getattr(solver, "nlu", None),
                                  t_fail=t_before, last_step=solver.step_size)
        steps += 1
        recorder.step(solver.t)
        dense = None
        while j_next < times.size and times[j_next] <= solver.t:
            t_out = float(times[j_next])
            if t_out == solver.t:
                u_out = solver.y
            else:
                dense = dense or solver.dense_output()
                u_out = dense(t_out)
            j_next += 1
            if recorder.record(t_out, u_out):
                return BackendOutcome(1, f"stopped by an observer at t = {t_out:.6g}",
                                      n_steps=steps, n_lin_setups=getattr(solver, "nlu", None))
    return BackendOutcome(0, "reached the final time", n_steps=steps,
                          n_lin_setups=getattr(solver, "nlu", None),
                          last_step=solver.step_size)
