"""Sensitivities of a solution with respect to a system's parameters: what
:func:`mol.solve` makes of a backend's forward sensitivities of the state
(``sensitivities=True`` on ``petsc``, :mod:`mol.backends.petsc_sensitivity`).

The system contract's optional members for it (:mod:`mol.system`):

* ``parameter_names``: a tuple of ``p`` names, the columns' order;
* ``rhs_parameter_jacobian(t, u)``: ``d rhs / dp``, a dense array of shape
  ``(n, p)``, in units of ``du/dt`` per unit of each parameter;
* ``observable_sensitivities(t, u, S)`` (optional): the total derivative of
  each observable in each parameter, ``{name: array (p, ...)}``, given the
  state sensitivities ``S = du/dp`` (shape ``(n, p)``).  Without it,
  :func:`directional_observable_sensitivities` gives ``(d obs / du) S`` by
  a central difference of the observables along each column of ``S``: exact
  up to the difference's error for observables that depend on the
  parameters only through the state, and missing any explicit dependence
  (a system whose observables depend on a parameter directly must say so
  by its own ``observable_sensitivities``).
"""
from __future__ import annotations

import numpy as np

#: The directional step of :func:`directional_observable_sensitivities`,
#: relative to the state's scale: a central difference's truncation part
#: is ``~ STEP^2`` and its rounding ``~ 1e-16 / STEP`` of the observable.
STEP = 1e-5


def directional_observable_sensitivities(observables, t: float, u, S, step: float = STEP) -> dict:
    """``(d obs / du) S`` for every observable of ``observables(t, u)``, by
    a central difference along each column of ``S`` with ``u`` moved by
    ``step * max|u|`` (module docstring): ``{name: array (p, ...)}``, in
    units of the observable per unit of each parameter."""
    u = np.asarray(u, float)
    S = np.asarray(S, float)
    scale = max(float(np.max(np.abs(u))), 1e-300)
    out: dict = {}
    for j in range(S.shape[1]):
        col = S[:, j]
        norm = float(np.max(np.abs(col)))
        if norm == 0.0:
            base = observables(t, u)
            for k, v in base.items():
                out.setdefault(k, []).append(np.zeros_like(np.asarray(v, float)))
            continue
        h = step * scale / norm
        up, down = observables(t, u + h * col), observables(t, u - h * col)
        for k in up:
            out.setdefault(k, []).append((np.asarray(up[k], float) - np.asarray(down[k], float))
                                         / (2.0 * h))
    return {k: np.array(v) for k, v in out.items()}


def solution_sensitivities(system, raw: dict, t_out) -> tuple:
    """The solution's ``(parameter_names, sensitivities, observable_sensitivities)``
    from a backend's raw record (``names``, ``t``, ``u``, ``S``) at the
    recorded output times ``t_out``: ``sensitivities`` of shape ``(m, n,
    p)``, each observable's of shape ``(m, p, ...)``."""
    t_out = np.asarray(t_out, float)
    m = min(len(t_out), len(raw["t"]))
    S = np.asarray(raw["S"])[:m]
    own = getattr(system, "observable_sensitivities", None)
    observables = getattr(system, "observables", None)
    per_time = []
    for i in range(m):
        if own is not None:
            per_time.append(own(float(raw["t"][i]), raw["u"][i], S[i]))
        elif observables is not None:
            per_time.append(directional_observable_sensitivities(observables, float(raw["t"][i]),
                                                                 raw["u"][i], S[i]))
    obs = ({k: np.array([d[k] for d in per_time]) for k in per_time[0]} if per_time else {})
    return tuple(raw["names"]), S, obs
