"""An inclination that varies in time: ``theta(t)`` piecewise linear.

The angle enters the model in two places: the driving ``sin(theta)`` and the
lithostatic pressure ``P = phi cos(theta) z``.  A system built with a ramp
sets both itself from ``theta(t)`` before every evaluation at time ``t``
(:meth:`~.inclined.InclinedFlow.follow`), so the integrators see a smooth,
non-autonomous right-hand side; the solve restarts at the ramp's knots, where
``theta`` has a kink.  Steps (jumps) are :func:`mol.solve_piecewise` segments instead.
"""
from __future__ import annotations

import numpy as np


class AngleRamp:
    """``theta(t)`` in degrees through the knots ``((t_0, deg_0), (t_1, deg_1), ...)``
    (times increasing, in sqrt(d/g)), linear between them, constant before the
    first and after the last."""

    def __init__(self, knots) -> None:
        knots = [(float(t), float(a)) for t, a in knots]
        if not knots:
            raise ValueError("a ramp needs at least one (time, degrees) knot")
        t = np.array([k[0] for k in knots])
        if np.any(np.diff(t) <= 0):
            raise ValueError(f"ramp times must increase, got {t.tolist()}")
        self.knots = tuple(knots)
        self.times = t
        self.angles = np.array([k[1] for k in knots])

    def degrees(self, t: float) -> float:
        return float(np.interp(t, self.times, self.angles))

    def last_fall_below(self, deg: float, t_max: float) -> float | None:
        """The last time up to ``t_max`` at which ``theta(t)`` falls from above
        ``deg`` to ``deg``, or None if it never does."""
        found = None
        for k in range(1, self.times.size):
            a0, a1 = self.angles[k - 1], self.angles[k]
            if a0 > deg >= a1:
                t = self.times[k - 1] + (a0 - deg) / (a0 - a1) * (self.times[k] - self.times[k - 1])
                if t <= t_max:
                    found = float(t)
        return found

    def describe(self) -> list:
        return [list(k) for k in self.knots]


def initial_theta(angle: float, ramp=()):
    """theta(t) of a run that starts at ``angle`` degrees: the constant
    ``angle``, or with a ramp ``((t, degrees), ...)`` its :class:`AngleRamp`."""
    return AngleRamp([(0.0, angle), *ramp]) if ramp else angle


def segments(params, build, t_end: float, *, steps=(), ramp=(), first=None):
    """The solve's segments of an inclination history: ``([(system,
    t_stop), ...], stops)``, one segment per constant angle of ``steps``
    ``((t, degrees), ...)``, or one system following a ``ramp`` that
    restarts at its knots (where theta has a kink).  Changes at or after
    ``t_end`` (sqrt(d/g)) are left out.  ``build(params, theta)`` makes a
    system (``theta``: degrees or an :class:`AngleRamp`); ``first``: the
    first segment's system when the caller has built it already."""
    changes = steps or ramp
    stops = [float(t) for t, _ in changes if t < t_end] + [float(t_end)]
    if ramp:
        system = first if first is not None else build(params, initial_theta(params.angle_deg,
                                                                              ramp))
        return [(system, t) for t in stops], stops
    angles = [params.angle_deg] + [a for _, a in steps]
    return [(first if k == 0 and first is not None else build(params.with_(angle_deg=a), a), t)
            for k, (a, t) in enumerate(zip(angles, stops))], stops
