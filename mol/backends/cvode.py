"""SUNDIALS CVODE (variable-order BDF) through scikit-sundae, with a direct
linear solver and the system's analytic Jacobian in its fixed CSC pattern.

The linear solver (band LU or SuperLU_MT, option ``linear_solver``), the
stepping to the output times and the restarts after failed steps are those
of :mod:`.sundials`, shared with IDA.
"""
from __future__ import annotations

from . import sundials
from .base import BackendOutcome

OPTIONS = {
    # BDF order limit, 1..5.  3, not CVODE's 5: on a right-hand side with
    # kinks (non-smooth in u) the high orders gain little; measured, order 3
    # reached an error of 1e-6 in 0.79 of the time of order 5
    # (benchmarks/order_study.py, docs/performance.md "Speed").
    "max_order": 3,
    "max_nonlin_iters": 3,   # Newton iterations per step (CVODE default 3)
    "max_conv_fails": 10,    # nonlinear convergence failures per step
    "first_step": 0.0,       # 0: CVODE estimates it
    "max_step": 0.0,         # 0: unbounded
    "min_step": 0.0,
    "max_steps": 500_000,    # total internal steps before giving up
    "nthreads": 1,           # SuperLU_MT threads
    "linear_solver": "auto",  # "auto", "band" or "sparse" (see mol.backends.sundials)
    "band_max_unknowns": 6000,
    "max_restarts": 10,      # restarts from the last accepted step after a failed step (sundials.drive)
}
#: Allowed values of every option (:mod:`mol.option_specs`); times in the
#: system's time unit.
OPTION_SPECS = sundials.option_specs("CVODE")


def validate(options) -> None:
    """The linear-solver options' values (before a run writes anything)."""
    sundials.validate(options)


def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    import sksundae as sun

    solver_args, fill, described = sundials.direct_solver(system.pattern, options)

    def rhsfn(t, u, du):
        du[:] = system.rhs(t, u)

    def jacfn(t, u, du, jj):
        fill(jj, system.jacobian(t, u))

    common = sundials.settings(options, rtol, atol)
    solver = sundials.built(lambda: sun.cvode.CVODE(rhsfn, method="BDF", jacfn=jacfn,
                                                    **solver_args, **common))
    outcome = sundials.drive(solver, times, lambda: solver.init_step(float(times[0]), u0), options,
                    recorder, "CVODE", restart=solver.init_step)
    outcome.extra["linear_solver"] = described
    # CVODE re-forms I - gamma J from its saved Jacobian in most linear
    # set-ups without calling back, so the set-ups cannot be counted here
    outcome.not_reported = {
        **sundials.not_reported("CVode"),
        "n_lin_setups": "CVODE forms I - gamma J from its saved Jacobian without a callback "
                        "in most set-ups, and scikit-sundae 1.2 does not pass "
                        "CVodeGetNumLinSolvSetups on"}
    return outcome
