"""The channel's tuning of the backends: the backend and the tolerances a
granular run uses unless told otherwise, and the backend options on top of
mol's defaults (which are the libraries' own).

Every run of the application (command line, scene, Python API, studies)
takes its options through :func:`tuned`, so that what the channel was
measured with stays the same while mol's defaults serve any other system.
Units: times in sqrt(d/g).
"""
from __future__ import annotations

#: The default integrator and its tolerances: IDA (BDF) at rtol 1e-4, the
#: loosest setting whose time error stays below a tenth of the default grid's
#: space error (docs/accuracy.md "Accuracy against the PDE"); IDA takes fewer steps than
#: CVODE at loose tolerances and finishes at every paper angle.
DEFAULT_BACKEND = "ida"
DEFAULT_RTOL = 1e-4
DEFAULT_ATOL = 1e-8
#: Default tolerances per backend where they differ: CVODE and the scipy
#: integrators keep rtol 1e-6, atol 1e-10, chosen when they failed or crawled
#: at rtol 1e-4 on the graded grid (CVODE with its saved Jacobian: 8,825 steps
#: and 10 restarts, then a failure at t = 4.6, at 28 deg; with Newton on the
#: current Jacobian, its default now, it finishes at rtol 1e-3 to 1e-8:
#: docs/numerics.md "CVODE through the onset"); PETSc's BDF finishes at 1e-4
#: like IDA.
LOOSE_TOLERANCE_BACKENDS = ("ida", "petsc")
TIGHT_RTOL, TIGHT_ATOL = 1e-6, 1e-10


def default_tolerances(backend: str, form: str | None = None) -> tuple[float, float]:
    """``(rtol, atol)`` a run on ``backend`` (in ``form``, ``"ode"`` or
    ``"dae"``) uses unless told otherwise; the same for both forms (IDA on
    the DAE form finishes at every rtol from 1e-4 to 1e-8 at the seven paper
    angles on the default grid: docs/numerics.md "DAE form")."""
    if backend in LOOSE_TOLERANCE_BACKENDS:
        return DEFAULT_RTOL, DEFAULT_ATOL
    return TIGHT_RTOL, TIGHT_ATOL


#: Backend options per method that differ from mol's (the libraries') defaults.
#: CVODE: BDF order limit 3, not CVODE's 5.  The right-hand side has kinks
#: (non-smooth in u, at the yield threshold and the wall friction's
#: regularisation), where the high orders gain little; order 3 reached an
#: error of 1e-6 in 0.79 of the time of order 5 (benchmarks/order_study.py,
#: docs/performance.md "Speed").
TUNING: dict[str, dict] = {
    "cvode": {"max_order": 3},
}
#: What a PETSc run gets when its options name no ``-ts_type``: BDF of order
#: 4, the fastest and most accurate of the orders measured on the channel
#: (docs/numerics.md, "PETSc TS backend"); PETSc's own BDF order is 2.
PETSC_METHOD = "-ts_type bdf -ts_bdf_order 4"


def tuned(method: str, options: dict | None = None) -> dict:
    """``options`` for ``method`` with the channel's tuning under them: the
    caller's values win, and a PETSc options string that names no
    ``-ts_type`` gets :data:`PETSC_METHOD` before it."""
    from mol.backends.petsc_options import parse_options

    options = dict(options or {})
    out = {**TUNING.get(method, {}), **options}
    if method == "petsc":
        text = str(out.get("petsc", "") or "")
        try:
            names = {name for name, _ in parse_options(text)}
        except ValueError:
            return out                     # refused, with its reason, by mol's checks
        if "ts_type" not in names:
            out["petsc"] = f"{PETSC_METHOD} {text}".strip()
    return out
