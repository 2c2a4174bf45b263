"""Finite-volume semi-discretisation of the granular channel (docs/model.md).

Cell-centred finite volumes on ``y in [0, W/2]`` (symmetry face at ``y = 0``)
or on ``[-W/2, W/2]``, ``z in [0, H]`` (z down from the free surface).  Each
cell obeys

    dV/dt = sin(theta) + (1/phi) * sum over its faces of (outward stress) * (face length / area)

Faces and their fluxes (outward stress ``tau . n``):

* interior y-faces and z-faces: ``tau_n(g_n, g_t)`` with the normal gradient a
  two-point difference and the tangential gradient the mean of the two cells'
  centred differences (box stencil of width 1);
* bottom faces (``z = H``, no slip): the normal gradient from the wall value
  0 and the two cells above it (second order), tangential gradient 0 (V = 0
  along the bottom);
* side-wall faces: the Coulomb friction ``-mu_w P sign_eps(V_w)``, where the
  wall-face velocity ``V_w`` solves the flux balance ``tau_n = -mu_w P
  sign_eps(V_w)`` with ``g_n = (8 V_w - 9 V_1 + V_2) / (3 dy)``
  (:func:`~problems.granular.model.rheology.wall_face_velocity`).  The same ``V_w``
  gives the observables at the wall face;
* free surface (``P = 0``) and symmetry faces: zero flux.

Every flux is a pointwise function of two linear stencils of the cell values,
so the Jacobian is assembled exactly by :class:`mol.FluxJacobian`.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mol import FluxJacobian, SparsityPattern

from .inclined import FRONT_SHEAR_RATE, InclinedFlow, front_depth  # noqa: F401 (re-exported)
from .observables import OBSERVABLE_NAMES
from .params import ChannelParams, channel_grid
from . import kernels
from .stencils import Rows, cell_derivatives, centre_weights, one_sided_gradient
from .rheology import shear_stress, wall_face_velocity


class GranularChannel(InclinedFlow):
    """The semi-discrete channel model ``dV/dt = f(t, V)``.

    Parameters
    ----------
    params : ChannelParams
    body_source : ndarray, shape ``(n,)``, optional
        Extra acceleration added to every cell (manufactured solutions).
    wall_source : ndarray, shape ``(n_wall_faces,)``, optional
        Extra outward wall stress (manufactured solutions).
    theta : None, degrees or :class:`~problems.granular.model.inclination.AngleRamp`
        The inclination, constant or theta(t) (default ``params.angle_deg``).
    """

    MODEL = "granular channel, mu(I) rheology, Coulomb side walls"
    observable_names = OBSERVABLE_NAMES

    def __init__(self, params: ChannelParams, body_source=None, wall_source=None,
                 observables=None, theta=None) -> None:
        self.params = p = params
        self.select_observables(observables)
        self.grid = g = channel_grid(p)
        self.n = g.n
        self._build_operators()
        self._centre = centre_weights(self.grid.y_centres, p.full_channel)
        self._stress_args = (p.mu_s, p.mu_2, p.I0, p.delta)
        self.body = np.zeros(self.n) if body_source is None else np.asarray(body_source, float)
        self.wall_src = (np.zeros(self.n_wall) if wall_source is None
                         else np.asarray(wall_source, float))
        self._incline(theta, self.P_face)

    # ------------------------------------------------------------ operators
    def _build_operators(self) -> None:
        p, g = self.params, self.grid
        ny, nz = g.ny, g.nz
        idx = np.arange(g.n).reshape(nz, ny)          # idx[k, i]
        pcos = p.phi * math.cos(p.theta)
        yc, zc, hy, hz = g.y_centres, g.z_centres, g.y_widths, g.z_widths
        Dy, Dz = cell_derivatives(g, p.full_channel)
        self.Dy_cell, self.Dz_cell = Dy, Dz

        gn, gt = Rows(g.n), Rows(g.n)
        pressure, face = [], 0
        div_r, div_c, div_v = [], [], []

        def new_faces(count):
            nonlocal face
            f = np.arange(face, face + count)
            face += count
            return f

        def interior(lo, hi, h_lo, h_hi, spacing, tangent, P):
            """Faces between the cells ``lo`` and ``hi`` (sizes ``h_lo``, ``h_hi``
            across the face, centres ``spacing`` apart): two-point normal
            gradient, the tangential one (``tangent``, the cell-centred
            derivative along the face) interpolated from the two centres."""
            f = new_faces(lo.size)
            gn.add(f, hi, 1.0 / spacing)
            gn.add(f, lo, -1.0 / spacing)
            tmp = (sp.diags(h_hi / (h_lo + h_hi)) @ tangent[lo]
                   + sp.diags(h_lo / (h_lo + h_hi)) @ tangent[hi]).tocoo()
            gt.add(f[tmp.row], tmp.col, tmp.data)
            pressure.append(P)
            div_r.extend([lo, hi]); div_c.extend([f, f]); div_v.extend([1 / h_lo, -1 / h_hi])
            return slice(f[0], f[-1] + 1)

        # interior y-faces between (i, k) and (i+1, k), then z-faces between
        # (i, k) and (i, k+1)
        self.sl_yfaces = interior(idx[:, :-1].ravel(), idx[:, 1:].ravel(), np.tile(hy[:-1], nz),
                                  np.tile(hy[1:], nz), np.tile(np.diff(yc), nz), Dz,
                                  pcos * np.repeat(zc, ny - 1))
        self.sl_zfaces = interior(idx[:-1].ravel(), idx[1:].ravel(), np.repeat(hz[:-1], ny),
                                  np.repeat(hz[1:], ny), np.repeat(np.diff(zc), ny), Dy,
                                  pcos * np.repeat(g.z_faces[1:-1], ny))

        # bottom faces (outward +z), V = 0 on the face: the quadratic through
        # the face and the two cells above it (second order)
        c1, c2 = idx[-1], idx[-2]
        f = new_faces(ny)
        c, w1, w2 = one_sided_gradient(hz[-1], hz[-2])
        gn.add(f, c1, w1)
        gn.add(f, c2, w2)
        pressure.append(np.full(ny, pcos * p.H))
        div_r.append(c1); div_c.append(f); div_v.append(np.full(ny, 1 / hz[-1]))
        self.sl_bottom = slice(f[0], f[-1] + 1)
        self.sl_interior = slice(0, f[-1] + 1)

        # side-wall faces (outward normal), east first then west (full channel)
        walls = [(idx[:, -1], idx[:, -2], hy[-1], hy[-2])]
        if p.full_channel:
            walls.append((idx[:, 0], idx[:, 1], hy[0], hy[1]))
        wall_start, wall_c = face, []
        for c1, c2, h1, h2 in walls:
            f = new_faces(nz)
            # g_n = c w + a1, a1 = w1 V1 + w2 V2: the cells' part of the
            # outward gradient of the quadratic through w, V1 and V2
            c, w1, w2 = one_sided_gradient(h1, h2)
            gn.add(f, c1, w1)
            gn.add(f, c2, w2)
            wall_c.append(np.full(nz, c))
            # tangential gradient at the face: the two columns' centred
            # z-derivatives extrapolated linearly to the wall (second order)
            d1, d2 = 0.5 * h1, h1 + 0.5 * h2
            tmp = ((d2 / (d2 - d1)) * Dz[c1] - (d1 / (d2 - d1)) * Dz[c2]).tocoo()
            gt.add(f[tmp.row], tmp.col, tmp.data)
            pressure.append(pcos * zc)
            div_r.append(c1); div_c.append(f); div_v.append(np.full(nz, 1 / h1))
        self.sl_wall = slice(wall_start, face)
        self.n_wall = face - wall_start
        self.wall_c = np.concatenate(wall_c)

        n_faces = face
        self.Gn = gn.matrix(n_faces)
        self.Gt = gt.matrix(n_faces)
        # The wall rows alone: the observables need only the wall faces.
        self._Gn_wall = self.Gn[self.sl_wall]
        self._Gt_wall = self.Gt[self.sl_wall]
        D = sp.coo_matrix((np.concatenate(div_v), (np.concatenate(div_r), np.concatenate(div_c))),
                          shape=(g.n, n_faces)).tocsr()
        self.D = D / p.phi
        self.P_face = np.concatenate(pressure)
        structure = (abs(self.D) @ (abs(self.Gn) + abs(self.Gt)) + sp.identity(g.n)).tocoo()
        self.pattern = SparsityPattern.from_coo(g.n, structure.row, structure.col)
        self._flux_jacobian = None            # built at the first Jacobian (see _jac)

    @property
    def _jac(self) -> FluxJacobian:
        """The chain-rule assembly of the Jacobian, built when first needed: a
        run distributed over MPI ranks never needs the whole grid's (its
        triplets are the largest arrays of the channel)."""
        if self._flux_jacobian is None:
            self._flux_jacobian = FluxJacobian(self.pattern, self.D, [self.Gn, self.Gt])
        return self._flux_jacobian

    # ---------------------------------------------------------------- model
    def _fluxes(self, u: np.ndarray, with_derivatives: bool):
        gn, gt = self.Gn @ u, self.Gt @ u
        si, sw = self.sl_interior, self.sl_wall
        if with_derivatives:
            tau, dtn, dtt = shear_stress(gn[si], gt[si], self.P_face[si], *self._stress_args)
        else:
            tau = kernels.face_stress(gn[si], gt[si], self.P_face[si], *self._stress_args)
        w, fw, dfw_a, dfw_t = self._wall_closure(gn[sw], gt[sw])
        flux = np.concatenate([tau, fw])
        if not with_derivatives:
            return flux, w
        return flux, w, np.concatenate([dtn, dfw_a]), np.concatenate([dtt, dfw_t])

    def rhs(self, t: float, u: np.ndarray) -> np.ndarray:
        """``dV/dt`` in ``sqrt(g d) / sqrt(d/g)``, shape ``(n,)``."""
        self.follow(t)
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        return self.gravity + self.D @ flux + self.body

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:
        """Exact ``d rhs / dV`` as CSC values in :attr:`pattern` order."""
        self.follow(t)
        _, _, dgn, dgt = self._fluxes(np.asarray(u, dtype=float), True)
        return self._jac.values([dgn, dgt])

    def distributed(self, patch):
        """This channel on one rank's ``patch`` of the grid
        (:class:`~.channel_local.LocalChannel`, :mod:`mol.distributed`)."""
        from .channel_local import LocalChannel

        return LocalChannel(self, patch)

    def wall_velocity(self, u: np.ndarray) -> np.ndarray:
        """Wall-face velocity ``V_w`` of every wall face (east wall first), shape
        ``(n_wall,)``."""
        u = np.asarray(u, dtype=float)
        return self._wall_closure(self._Gn_wall @ u, self._Gt_wall @ u)[0]

    def _wall_closure(self, a1: np.ndarray, gt: np.ndarray):
        """The Coulomb balance at every wall face, from the cells' part of the
        normal gradient ``a1`` and the tangential gradient ``gt`` there:
        ``(w, flux, dflux_da1, dflux_dgt)``.  The Newton starts from its own
        predictor, never from an earlier call's root, so the right-hand side is
        a function of ``(t, u)`` alone: equal arguments give bit-equal results
        whatever was evaluated before (a warm start saves nothing: the
        predictor takes 3.9 iterations per face on average at 28 deg, a start
        from a root 1e-3 away 4.7)."""
        p = self.params
        return wall_face_velocity(a1, gt, self.P_face[self.sl_wall], self.wall_c, p.mu_w, p.eps,
                                  self.wall_src, self._stress_args)

    def boundary_forces(self, u: np.ndarray) -> dict:
        """Integrated outward stresses (force per unit length in x, in
        ``rho_s g d^2``): ``wall`` and ``bottom``."""
        g = self.grid
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        bottom = flux[self.sl_bottom] @ g.y_widths
        wall = flux[self.sl_wall] @ np.tile(g.z_widths, self.n_wall // g.nz)
        return {"wall": float(wall), "bottom": float(bottom)}

    def width_averaged_shear(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``<tau_xz>`` averaged over the width on the interior z-faces, with the
        face depths: arrays of shape ``(nz - 1,)`` (stress in rho_s g d)."""
        g = self.grid
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        tz = flux[self.sl_zfaces].reshape(g.nz - 1, g.ny)
        return g.z_faces[1:-1], tz @ g.y_widths / g.y_widths.sum()

    def shear_rate_cells(self, u: np.ndarray) -> np.ndarray:
        """``|gdot|`` at cell centres (unregularised), shape ``(nz, ny)``."""
        gy, gz = self.Dy_cell @ u, self.Dz_cell @ u
        return np.hypot(gy, gz).reshape(self.grid.nz, self.grid.ny)

    def observables(self, t: float, u: np.ndarray) -> dict:
        self.follow(t)
        return self.observables_from(u, self.wall_velocity(u))

    def observables_from(self, u: np.ndarray, wall: np.ndarray) -> dict:
        """Observables of the cell field ``u`` with wall-face velocities
        ``wall`` (shape ``(n_wall,)``, east wall first)."""
        g = self.grid
        w = np.asarray(wall)[: g.nz]                   # east wall
        V = np.asarray(u).reshape(g.nz, g.ny)
        cols, weights = self._centre
        return self.profile_observables(u, w, V[:, cols] @ weights)

