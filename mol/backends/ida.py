"""SUNDIALS IDA (variable-order BDF for DAEs) through scikit-sundae, with a
direct linear solver (band LU or SuperLU_MT, chosen as for CVODE; the band
fed from compact storage, :mod:`.band_template`) and the analytic Jacobian;
or (``linear_solver=band-gmres``) GMRES preconditioned by LAPACK's band LU
of the iteration matrix, in compact band storage up to ``band_max_bytes``
(:func:`.sundials.band_preconditioned`); or (``linear_solver=sparse-gmres``) GMRES preconditioned by SuperLU's LU of the
iteration matrix in a fill-reducing ordering computed once, its factors up to
``lu_max_bytes`` (:func:`.sundials.sparse_preconditioned`).  ``auto``
takes the direct band LU up to ``band_max_unknowns`` and sparse-gmres above
(:func:`.sundials.linear_solver`; SuperLU_MT if sparse-gmres's factors
would pass ``lu_max_bytes``).

The system ``M y' = f(t, y)`` (``M`` the identity with zeros on the system's
``algebraic_mask``; an ODE system has no zeros) becomes the residual
``F(t, y, y') = M y' - f(t, y)`` with the iteration matrix
``dF/dy + c_j dF/dy' = c_j M - df/dy`` in the system's fixed CSC pattern
(which must hold the diagonal).

Initial values: ``y'(t0)`` is ``f`` on the differential components.  When
the algebraic equations do not hold at ``y0`` (a restart from a field whose
algebraic part is stale, say) IDA's own initial-condition calculation
(``IDACalcIC`` with ``IDA_YA_YDP_INIT``) corrects the algebraic components
and the derivatives before the first step; the corrected state replaces the
recorded initial output.  ``calc_ic="auto"`` does that exactly when some
algebraic residual is nonzero at ``y0``.

Restarts (option ``max_restarts``, :mod:`.sundials` as for CVODE): a step
that fails by repeated error-test or corrector failures is retried from the
last accepted step, re-initialised at order 1 with its own derivative there.

scikit-sundae 1.2 does not expose ``IDASetSuppressAlg``: the algebraic
components always take part in IDA's local error test.
"""
from __future__ import annotations

import numpy as np

from ..option_specs import Choice, Integer
from . import sundials
from .base import BackendOutcome, UnknownOptionError

OPTIONS = {
    "max_order": 5,          # BDF order limit, 1..5
    "max_nonlin_iters": 4,   # Newton iterations per step (IDA default 4)
    "max_conv_fails": 10,
    "max_restarts": 10,      # restarts from the last accepted step after a failed one
    "first_step": 0.0,       # 0: IDA estimates it
    "max_step": 0.0,
    "min_step": 0.0,
    "max_steps": 500_000,
    "nthreads": 1,
    "calc_ic": "auto",       # "auto", "always" or "never"
    "linear_solver": "auto",  # "auto", "band", "sparse" (as for CVODE), "band-gmres" or "sparse-gmres"
    "band_max_unknowns": sundials.BAND_MAX_UNKNOWNS,
    "band_max_bytes": sundials.BAND_MAX_BYTES,  # band: its band and LU; band-gmres: its band LU
    "lu_max_bytes": sundials.LU_MAX_BYTES,  # sparse-gmres: its LU factors
}
CALC_IC = ("auto", "always", "never")
#: Allowed values of every option (:mod:`mol.option_specs`), as for CVODE;
#: times in the system's time unit.
OPTION_SPECS = {**sundials.option_specs("IDA"), "calc_ic": Choice(*CALC_IC),
                "linear_solver": Choice(*sundials.IDA_LINEAR_SOLVERS)}


tolerance_meaning = sundials.tolerance_meaning


validate = sundials.validate


def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    import sksundae as sun

    pattern = system.pattern
    n = system.n
    mask = system.algebraic_mask
    algebraic = np.zeros(n, bool) if mask is None else np.asarray(mask, dtype=bool)
    mass = (~algebraic).astype(float)
    diag = pattern.slots(np.arange(n), np.arange(n))

    common = sundials.settings(options, rtol, atol)

    def resfn(t, y, yp, res):
        res[:] = mass * yp - system.rhs(t, y)

    kind, lower, upper = sundials.linear_solver(pattern, options, krylov=True)
    if kind == "sparse-gmres":
        try:
            solver_args, described, setups = sundials.sparse_preconditioned(sun, system, mass,
                                                                           options)
            jacobian = {}
        except UnknownOptionError:
            if options["linear_solver"] != "auto":
                raise
            kind = "sparse"                # auto: past lu_max_bytes, SuperLU_MT
    band = None
    if kind == "band-gmres":
        solver_args, described, setups = sundials.band_preconditioned(sun, system, mass,
                                                                     lower, upper)
        jacobian = {}
    elif kind != "sparse-gmres":
        solver_args, fill, band = sundials.linear_solver_args(pattern, kind, lower, upper,
                                                              int(options["nthreads"]))
        described = f"{kind} (bandwidths {lower}, {upper})"
        setups = [0]

        def jacfn(t, y, yp, res, cj, jj):
            # IDA's direct linear solver asks for the whole iteration matrix
            # at every set-up (it keeps no Jacobian of its own): one call,
            # one set-up
            setups[0] += 1
            vals = -system.jacobian(t, y)
            vals[diag] += cj * mass
            fill(jj, vals)
        jacobian = {"jacfn": jacfn}

    t0 = float(times[0])
    f0 = system.rhs(t0, u0)
    yp0 = np.where(algebraic, 0.0, f0)
    inconsistent = bool(np.any(f0[algebraic] != 0))
    calc = {"auto": inconsistent, "always": algebraic.any(), "never": False}[options["calc_ic"]]
    span = float(times[-1]) - t0
    solver = sundials.built(lambda: sun.ida.IDA(
        resfn, **jacobian, **solver_args, **common,
        algebraic_idx=[int(i) for i in np.flatnonzero(algebraic)] or None,
        calc_initcond="yp0" if calc else None,
        calc_init_dt=min(1e-3 * span, float(times[1]) - t0)))
    info = {"linear_solver": described, "calc_ic": calc,
            "initial_algebraic_residual": float(np.max(np.abs(f0[algebraic]), initial=0.0))}

    def start():
        try:
            res = solver.init_step(t0, u0, yp0)
        except RuntimeError as exc:        # scikit-sundae raises for IDACalcIC failures
            return _Failed(f"consistent initial values not found: {exc}")
        if calc and res.success:
            recorder.amend_first(t0, res.y)
            info["max_algebraic_change"] = float(np.max(np.abs(res.y - u0)[algebraic]))
        return res

    def restart(t, y):
        # from an accepted state: its own derivative (the algebraic parts hold
        # there to the tolerance), order 1, no history, as CVODE's restart
        y = np.asarray(y, dtype=float)
        return solver.init_step(float(t), y, np.where(algebraic, 0.0, system.rhs(float(t), y)))

    from sksundae import _cy_ida

    # the library allocates its Jacobian array at the solver's first start
    with sundials.band_handover(band, _cy_ida):
        outcome = sundials.drive(solver, times, start, options, recorder, "IDA",
                                 restart=restart)
    outcome.extra.update(info)
    outcome.n_lin_setups = setups[0]
    outcome.not_reported = sundials.not_reported("IDA")
    return outcome


class _Failed:
    success = False
    status = -20

    def __init__(self, message: str) -> None:
        self.message = message
