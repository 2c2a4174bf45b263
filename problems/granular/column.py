"""The reduced build of a scene without side-wall friction: a 1-D column in z.

With ``mu_w = 0`` the side walls carry no stress, so a pile at rest stays
uniform across the width and every y-derivative of the 2-D channel vanishes:
the 2-D semi-discretisation reduces exactly to this one column (the same
z-faces, the same bottom closure, the same regularised mu(I) stress).  It has
``nz`` unknowns instead of ``ny * nz`` and a tridiagonal Jacobian.  The
profile through the glass is then the column's own profile, so the
observables are those of :class:`~problems.granular.channel.GranularChannel`
with ``V_wall = V_centre = V``.

Units as in :mod:`problems.granular.params`.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mol import FluxJacobian, Grid2D, SemiDiscreteSystem, SparsityPattern

from .channel import FRONT_SHEAR_RATE, front_depth
from .observables import selected_observables, wall_observables
from .params import ChannelParams
from .rheology import shear_stress
from .stencils import cell_derivatives, one_sided_gradient


class GranularColumn(SemiDiscreteSystem):
    """``dV/dt = sin(theta) + (1/phi) d tau_xz / dz`` on ``nz`` cells of ``[0, H]``
    (free surface at ``z = 0``, no slip at ``z = H``).  Needs ``params.mu_w == 0``."""

    def __init__(self, params: ChannelParams, observables=None, ramp=None) -> None:
        if params.mu_w != 0:
            raise ValueError(f"a 1-D column needs walls without friction (mu_w = 0), got "
                             f"mu_w = {params.mu_w:g}")
        self.params = p = params
        self.select_observables(observables)
        # one cell across: y spans the width only for the record
        self.grid = g = Grid2D.from_faces([0.0, 0.5 * p.width], p.z_faces())
        self.n = nz = g.n
        self.n_wall = 0
        pcos = p.phi * math.cos(p.theta)
        zc, hz = g.z_centres, g.z_widths
        k = np.arange(nz)
        # faces: the nz - 1 interior ones (between k and k + 1), then the bottom
        # (V = 0 on it: the quadratic through it and the two cells above)
        faces = np.arange(nz)
        _, b1, b2 = one_sided_gradient(hz[-1], hz[-2])
        inv = 1.0 / np.diff(zc)
        rows = np.concatenate([faces[:-1], faces[:-1], [nz - 1, nz - 1]])
        cols = np.concatenate([k[1:], k[:-1], [nz - 1, nz - 2]])
        vals = np.concatenate([inv, -inv, [b1, b2]])
        self.Gn = sp.csr_matrix((vals, (rows, cols)), shape=(nz, nz))
        div_r = np.concatenate([k[:-1], k[1:], [nz - 1]])
        div_c = np.concatenate([faces[:-1], faces[:-1], [nz - 1]])
        div_v = np.concatenate([1 / hz[:-1], -1 / hz[1:], [1 / hz[-1]]])
        self.D = sp.csr_matrix((div_v, (div_r, div_c)), shape=(nz, nz)) / p.phi
        self.pattern = SparsityPattern.box_stencil(g, 1)
        self._Dz = cell_derivatives(g, False)[1]
        self.P_face = pcos * np.concatenate([g.z_faces[1:-1], [p.H]])
        self._stress_args = (p.mu_s, p.mu_2, p.I0, p.delta)
        self._gravity = math.sin(p.theta)
        self._zero = np.zeros(nz)
        self._jac = FluxJacobian(self.pattern, self.D, [self.Gn])
        self.ramp = ramp                 # theta(t), an AngleRamp, or None: constant
        if ramp is not None:
            ramp.attach(self, self.P_face)

    def select_observables(self, names=None) -> None:
        self.observable_names = selected_observables(names)

    def rhs(self, t: float, u: np.ndarray) -> np.ndarray:
        """``dV/dt`` in ``sqrt(g d) / sqrt(d/g)``, shape ``(nz,)``."""
        if self.ramp is not None:
            self.ramp.apply(self, t)
        tau, _, _ = shear_stress(self.Gn @ u, self._zero, self.P_face, *self._stress_args)
        return self._gravity + self.D @ tau

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:
        """Exact ``d rhs / dV`` as CSC values in :attr:`pattern` order."""
        if self.ramp is not None:
            self.ramp.apply(self, t)
        _, dtn, _ = shear_stress(self.Gn @ u, self._zero, self.P_face, *self._stress_args)
        return self._jac.values([dtn])

    def observables(self, t: float, u: np.ndarray) -> dict:
        g, want = self.grid, self.observable_names
        V = np.asarray(u, dtype=float)
        obs = wall_observables(V, g.z_centres, g.z_widths, self.flow_threshold,
                               with_tail="lambda" in want)
        obs["V_wall"] = obs["V_centre"] = V
        if "z_front" in want:
            obs["z_front"] = front_depth(self.shear_rate_cells(V), g.z_centres)
        return {k: obs[k] for k in want}

    def shear_rate_cells(self, u: np.ndarray) -> np.ndarray:
        """``|dV/dz|`` at cell centres, shape ``(nz, 1)`` (the channel's
        cell-centred differences: one-sided at the top, V = 0 at the bottom)."""
        return np.abs(self._Dz @ np.asarray(u, dtype=float))[:, None]

    @property
    def flow_threshold(self) -> float:
        """:attr:`ChannelParams.flow_threshold`, as for the channel."""
        return self.params.flow_threshold

    def describe(self) -> dict:
        return {"model": "granular column (no side-wall friction): mu(I) rheology in z only",
                "params": self.params.describe(),
                "angle_ramp": None if self.ramp is None else self.ramp.describe(),
                "grid": self.grid.describe(), "n": self.n, "nnz": self.pattern.nnz,
                "flow_threshold": self.flow_threshold,
                "front_shear_rate_threshold": FRONT_SHEAR_RATE}
