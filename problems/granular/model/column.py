"""The reduced build of a scene without side-wall friction: a 1-D column in z.

With ``mu_w = 0`` the side walls carry no stress, so a pile at rest stays
uniform across the width and every y-derivative of the 2-D channel vanishes:
the 2-D semi-discretisation reduces exactly to this one column (the same
z-faces, the same bottom closure, the same regularised mu(I) stress).  It has
``nz`` unknowns instead of ``ny * nz`` and a tridiagonal Jacobian.  The
profile through the glass is then the column's own profile, so the
observables are those of :class:`~problems.granular.model.channel.GranularChannel`
with ``V_wall = V_centre = V``.

Units as in :mod:`problems.granular.model.params`.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mol import FluxJacobian, Grid2D, SparsityPattern

from .inclined import InclinedFlow
from .params import ChannelParams
from .rheology import shear_stress
from .stencils import cell_derivatives, one_sided_gradient


class GranularColumn(InclinedFlow):
    """``dV/dt = sin(theta) + (1/phi) d tau_xz / dz`` on ``nz`` cells of ``[0, H]``
    (free surface at ``z = 0``, no slip at ``z = H``).  Needs ``params.mu_w == 0``.
    ``theta``: the inclination, as for :class:`~.channel.GranularChannel`."""

    MODEL = "granular column (no side-wall friction): mu(I) rheology in z only"

    def __init__(self, params: ChannelParams, observables=None, theta=None) -> None:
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
        self._stress_args = (p.mu_s, p.mu_2, p.I0, p.delta)
        self._zero = np.zeros(nz)
        self._jac = FluxJacobian(self.pattern, self.D, [self.Gn])
        self._incline(theta, pcos * np.concatenate([g.z_faces[1:-1], [p.H]]))

    def rhs(self, t: float, u: np.ndarray) -> np.ndarray:
        """``dV/dt`` in ``sqrt(g d) / sqrt(d/g)``, shape ``(nz,)``."""
        self.follow(t)
        tau, _, _ = shear_stress(self.Gn @ u, self._zero, self.P_face, *self._stress_args)
        return self.gravity + self.D @ tau

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:
        """Exact ``d rhs / dV`` as CSC values in :attr:`pattern` order."""
        self.follow(t)
        _, dtn, _ = shear_stress(self.Gn @ u, self._zero, self.P_face, *self._stress_args)
        return self._jac.values([dtn])

    def observables(self, t: float, u: np.ndarray) -> dict:
        # the profile through the glass is the column's own: V_wall = V_centre = V
        V = np.asarray(u, dtype=float)
        return self.profile_observables(V, V, V)

    def shear_rate_cells(self, u: np.ndarray) -> np.ndarray:
        """``|dV/dz|`` at cell centres, shape ``(nz, 1)`` (the channel's
        cell-centred differences: one-sided at the top, V = 0 at the bottom)."""
        return np.abs(self._Dz @ np.asarray(u, dtype=float))[:, None]
