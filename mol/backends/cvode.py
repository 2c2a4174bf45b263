"""SUNDIALS CVODE (variable-order BDF) through scikit-sundae, with the
system's analytic Jacobian in its fixed CSC pattern.

Option ``jacobian`` says which Jacobian CVODE's Newton iteration uses:

``"current"`` (default)
    The Jacobian at the current Newton iterate: full Newton.  CVODE's Krylov
    path is used for it: its Jacobian-vector products are exact products
    with ``J(t, y)`` at each Newton iterate (scikit-sundae's ``jactimes``),
    and GMRES is preconditioned by the LU of ``I - gamma J`` at that same
    iterate and ``gamma`` (band LU from LAPACK where the pattern is narrow,
    else SuperLU; :class:`.newton_matrix.NewtonMatrix`), so that one GMRES
    iteration solves the Newton system.  Cost: one Jacobian and one
    factorisation per Newton iteration.  ``linear_solver=sparse-gmres``
    takes SuperLU in a fill-reducing ordering computed once for the pattern
    (:class:`.fixed_order_lu.FixedOrderLU`, its factors up to
    ``lu_max_bytes``) instead of the band LU; ``auto`` takes it above
    ``band_max_unknowns`` (:func:`_preconditioner_matrix`).
``"saved"``
    CVODE's own direct solver (band LU or SuperLU_MT, option
    ``linear_solver``; the band fed from compact storage,
    :mod:`.band_template`) with the Jacobian CVODE saves and reuses for up
    to 50 steps.

Why ``"current"`` is the default: across the moving yield front of a start
from rest a saved Jacobian is stale, and CVODE then fails or crawls at
tolerances IDA passes (docs/numerics.md "CVODE through the onset": at rtol
1e-4, atol 1e-8 on the default channel grid, "saved" fails at t = 1.78 after
11,600 steps).  A preconditioner factored only at CVODE's own linear set-ups
(every 20 steps, or when gamma changes by 30 %) is stale in the same way:
GMRES then does not converge in ``krylov_dim`` iterations, each such solve is
a convergence failure, and at 26.1 deg, rtol 1e-3 the run crawled at
h = 8e-10 for 1,200 steps (1,371 steps to t = 20).  Factored at every Newton
iterate, CVODE takes fewer steps than IDA at every angle and rtol measured
(the table in docs/numerics.md).  scikit-sundae does not expose how often
CVODE refreshes its saved Jacobian (``CVodeSetJacEvalFrequency``), so the
preconditioner is the way to a fresh one.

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
    # nonlinear convergence failures per step; 10 carries jacobian = "current"
    # through every start from rest measured (seven angles, rtol 1e-3..1e-8,
    # default and x2 grids: docs/numerics.md "CVODE through the onset")
    "max_conv_fails": 10,
    "first_step": 0.0,       # 0: CVODE estimates it
    "max_step": 0.0,         # 0: unbounded
    "min_step": 0.0,
    "max_steps": 500_000,    # total internal steps before giving up
    "nthreads": 1,           # SuperLU_MT threads
    "linear_solver": "auto",  # "auto", "band", "sparse" (see mol.backends.sundials) or "sparse-gmres"
    "band_max_unknowns": sundials.BAND_MAX_UNKNOWNS,
    "band_max_bytes": sundials.BAND_MAX_BYTES,  # the direct band and its LU (saved Jacobian)
    "lu_max_bytes": sundials.LU_MAX_BYTES,  # sparse-gmres: the LU factors of the preconditioner
    "max_restarts": 10,      # restarts from the last accepted step after a failed step (sundials.drive)
    "jacobian": "current",   # "current" (at each Newton iterate) or "saved" (CVODE's own reuse)
    "krylov_dim": 5,         # GMRES basis size for "current" (one iteration is the rule)
}
JACOBIANS = ("current", "saved")
#: Allowed values of every option (:mod:`mol.option_specs`); times in the
#: system's time unit.
OPTION_SPECS = {**sundials.option_specs("CVODE"), "jacobian": Choice(*JACOBIANS),
                "krylov_dim": Integer(1, 500),
                "linear_solver": Choice(*sundials.LINEAR_SOLVERS, "sparse-gmres")}


tolerance_meaning = sundials.tolerance_meaning


def validate(options) -> None:
    """The step controls (:func:`.sundials.validate`), and ``sparse-gmres``
    only with ``jacobian = current`` (it is that path's preconditioner)."""
    sundials.validate(options)
    if options.get("linear_solver") == "sparse-gmres" and options.get("jacobian") == "saved":
        raise sundials.UnknownOptionError(
            "linear_solver = sparse-gmres is invalid with jacobian = saved: allowed "
            "linear_solver = auto, band or sparse (CVODE's direct solvers), or "
            "jacobian = current")


def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    import sksundae as sun

    def rhsfn(t, u, du):
        du[:] = system.rhs(t, u)

    common = sundials.settings(options, rtol, atol)
    if options["jacobian"] == "saved":
        solver_args, fill, band, described = sundials.direct_solver(system.pattern, options)

        def jacfn(t, u, du, jj):
            fill(jj, system.jacobian(t, u))

        solver = sundials.built(lambda: sun.cvode.CVODE(rhsfn, method="BDF", jacfn=jacfn,
                                                        **solver_args, **common))
        setups = None
    else:
        solver_args, described, setups = _current_jacobian(sun, system, options)
        solver = sun.cvode.CVODE(rhsfn, method="BDF", **solver_args, **common)
        band = None
    from sksundae import _cy_cvode

    # the library allocates its Jacobian array at the solver's first start
    with sundials.band_handover(band, _cy_cvode):
        outcome = sundials.drive(solver, times, lambda: solver.init_step(float(times[0]), u0),
                                 options, recorder, "CVODE", restart=solver.init_step)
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


def _preconditioner_matrix(system, options):
    """The :class:`~.newton_matrix.NewtonMatrix` of ``I - gamma J`` for the
    ``linear_solver`` option: ``band``, LAPACK's band LU where the pattern
    is narrow, at any size (its band storage is (2 l + u + 1) x n);
    ``sparse``, SuperLU with its ordering redone per factorisation;
    ``sparse-gmres``, SuperLU in the ordering computed once (refused past
    ``lu_max_bytes``); ``auto``, the band LU up to ``band_max_unknowns``
    where narrow and sparse-gmres's LU above (the band LU if that would pass
    ``lu_max_bytes``).  Above the limit the band LU's time jumped: at
    rtol 1e-6 on the channel (28 deg, t = 0..20) the band LU took 0.86 of
    sparse-gmres's time at 9,984 unknowns, 7.0 times it at 15,040 and 4.2
    times at 29,880 (docs/performance.md, "CVODE's preconditioner against
    the grid")."""
    from .newton_matrix import NewtonMatrix

    choice = options["linear_solver"]
    lower, upper = system.pattern.bandwidths()
    narrow = lower + upper + 1 <= max(system.n // 4, 3)
    if choice == "sparse":
        return NewtonMatrix(system, "superlu")
    if choice == "sparse-gmres" or (choice == "auto" and system.n > options["band_max_unknowns"]):
        matrix = NewtonMatrix(system, "fixed-order")
        try:
            sundials.check_lu_bytes(matrix.fixed, options)
        except sundials.UnknownOptionError:
            if choice != "auto":
                raise
        else:
            return matrix
    return NewtonMatrix(system, "band" if narrow else "superlu")


def _current_jacobian(sun, system, options):
    """scikit-sundae's arguments for Newton on the Jacobian at the current
    iterate (module docstring): GMRES, a preconditioner that factors
    ``I - gamma J`` at every Newton iterate and gamma, exact Jacobian-vector
    products.  Returns the arguments, the solver in words and the counter of
    factorisations (the run's linear set-ups)."""
    pattern = system.pattern
    matrix = _preconditioner_matrix(system, options)
    setups = [0]
    current = {"y": None, "J": None}
    factored = {"y": None, "gamma": None}

    def jacobian_at(t, y):
        # the Jacobian-vector products and the factorisation ask at the same
        # Newton iterate: one evaluation serves both
        if current["y"] is None or not np.array_equal(current["y"], y):
            values = np.asarray(system.jacobian(t, y), dtype=float)
            current.update(y=np.array(y, dtype=float), values=values,
                           J=pattern.to_csc(values))
        return current

    def psetup(t, y, fy, jok, jnew, gamma):
        # nothing to prepare: psolve factors at the iterate it is given
        jnew[0] = 1

    def psolve(t, y, fy, rv, zv, gamma, delta, lr):
        # the LU of I - gamma J at this Newton iterate and this gamma, so that
        # the preconditioner is the inverse of GMRES's matrix and one GMRES
        # iteration solves the Newton system exactly.  With a preconditioner
        # kept from CVODE's last set-up (up to 20 steps and a 30 % change of
        # gamma old) GMRES stopped at its tolerance or at krylov_dim
        # iterations, short of the Newton correction, across the moving yield
        # front, and at 26.1 deg, rtol 1e-3 the run crawled at h = 8e-10 for
        # 1,200 steps (docs/numerics.md "CVODE through the onset")
        gamma = float(gamma)
        if factored["gamma"] != gamma or not np.array_equal(factored["y"], y):
            matrix.jac = jacobian_at(t, y)["values"]
            matrix.factor(gamma)
            factored.update(y=np.array(y, dtype=float), gamma=gamma)
            setups[0] += 1
        zv[:] = matrix.solve(np.asarray(rv, dtype=float))

    def jtsetup(t, y, fy):
        jacobian_at(t, y)

    def jtimes(t, y, fy, v, jv):
        jv[:] = current["J"] @ np.asarray(v, dtype=float)

    args = {"linsolver": "gmres", "krylov_dim": int(options["krylov_dim"]),
            "precond": sun.cvode.CVODEPrecond(psetup, psolve, side="left"),
            "jactimes": sun.cvode.CVODEJacTimes(jtsetup, jtimes)}
    return args, f"GMRES, preconditioned by the {matrix.kind} of I - gamma J(current)", setups
