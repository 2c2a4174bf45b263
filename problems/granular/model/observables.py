"""The observables the paper measures through the glass wall (docs/model.md),
computed from the wall-face velocity profile.

Units: velocities in ``sqrt(g d)``, depths in ``d``, flow rate in
``d sqrt(g d)``.
"""
from __future__ import annotations

import numpy as np

from .stencils import surface_weights

#: Every observable a channel run can record, in output order.
OBSERVABLE_NAMES = ("Vs", "Q", "h", "lambda", "V_wall", "V_centre", "z_front")
#: The observables every run computes: the verdict and the steady stop read them.
ALWAYS_OBSERVED = ("Vs", "Q")


def selected_observables(names=None) -> tuple[str, ...]:
    """``names`` with :data:`ALWAYS_OBSERVED` added, in :data:`OBSERVABLE_NAMES`
    order; ``None`` is all of them.  An unknown name is a ``ValueError``."""
    if names is None:
        return OBSERVABLE_NAMES
    unknown = sorted(set(names) - set(OBSERVABLE_NAMES))
    if unknown:
        raise ValueError(f"unknown observable {unknown[0]!r}: allowed {', '.join(OBSERVABLE_NAMES)}")
    wanted = set(names) | set(ALWAYS_OBSERVED)
    return tuple(k for k in OBSERVABLE_NAMES if k in wanted)


#: Band of the tail fitted for lambda (the model's choice): 0.01 Vs <= V_wall <= 0.1 Vs.
TAIL_BAND = (0.01, 0.1)


def surface_value(w: np.ndarray, z: np.ndarray) -> float:
    """Value at ``z = 0`` from the first three centre values ``w`` at depths
    ``z`` (quadratic extrapolation, second order)."""
    return float(w[:3] @ surface_weights(z))


def tail_length(w: np.ndarray, z: np.ndarray, vs: float) -> float:
    """e-folding length of the tail: least-squares fit of ``ln V_wall`` against
    ``z`` over the rows with ``0.01 Vs <= V_wall <= 0.1 Vs``.  ``nan`` when
    fewer than two rows fall in the band (the profile then ends too abruptly
    for a tail to be defined on this grid) or the fit does not decay."""
    lo, hi = TAIL_BAND
    sel = (w >= lo * vs) & (w <= hi * vs)
    if vs <= 0 or sel.sum() < 2:
        return float("nan")
    zs, lw = z[sel], np.log(w[sel])
    zc = zs - zs.mean()
    slope = float(zc @ (lw - lw.mean()) / (zc @ zc))     # least squares, closed form
    return float(-1.0 / slope) if slope < 0 else float("nan")


def wall_observables(w: np.ndarray, z: np.ndarray, hz: np.ndarray, flow_threshold: float,
                     with_tail: bool = True) -> dict:
    """``Vs``, ``Q``, ``h = Q / Vs`` and ``lambda`` from the wall profile.

    Parameters
    ----------
    w : ndarray, shape ``(nz,)``
        Wall-face velocity at the cell-centre depths ``z``.
    hz : ndarray, shape ``(nz,)``
        Row heights; ``Q`` is the midpoint rule over ``[0, H]`` (``V = 0`` at
        the bottom), second order on a smoothly graded grid.
    flow_threshold : float
        ``Vs`` at or below it is creep: ``h`` and ``lambda`` are then 0 and nan.
    with_tail : bool
        Fit ``lambda`` (the only costly one); ``False`` leaves it out.
    """
    vs = surface_value(w, z)
    q = float(w @ hz)
    flowing = vs > flow_threshold
    obs = {"Vs": vs, "Q": q, "h": q / vs if flowing else 0.0}
    if with_tail:
        obs["lambda"] = tail_length(w, z, vs) if flowing else float("nan")
    return obs
