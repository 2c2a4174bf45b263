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

import numpy as np

from mol import FluxJacobian

from .inclined import FRONT_SHEAR_RATE, InclinedFlow, front_depth  # noqa: F401 (re-exported)
from .observables import OBSERVABLE_NAMES
from .channel_operators import ChannelOperators, whole_channel
from .params import ChannelParams, channel_grid
from . import kernels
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
        grid = channel_grid(params)
        self._adopt(params, grid, whole_channel(params, grid, body_source, wall_source),
                    observables, theta)

    def _adopt(self, params: ChannelParams, grid, ops: ChannelOperators, observables,
               theta) -> None:
        """Evaluate with ``ops`` (the whole channel's or a patch's: this is
        the one place a channel is set up from its operators)."""
        self.params, self.grid, self.ops = params, grid, ops
        self.select_observables(observables)
        self.n = ops.D.shape[0]
        self.D, self.Gn, self.Gt = ops.D, ops.Gn, ops.Gt
        b = ops.blocks
        self.sl_yfaces, self.sl_zfaces, self.sl_bottom, self.sl_wall = (
            b["yfaces"], b["zfaces"], b["bottom"], b["wall"])
        self.sl_interior = slice(0, self.sl_bottom.stop)
        self.n_wall = ops.wall_c.size
        self.wall_c, self.wall_src, self.body = ops.wall_c, ops.wall_src, ops.body
        self.Dy_cell, self.Dz_cell = ops.Dy_cell, ops.Dz_cell
        # The wall rows alone: the observables need only the wall faces.
        self._Gn_wall = self.Gn[self.sl_wall]
        self._Gt_wall = self.Gt[self.sl_wall]
        self._stress_args = (params.mu_s, params.mu_2, params.I0, params.delta)
        self.pattern = ops.pattern()
        self._flux_jacobian = None            # built at the first Jacobian (see _jac)
        self._incline(theta, ops.P_face)

    @property
    def _jac(self) -> FluxJacobian:
        """The chain-rule assembly of the Jacobian, built when first needed: a
        run distributed over MPI ranks never needs the whole grid's (its
        triplets are the largest arrays of the channel)."""
        if self._flux_jacobian is None:
            self._flux_jacobian = FluxJacobian(self.pattern, self.ops.jacobian_divergence(),
                                               [self.Gn, self.Gt])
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
        whatever was evaluated before (the predictor needs fewer iterations
        than a start from a nearby root: docs/performance.md "Speed")."""
        p = self.params
        return wall_face_velocity(a1, gt, self.P_face[self.sl_wall], self.wall_c, p.mu_w, p.eps,
                                  self.wall_src, self._stress_args)

    def boundary_forces(self, u: np.ndarray) -> dict:
        """Integrated outward stresses over this channel's bottom and wall
        faces (force per unit length in x, in ``rho_s g d^2``): ``wall`` and
        ``bottom``; a patch's are its share of the whole channel's."""
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        sb, sw, length = self.sl_bottom, self.sl_wall, self.ops.face_length
        return {"wall": float(flux[sw] @ length[sw]), "bottom": float(flux[sb] @ length[sb])}

    def width_averaged_shear(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``<tau_xz>`` on the interior z-faces, integrated over this channel's
        z-faces of each row and divided by the half (or full) width, with the
        face depths: arrays of shape ``(rows,)`` (stress in rho_s g d), one per
        row of z-faces present (all ``nz - 1`` on the whole channel; a
        patch's are its share)."""
        g, sz = self.grid, self.sl_zfaces
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        k = self.ops.face_row[sz]
        rows, at = np.unique(k, return_inverse=True)
        total = np.bincount(at, flux[sz] * self.ops.face_length[sz], minlength=rows.size)
        return g.z_faces[1:-1][rows], total / g.y_widths.sum()

    def shear_rate_cells(self, u: np.ndarray) -> np.ndarray:
        """``|gdot|`` at the centres of this channel's cells (unregularised),
        shape ``(rows, columns)`` (``(nz, ny)`` on the whole channel)."""
        gy, gz = self.Dy_cell @ u, self.Dz_cell @ u
        return np.hypot(gy, gz).reshape(self.ops.cells_shape)

    def observables(self, t: float, u: np.ndarray) -> dict:
        self.follow(t)
        return self.observables_from(u, self.wall_velocity(u))

    def observables_from(self, u: np.ndarray, wall: np.ndarray) -> dict:
        """Observables of the cell field ``u`` with wall-face velocities
        ``wall`` (shape ``(n_wall,)``, east wall first)."""
        g = self.grid
        w = np.asarray(wall)[: g.nz]                   # east wall
        V = np.asarray(u).reshape(g.nz, g.ny)
        return self.profile_observables(u, w, V[:, self.ops.centre_cols] @ self.ops.centre_weights)

