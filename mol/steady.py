"""Steady states ``f(u) = 0`` by Newton's method with the system's analytic
Jacobian and a backtracking line search on ``|f|``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla


@dataclass
class SteadyResult:
    u: np.ndarray
    residual: float      #: max |f(u)| at the returned state
    iterations: int
    converged: bool


def steady_state(system, u0, *, t: float = 0.0, tol: float = 1e-11,
                 max_iters: int = 50) -> SteadyResult:
    """Solve ``system.rhs(t, u) = 0`` from ``u0``.

    Converged when ``max |f| <= tol * max(1, max |f(u0)|)``.
    """
    u = np.array(u0, dtype=float)
    f = system.rhs(t, u)
    norm = float(np.max(np.abs(f)))
    target = tol * max(1.0, norm)
    for it in range(1, max_iters + 1):
        if norm <= target:
            return SteadyResult(u, norm, it - 1, True)
        J = system.pattern.to_csc(system.jacobian(t, u))
        du = spla.spsolve(J, -f)
        lam = 1.0
        while True:
            trial = u + lam * du
            f_trial = system.rhs(t, trial)
            n_trial = float(np.max(np.abs(f_trial)))
            if n_trial < norm or lam < 1e-6:
                break
            lam *= 0.5
        u, f, norm = trial, f_trial, n_trial
    return SteadyResult(u, norm, max_iters, norm <= target)


class SteadyStop:
    """Observer of :func:`mol.solve` that stops the integration at a steady
    state: when, over the last ``window`` time units of outputs, every
    observable in ``keys`` changed at a relative rate ``|dx/dt| / |x|`` of at
    most ``rel_rate`` (per time unit) between consecutive outputs; time in
    the system's unit.  ``keys`` ``None``: every observable the system
    reports as a scalar (taken from the first output).

    After the stop, ``t_steady`` is the output time at which the criterion
    first held (``None`` if it never did)."""

    def __init__(self, keys=None, rel_rate: float = 1e-4, window: float = 20.0) -> None:
        if not (rel_rate > 0 and window > 0):
            raise ValueError("rel_rate and window must be > 0")
        self.keys = None if keys is None else tuple(keys)
        self.rel_rate, self.window = float(rel_rate), float(window)
        self.t: list[float] = []
        self.x: list[np.ndarray] = []
        self.t_steady: float | None = None

    def on_output(self, t, u, observables) -> bool:
        if self.keys is None:
            self.keys = tuple(k for k, v in observables.items() if np.ndim(v) == 0)
            if not self.keys:       # nothing to watch would pass as steady at once
                raise ValueError("SteadyStop watches scalar observables and the system reports "
                                 "none: give it keys, or the system observables(t, u)")
        self.t.append(float(t))
        self.x.append(np.array([float(observables[k]) for k in self.keys]))
        start = float(t) - self.window
        if self.t[0] > start:
            return False                      # not a full window of history yet
        j = max(i for i, ti in enumerate(self.t) if ti <= start)
        ts, xs = np.array(self.t[j:]), np.array(self.x[j:])
        scale = np.abs(xs[1:])
        if np.any(scale == 0):
            return False
        rates = np.abs(np.diff(xs, axis=0)) / (np.diff(ts)[:, None] * scale)
        if np.all(rates <= self.rel_rate):
            self.t_steady = float(t)
            return True
        return False
