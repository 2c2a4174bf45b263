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
