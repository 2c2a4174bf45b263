"""SUNDIALS CVODE (variable-order BDF) through scikit-sundae, with the
system's analytic Jacobian in its fixed CSC pattern.

Option ``jacobian`` says which Jacobian CVODE's Newton iteration uses:

``"current"``
    The Jacobian at the current Newton iterate.  CVODE's Krylov path is used
    for it: its Jacobian-vector products are exact products with ``J(t, y)``
    evaluated at each Newton iteration (scikit-sundae's ``jactimes``), and
    GMRES is preconditioned by the LU of ``I - gamma J`` formed at every
    linear set-up CVODE asks for, whatever its ``jok`` flag offers to reuse
    (band LU from LAPACK where the pattern is narrow, else SuperLU).  With a
    preconditioner that is the inverse of the matrix at the set-up, GMRES
    takes one or two iterations.
``"saved"`` (default)
    CVODE's own direct solver (band LU or SuperLU_MT, option
    ``linear_solver``) with the Jacobian CVODE saves and reuses for up to 50
    steps.

Why ``"current"`` exists: across the moving yield front of a start from rest a
saved Jacobian is stale, and CVODE then fails or crawls at tolerances IDA
passes (measured in docs/numerics.md "CVODE through the onset": at rtol
1e-4, atol 1e-8 on the default channel grid, "saved" fails at t = 1.78
after 11,600 steps, "current" finishes in 490 steps, IDA in 259).  The default stays
``"saved"`` while "current" is slower than IDA at loose rtol near the
threshold (1,371 steps against 238 at 26.1 deg, rtol 1e-3).  scikit-sundae
does not expose how often CVODE refreshes its saved Jacobian
(``CVodeSetJacEvalFrequency``), so the preconditioner is the way to a fresh
one.

The stepping to the output times and the restarts after failed steps are
those of :mod:`.sundials`, shared with IDA.
"""
from __future__ import annotations

import numpy as np

from ..option_specs import Choice, Integer
from . import sundials
from .base import BackendOutcome

OPTIONS = {
    "max_order": 5,          # BDF order limit, 1..5 (CVODE's default)
    "max_nonlin_iters": 3,   # Newton iterations per step (CVODE default 3)
    # nonlinear convergence failures per step.  With jacobian = "current",
    # 30 carries a start from rest through the sudden release of creeping
    # cells at the side wall (measured, 28 deg, rtol 1e-4, atol 1e-8: with
    # 10 the run crawls after a failed step near t = 7; with 30 it reaches
    # t = 20 in 490 steps)
    "max_conv_fails": 10,
    "first_step": 0.0,       # 0: CVODE estimates it
    "max_step": 0.0,         # 0: unbounded
    "min_step": 0.0,
    "max_steps": 500_000,    # total internal steps before giving up
    "nthreads": 1,           # SuperLU_MT threads
    "linear_solver": "auto",  # "auto", "band" or "sparse" (see mol.backends.sundials)
    "band_max_unknowns": 6000,
    "max_restarts": 10,      # restarts from the last accepted step after a failed step (sundials.drive)
    "jacobian": "saved",     # "saved" (CVODE's own reuse) or "current" (at each Newton iterate)
    "krylov_dim": 5,         # GMRES basis size for "current" (1-2 iterations are the rule)
}
JACOBIANS = ("current", "saved")
#: Allowed values of every option (:mod:`mol.option_specs`); times in the
#: system's time unit.
OPTION_SPECS = {**sundials.option_specs("CVODE"), "jacobian": Choice(*JACOBIANS),
                "krylov_dim": Integer(1, 500)}


tolerance_meaning = sundials.tolerance_meaning


validate = sundials.validate


def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    import sksundae as sun

    def rhsfn(t, u, du):
        du[:] = system.rhs(t, u)

    common = sundials.settings(options, rtol, atol)
    if options["jacobian"] == "saved":
        solver_args, fill, described = sundials.direct_solver(system.pattern, options)

        def jacfn(t, u, du, jj):
            fill(jj, system.jacobian(t, u))

        solver = sundials.built(lambda: sun.cvode.CVODE(rhsfn, method="BDF", jacfn=jacfn,
                                                        **solver_args, **common))
        setups = None
    else:
        solver_args, described, setups = _current_jacobian(sun, system, options)
        solver = sun.cvode.CVODE(rhsfn, method="BDF", **solver_args, **common)
    outcome = sundials.drive(solver, times, lambda: solver.init_step(float(times[0]), u0), options,
                    recorder, "CVODE", restart=solver.init_step)
    outcome.extra["linear_solver"] = described
    outcome.not_reported = sundials.not_reported("CVode")
    if setups is None:
        # CVODE re-forms I - gamma J from its saved Jacobian in most linear
        # set-ups without calling back, so the set-ups cannot be counted here
        outcome.not_reported["n_lin_setups"] = (
            "CVODE forms I - gamma J from its saved Jacobian without a callback in most "
            "set-ups, and scikit-sundae 1.2 does not pass CVodeGetNumLinSolvSetups on")
    else:
        outcome.n_lin_setups = setups[0]
    return outcome


def _current_jacobian(sun, system, options):
    """scikit-sundae's arguments for Newton on the Jacobian at the current
    iterate (module docstring): GMRES, a preconditioner that factors
    ``I - gamma J`` at every set-up, exact Jacobian-vector products.
    Returns the arguments, the solver in words and the set-up counter."""
    from .fixed_step_newton import NewtonMatrix

    matrix = NewtonMatrix(system)
    pattern = system.pattern
    # option linear_solver chooses the preconditioner's LU as it chooses
    # CVODE's direct solver: band only where the pattern is narrow
    kind, _, _ = sundials.linear_solver(pattern, options)
    if kind == "sparse" and matrix.band:
        matrix.band, matrix.kind = False, "SuperLU (splu)"
    setups = [0]
    current = {"y": None, "J": None}

    def jacobian_at(t, y):
        # the set-up and the next Jacobian-vector product often ask at the
        # same state: one evaluation serves both
        if current["y"] is None or not np.array_equal(current["y"], y):
            values = np.asarray(system.jacobian(t, y), dtype=float)
            current.update(y=np.array(y, dtype=float), values=values,
                           J=pattern.to_csc(values))
        return current

    def psetup(t, y, fy, jok, jnew, gamma):
        setups[0] += 1
        matrix.jac = jacobian_at(t, y)["values"]
        matrix.factor(float(gamma))
        jnew[0] = 1

    def psolve(t, y, fy, rv, zv, gamma, delta, lr):
        zv[:] = matrix.solve(np.asarray(rv, dtype=float))

    def jtsetup(t, y, fy):
        jacobian_at(t, y)

    def jtimes(t, y, fy, v, jv):
        jv[:] = current["J"] @ np.asarray(v, dtype=float)

    args = {"linsolver": "gmres", "krylov_dim": int(options["krylov_dim"]),
            "precond": sun.cvode.CVODEPrecond(psetup, psolve, side="left"),
            "jactimes": sun.cvode.CVODEJacTimes(jtsetup, jtimes)}
    return args, f"GMRES, preconditioned by the {matrix.kind} of I - gamma J(current)", setups
