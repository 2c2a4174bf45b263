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
import scipy.sparse as sp

from mol import FluxJacobian
from mol.distributed import Patch, restrict_rows

from .inclined import FRONT_SHEAR_RATE, InclinedFlow, front_depth  # noqa: F401 (re-exported)
from .observables import OBSERVABLE_NAMES
from .channel_operators import ChannelOperators, restrict, whole_channel
from .channel_parameters import ParameterDerivatives
from .params import ChannelParams, channel_grid
from . import kernels
from .rheology import WALL_NEWTON_MAX_ITERS, shear_stress, wall_face_velocity


def _one_pass_operators(Gn, Gt, D, interior: slice, wall: slice, body):
    """The operators as the one-pass right-hand side takes them (CSR arrays
    with int32 indices, the body force per cell), or ``None`` where it does
    not apply: faces other than the interior ones then the wall ones, in
    that order, or operators too large for int32 indices."""
    faces = Gn.shape[0]
    if interior.start not in (0, None) or interior.stop != wall.start or wall.stop != faces:
        return None
    csr = []
    for A in (Gn, Gt, D):
        A = sp.csr_matrix(A)
        if A.nnz >= 2 ** 31 or max(A.shape) >= 2 ** 31:
            return None
        csr.append((A.indptr.astype(np.intc), A.indices.astype(np.intc),
                    np.ascontiguousarray(A.data, dtype=float)))
    body = np.broadcast_to(np.asarray(body, dtype=float), (D.shape[0],))
    return (*csr, np.ascontiguousarray(body))


class GranularChannel(ParameterDerivatives, InclinedFlow):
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
        self._one_pass = _one_pass_operators(self.Gn, self.Gt, self.D, self.sl_interior,
                                             self.sl_wall, self.body)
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
        """``dV/dt`` in ``sqrt(g d) / sqrt(d/g)``, shape ``(n,)``: ``gravity +
        D @ flux + body``, in one compiled pass where the operators allow it
        (the same arithmetic in the same order: bit-equal)."""
        self.follow(t)
        u = np.asarray(u, dtype=float)
        if self._one_pass is None:
            flux, _ = self._fluxes(u, False)
            return self.gravity + self.D @ flux + self.body
        gn, gt, d, body = self._one_pass
        p = self.params
        out = np.empty(self.n)
        failed = kernels.channel_rhs(u, gn, gt, d, self.P_face, self.sl_interior.stop,
                                     self.wall_c, self.wall_src, p.mu_w, p.eps,
                                     *self._stress_args, WALL_NEWTON_MAX_ITERS,
                                     self.gravity, body, out)
        if failed >= 0:
            raise FloatingPointError(f"wall-face velocity: Newton did not converge at face "
                                     f"{failed}")
        return out

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:
        """Exact ``d rhs / dV`` as CSC values in :attr:`pattern` order: the face
        fluxes' derivatives (in one compiled pass where the operators allow it,
        bit-equal to the numpy path) through :class:`mol.FluxJacobian`."""
        self.follow(t)
        u = np.asarray(u, dtype=float)
        if self._one_pass is None:
            _, _, dgn, dgt = self._fluxes(u, True)
            return self._jac.values([dgn, dgt])
        gn, gt, _, _ = self._one_pass
        p = self.params
        dgn, dgt = np.empty(self.P_face.size), np.empty(self.P_face.size)
        failed = kernels.channel_flux_derivatives(u, gn, gt, self.P_face, self.sl_interior.stop,
                                                  self.wall_c, self.wall_src, p.mu_w, p.eps,
                                                  *self._stress_args, WALL_NEWTON_MAX_ITERS,
                                                  dgn, dgt)
        if failed >= 0:
            raise FloatingPointError(f"wall-face velocity: Newton did not converge at face "
                                     f"{failed}")
        return self._jac.values([dgn, dgt])

    def distributed(self, patch):
        """This channel on one rank's ``patch`` of the grid
        (:class:`LocalChannel`, :mod:`mol.distributed`)."""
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


class LocalChannel(GranularChannel):
    """One rank's part of ``channel`` (a :class:`~.channel.GranularChannel`):
    the same class on the operators restricted to ``patch``
    (:func:`~.channel_operators.restrict`), so ``rhs`` (owned cells, from the
    seen ones), ``jacobian`` (owned rows, seen columns: ``jacobian_rows`` and
    ``jacobian_cols`` in the seen cells), ``wall_velocity`` (the owned wall
    faces), ``boundary_forces``, ``width_averaged_shear`` and
    ``shear_rate_cells`` are the whole channel's restricted to the patch.  The
    observables need the other ranks: :meth:`observable_parts` and
    :meth:`observables_from_parts` (module docstring, :mod:`mol.distributed`)."""

    def __init__(self, channel: GranularChannel, patch: Patch) -> None:
        theta = channel.ramp if channel.ramp is not None else channel._deg
        self._adopt(channel.params, channel.grid, restrict(channel.ops, patch),
                    channel.observable_names, theta)
        self.patch = patch
        self.names = tuple(self.observable_names)
        g = self.grid
        self._owned_pos = patch.owned_in_seen()
        self.jacobian_rows = self.pattern.indices.astype(np.int64)
        self.jacobian_cols = self.pattern.cols.astype(np.int64)
        # wall faces of the east wall (the profile the observables use): row k
        east = self.ops.wall_index < g.nz
        self._east_local = np.flatnonzero(east)
        self._east_rows = self.ops.wall_index[east]
        # the shear rate at the owned cells and the row below them (frontier)
        (i0, i1), (k0, k1) = patch.y_range, patch.z_range
        k_hi = min(k1 + 1, g.nz)
        rows_sr = (np.arange(k0, k_hi)[:, None] * g.ny + np.arange(i0, i1)[None, :]).ravel()
        self._shear_rows = (k0, k_hi)
        self._Dy = restrict_rows(sp.csr_matrix(channel.Dy_cell)[rows_sr], patch, "Dy")
        self._Dz = restrict_rows(sp.csr_matrix(channel.Dz_cell)[rows_sr], patch, "Dz")
        self.n_sum_parts = g.nz
        self.n_max_parts = g.nz + (g.ny if "z_front" in self.names else 0)

    def distributed(self, patch):
        raise TypeError("a LocalChannel is already one rank's patch")

    def observables(self, t: float, u_seen: np.ndarray) -> dict:
        raise TypeError("a patch has no observables of its own: reduce observable_parts over "
                        "the ranks, then observables_from_parts")

    def observables_from(self, u, wall) -> dict:
        raise TypeError("a patch has no observables of its own: reduce observable_parts over "
                        "the ranks, then observables_from_parts")

    # ------------------------------------------------------------ observables
    def observable_parts(self, t: float, u_seen: np.ndarray):
        """``(sums, maxima)``: the centre profile's share (nz), and the east
        wall-face velocities (nz, ``-inf`` on rows not owned here) followed
        by the frontier estimate per column (ny) when ``z_front`` is
        observed."""
        g, p = self.grid, self.patch
        u_seen = np.asarray(u_seen, dtype=float)
        self.follow(t)
        sums = np.zeros(self.n_sum_parts)
        maxima = np.full(self.n_max_parts, -np.inf)
        i0, i1 = p.y_range
        k0, k1 = p.z_range
        if self.ops.centre_cols.size:
            V = u_seen[self._owned_pos].reshape(k1 - k0, i1 - i0)
            sums[k0:k1] = V[:, self.ops.centre_cols] @ self.ops.centre_weights
        if self._east_local.size:
            maxima[self._east_rows] = self.wall_velocity(u_seen)[self._east_local]
        if "z_front" in self.names:
            maxima[g.nz + i0:g.nz + i1] = self._front(u_seen)
        return sums, maxima

    def _front(self, u_seen: np.ndarray) -> np.ndarray:
        """This rank's frontier depth per owned column (0 where none of its
        rows flows), from its rows and the row below: at most the whole
        channel's value, and equal to it on the rank of the deepest flowing
        row, so the maximum over the ranks is the one-process answer."""
        k0, k_hi = self._shear_rows
        i0, i1 = self.patch.y_range
        shear = np.hypot(self._Dy @ u_seen, self._Dz @ u_seen).reshape(k_hi - k0, i1 - i0)
        return front_depth(shear, self.grid.z_centres[k0:k_hi])

    def observables_from_parts(self, t: float, sums: np.ndarray, maxima: np.ndarray) -> dict:
        nz = self.grid.nz
        front = maxima[nz:] if "z_front" in self.names else None
        return self.profile_observables(None, maxima[:nz], sums.copy(), front)
