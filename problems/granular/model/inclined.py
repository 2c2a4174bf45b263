"""What the channel and the column share: the inclination theta(t) as a
model input, the observables of a velocity profile at the wall and at the
centre, the description and the creep threshold.

The angle enters the model twice: the driving ``sin(theta)`` (acceleration,
g) and the lithostatic pressure ``P = phi cos(theta) z`` (rho_s g d).  A
system keeps its pressure per unit ``cos(theta)`` and sets both itself from
``theta(t)`` before an evaluation at time ``t`` (:meth:`InclinedFlow.follow`);
with a constant angle that happens once, at construction.
"""
from __future__ import annotations

import math

import numpy as np

from mol import SemiDiscreteSystem

from .inclination import AngleRamp
from .observables import selected_observables, wall_observables

#: Shear rate (in sqrt(g/d)) below which a cell counts as rigid for the
#: flowing/static frontier z_f; far above the creep rate (~delta), far below
#: the flowing rates (> 1e-2 from t = 0.5 on).
FRONT_SHEAR_RATE = 1e-3


class InclinedFlow(SemiDiscreteSystem):
    """Base of :class:`~.channel.GranularChannel` and
    :class:`~.column.GranularColumn`: subclasses set ``params``, ``grid``,
    ``n``, ``pattern`` and ``MODEL`` (the description's first line), call
    :meth:`_incline` once their face pressures at ``params.theta`` are known,
    and give :meth:`shear_rate_cells`."""

    MODEL = ""

    # -------------------------------------------------------- inclination
    def _incline(self, theta, P_face: np.ndarray) -> None:
        """Take ``theta``: ``None`` (``params.angle_deg``), degrees, or an
        :class:`~.inclination.AngleRamp`; ``P_face``: the face pressures at
        ``params.theta``."""
        self.ramp = theta if isinstance(theta, AngleRamp) else None
        p = self.params
        self._P_per_cos = P_face / math.cos(p.theta)
        # at params' own angle the pressures stay exactly as assembled
        self.gravity, self.P_face, self._deg = math.sin(p.theta), P_face, p.angle_deg
        start = self.ramp.degrees(0.0) if self.ramp else p.angle_deg if theta is None \
            else float(theta)
        if start != self._deg:
            self._set_angle(start)

    def _set_angle(self, deg: float) -> None:
        theta = math.radians(deg)
        self.gravity = math.sin(theta)          # driving acceleration, in g
        self.P_face = self._P_per_cos * math.cos(theta)
        self._deg = deg

    def follow(self, t: float) -> None:
        """sin(theta) and the pressures at time ``t`` (sqrt(d/g))."""
        if self.ramp is not None:
            deg = self.ramp.degrees(t)
            if deg != self._deg:
                self._set_angle(deg)

    # -------------------------------------------------------- observables
    def select_observables(self, names=None) -> None:
        """Compute only ``names`` (plus ``Vs`` and ``Q``, which every verdict
        needs) at each output; ``None`` computes all of them."""
        self.observable_names = selected_observables(names)

    def profile_observables(self, u: np.ndarray, wall: np.ndarray, centre: np.ndarray,
                            front: np.ndarray | None = None) -> dict:
        """The observables of the cell field ``u`` with the velocity profile
        at the wall ``wall`` and at the centre ``centre`` (sqrt(g d), one value
        per row in z); ``front``: ``z_front`` already known (a distributed
        run reduces it over the ranks), else computed from ``u``."""
        g, want = self.grid, self.observable_names
        obs = wall_observables(wall, g.z_centres, g.z_widths, self.flow_threshold,
                               with_tail="lambda" in want)
        obs["V_wall"] = wall
        obs["V_centre"] = centre
        if "z_front" in want:
            obs["z_front"] = (front_depth(self.shear_rate_cells(u), g.z_centres)
                              if front is None else np.asarray(front, float))
        return {k: obs[k] for k in want}

    @property
    def flow_threshold(self) -> float:
        """:attr:`ChannelParams.flow_threshold` (creep level, sqrt(g d))."""
        return self.params.flow_threshold

    def describe(self) -> dict:
        return {"model": self.MODEL, "params": self.params.describe(),
                "angle_ramp": None if self.ramp is None else self.ramp.describe(),
                "grid": self.grid.describe(), "n": self.n, "nnz": self.pattern.nnz,
                "flow_threshold": self.flow_threshold,
                "front_shear_rate_threshold": FRONT_SHEAR_RATE}


def front_depth(shear: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Depth ``z_f(y)`` below which every cell has ``|gdot| < FRONT_SHEAR_RATE``,
    linearly interpolated in ``ln |gdot|`` between the last flowing and the
    first rigid centre (0 where nothing flows; ``z[-1]`` where the bottom row
    still flows).  ``shear`` has shape ``(nz, ny)``; vectorised over columns."""
    nz, ny = shear.shape
    flowing = shear >= FRONT_SHEAR_RATE
    any_flow = flowing.any(axis=0)
    deepest = nz - 1 - np.argmax(flowing[::-1], axis=0)        # last flowing row
    below = np.minimum(deepest + 1, nz - 1)
    cols = np.arange(ny)
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = np.log(shear[deepest, cols])
        s1 = np.log(np.maximum(shear[below, cols], 1e-300))
        frac = np.where(s0 > s1, (s0 - math.log(FRONT_SHEAR_RATE)) / (s0 - s1), 0.0)
    zf = z[deepest] + frac * (z[below] - z[deepest])
    zf = np.where(deepest == nz - 1, z[-1], zf)
    return np.where(any_flow, zf, 0.0)
