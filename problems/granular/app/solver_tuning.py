"""The channel's tuning of the backends: the backend options a granular run
uses unless told otherwise, on top of mol's defaults (which are the
libraries' own).

Every run of the application (command line, scene, Python API, studies)
takes its options through :func:`tuned`, so that what the channel was
measured with stays the same while mol's defaults serve any other system.
Units: times in sqrt(d/g).
"""
from __future__ import annotations

from mol.backends.petsc_options import parse_options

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
