"""What rtol means under PETSc TS: the tolerances TS is given, so that a
run's error per unit rtol is IDA's.

IDA's error is proportional to rtol (it varies its order; on the channel at
28 deg the largest relative error of Vs and Q over t = 0..20 is 0.014 to
0.072 rtol for rtol 1e-3..1e-8).  PETSc's methods at the same rtol are not:
BDF runs at a fixed order (4 in those runs) with the error per step controlled, so
its error grows as ``rtol^0.8`` (0.10 rtol at 1e-3 up to 0.90 rtol at 1e-8,
up to 27 times IDA's); Rosenbrock-W ``ra34pw2`` and ARKIMEX 3 control the
error of their embedded lower-order solution and propagate the higher
one, Rosenbrock-W then 0.005 to 0.044 rtol.  All three measure the error in
the same weighted RMS norm as IDA (``-ts_adapt_wnormtype 2``, PETSc's
default; the infinity norm made BDF 1.5 to 7 times more accurate, not
proportional).  So TS gets ``rtol s`` and ``atol min(s, 1)`` with

    ``s = min(c (rtol / 1e-3)^e, max(1, 1e-3 / rtol))``

(a tolerance is loosened, for Rosenbrock-W, only up to rtol 1e-3: at 4e-3
it stalls at the onset on the default grid)
and ``(c, e)`` of :data:`TOLERANCE_MAP` for the method, fitted to those
measurements (docs/numerics.md, "PETSc TS backend").  BDF at PETSc's own
order 2 (mol's default method) has an error per unit rtol growing as
``rtol^-1/3`` (its global error as ``tol^(2/3)``); its ``(0.05, 0.5)`` is
fitted on the linear problems of :mod:`problems.verification.tolerance`
(docs/numerics.md "What rtol means"), where it gives 0.15 to 0.26 rtol at
every rtol from 1e-4 to 1e-8.  ARKIMEX's ``(0.2, 0)`` puts it within a
factor 3 of the other backends' error per unit rtol on those linear
problems and within 1.75 of IDA's on the channel (geometric means over
rtol; its former 0.1, fitted on the channel alone, made it 4.4 times more
accurate than asked on the stiff decay).  A method or variant
not in the map (another BDF order, another Rosenbrock or ARKIMEX scheme,
theta, ...) gets its tolerances unchanged (``s = 1``); so does every run
with the backend option ``tolerance_map="none"``.  atol is never loosened:
above the scale of the regularisation a looser atol loses the onset (ROSW
with atol 4e-8 cycled with steps of 1e-7 at t ~ 13).
"""
from __future__ import annotations

import numpy as np

#: ``(c, e)`` per method variant, the key as :func:`variant` names it.
TOLERANCE_MAP = {
    "bdf2": (0.05, 0.5),
    "bdf4": (0.5, 0.25),
    "rosw": (4.0, 0.1),
    "arkimex": (0.2, 0.0),
}
#: The map loosens rtol at most up to this (it never loosens a larger one).
MAX_LOOSE_RTOL = 1e-3
#: The values of the backend option ``tolerance_map``.
MAPS = ("ida", "none")


def variant(pairs) -> str | None:
    """The key of :data:`TOLERANCE_MAP` for the options ``pairs`` (the
    method's default scheme only), or None."""
    opts = dict(pairs)
    ts_type = opts.get("ts_type", "bdf")
    if ts_type == "bdf":
        return {"2": "bdf2", "4": "bdf4"}.get(opts.get("ts_bdf_order", "2"))
    if ts_type == "rosw" and "ts_rosw_type" not in opts:
        return "rosw"
    if ts_type == "arkimex" and "ts_arkimex_type" not in opts:
        return "arkimex"
    return None


def scale(pairs, rtol, mapping: str = "ida") -> float:
    """The factor ``s`` that multiplies rtol and atol for TS (module docstring)."""
    if mapping not in MAPS:
        raise ValueError(f"tolerance_map must be one of {', '.join(MAPS)}, got {mapping!r}")
    key = variant(pairs)
    if mapping == "none" or key is None:
        return 1.0
    c, e = TOLERANCE_MAP[key]
    r = float(np.max(rtol))
    # a looser rtol only up to MAX_LOOSE_RTOL: Rosenbrock-W at rtol 4e-3 stalls
    # at the onset on the default grid (at 1e-3 it goes through)
    return float(min(c * (r / 1e-3) ** e, max(1.0, MAX_LOOSE_RTOL / r)))


def array_rtol(options) -> bool:
    """TSSetTolerances takes rtol as a vector (the PETSc backend's answer)."""
    return True


def tolerance_meaning(options, info) -> str:
    """What rtol and atol meant to a PETSc run: the local error per step in
    TSAdapt's weighted RMS norm, of the tolerances times :func:`scale`."""
    s = info.get("tolerance_scale", 1.0)
    return ("local error per step, weighted RMS norm (PETSc TSAdapt), TS given rtol x "
            f"{s:.3g} and atol x {min(s, 1.0):.3g} (mol.backends.petsc_tolerances)")
