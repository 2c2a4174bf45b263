"""The channel's derivatives in its friction coefficients, for the forward
sensitivities of the PETSc backend (``sensitivities=True``, :mod:`mol.sensitivity`).

Units: ``mu_w``, ``mu_s``, ``mu_2`` and ``I0`` are dimensionless; ``d rhs / dp``
is in ``sqrt(g d) / sqrt(d/g)`` per unit of the parameter, ``dVs/dp`` in
``sqrt(g d)``, ``dQ/dp`` in ``d sqrt(g d)``.

The derivatives are of the model on this channel's grid, held fixed: a
channel whose depth or graded layer is left automatic (``depth=None``,
``layer=None``) would move them with mu_s and mu_w, which these derivatives
do not follow (the fit fixes both, :func:`..studies.fit_model.fixed_channel`).

Both derivatives are central finite differences in the parameter, not
analytic: ``d rhs / dp_j`` is ``(rhs(u; p_j + h) - rhs(u; p_j - h)) / 2h``
column by column, with ``h = STEP |p_j|``.  The right-hand side is smooth in
each coefficient (the mu(I) stress through the regularised shear rate, the
wall's Coulomb stress through the regularised sign), so the difference's
error is ``~ STEP^2`` relative (truncation) plus ``~ 1e-16 / STEP`` (rounding):
about 1e-10 at ``STEP = 6e-6``, far below any solver tolerance.  The
observables Vs and Q depend on ``mu_w`` also directly (the wall-face
velocity solves the wall's Coulomb balance), so their total derivative is a
central difference along the direction ``(S_j, e_j)`` of state and
parameter together: ``(obs(u + h S_j; p_j + h) - obs(u - h S_j; p_j - h)) / 2h``.
"""
from __future__ import annotations

import copy

import numpy as np

#: The coefficients a sensitivity run can differentiate in.
DIFFERENTIABLE = ("mu_w", "mu_s", "mu_2", "I0")
#: The relative step of the central differences (about the cube root of the
#: double precision's rounding unit; module docstring).
STEP = 6e-6


class ParameterDerivatives:
    """Mixin of :class:`~.channel.GranularChannel`: ``parameter_names`` (set
    by :meth:`differentiate_in`), ``rhs_parameter_jacobian`` and
    ``observable_sensitivities``, the members of mol's sensitivity contract."""

    parameter_names: tuple = ()

    def differentiate_in(self, names) -> None:
        """Give sensitivities in ``names`` (any of :data:`DIFFERENTIABLE`)."""
        names = tuple(names)
        bad = [n for n in names if n not in DIFFERENTIABLE]
        if bad or not names:
            raise ValueError(f"parameter {bad[0] if bad else '(none)'!r}: allowed one or more "
                             f"of {', '.join(DIFFERENTIABLE)}")
        self.parameter_names = names
        self._shifted = {}

    def _steps(self) -> list:
        return [STEP * abs(getattr(self.params, n)) for n in self.parameter_names]

    def _with(self, name: str, value: float):
        """This channel with one coefficient changed: the same operators,
        grid and pressures (on a fixed grid none depends on the friction
        coefficients; module docstring), the stress and wall closure at the
        new value."""
        key = (name, value)
        shifted = self._shifted.get(key)
        if shifted is None:
            shifted = copy.copy(self)
            shifted.params = self.params.with_(**{name: value})
            p = shifted.params
            shifted._stress_args = (p.mu_s, p.mu_2, p.I0, p.delta)
            shifted._shifted = {}
            self._shifted[key] = shifted
        return shifted

    def _pair(self, name: str, h: float):
        value = getattr(self.params, name)
        return self._with(name, value + h), self._with(name, value - h)

    def rhs_parameter_jacobian(self, t: float, u: np.ndarray) -> np.ndarray:
        """``d rhs / dp`` at ``(t, u)``, shape ``(n, p)`` (central differences;
        module docstring)."""
        u = np.asarray(u, dtype=float)
        cols = []
        for name, h in zip(self.parameter_names, self._steps()):
            up, down = self._pair(name, h)
            cols.append((up.rhs(t, u) - down.rhs(t, u)) / (2.0 * h))
        return np.column_stack(cols)

    def observable_sensitivities(self, t: float, u: np.ndarray, S: np.ndarray) -> dict:
        """The total derivative of Vs and Q in each parameter, given ``S =
        du/dp`` (shape ``(n, p)``): ``{"Vs": (p,), "Q": (p,)}`` (module
        docstring)."""
        u, S = np.asarray(u, dtype=float), np.asarray(S, dtype=float)
        out = {"Vs": [], "Q": []}
        for j, (name, h) in enumerate(zip(self.parameter_names, self._steps())):
            up, down = self._pair(name, h)
            a, b = _wall_values(up, t, u + h * S[:, j]), _wall_values(down, t, u - h * S[:, j])
            for k in out:
                out[k].append((a[k] - b[k]) / (2.0 * h))
        return {k: np.array(v) for k, v in out.items()}


def _wall_values(channel, t: float, u: np.ndarray) -> dict:
    from .observables import wall_observables

    channel.follow(t)
    g = channel.grid
    w = channel.wall_velocity(u)[: g.nz]
    return wall_observables(w, g.z_centres, g.z_widths, channel.flow_threshold, with_tail=False)
