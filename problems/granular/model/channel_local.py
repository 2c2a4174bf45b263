"""The channel on one rank's patch of the grid (:mod:`mol.distributed`):
the same finite volumes as :class:`~.channel.GranularChannel`, restricted to
the faces of the owned cells and to the cells those faces read.

The restriction is a selection of rows and columns of the channel's sparse
operators: the divergence ``D`` keeps the owned cells' rows and the faces they
touch; the face gradients ``Gn`` and ``Gt`` keep those faces' rows and the
seen cells' columns.  Faces are numbered as in the whole channel (interior
first, then the walls), so the interior and wall faces stay two contiguous
blocks and the flux code runs unchanged.  The Coulomb closure runs on the
owned cells' wall faces only, on the ranks that own the wall column.

Observables: the wall-face velocity of each owned wall face and the rank's
share of the centre profile go into the reduction; Vs, Q, h and lambda are
then computed on every rank from the reduced wall profile, as in one
process.  ``z_front`` is the largest of the ranks' own estimates per column,
each from its rows and the row below, which equals the one-process
value (the frontier depth grows with the deepest flowing row).
"""
from __future__ import annotations

import copy

import numpy as np
import scipy.sparse as sp

from mol import FluxJacobian, SparsityPattern
from mol.distributed import Patch, restrict_rows

from .inclined import front_depth
from .rheology import wall_face_velocity


class LocalChannel:
    """One rank's part of ``channel`` (a :class:`~.channel.GranularChannel`);
    see the module docstring and :mod:`mol.distributed` for the contract."""

    def __init__(self, channel, patch: Patch) -> None:
        self.patch = patch
        self.names = tuple(channel.observable_names)
        g = channel.grid
        owned, seen = patch.owned, patch.seen
        self._owned_pos = patch.owned_in_seen()
        D = sp.csr_matrix(channel.D)[owned]
        faces = np.unique(D.indices)
        # the flux code of the whole channel, on a copy with restricted operators
        c = self.channel = copy.copy(channel)
        D = D[:, faces]
        c.D = D
        c.Gn = restrict_rows(sp.csr_matrix(channel.Gn)[faces], patch, "Gn")
        c.Gt = restrict_rows(sp.csr_matrix(channel.Gt)[faces], patch, "Gt")
        n_int = int(np.searchsorted(faces, channel.sl_interior.stop))
        c.sl_interior, c.sl_wall = slice(0, n_int), slice(n_int, faces.size)
        wall_faces = faces[n_int:] - channel.sl_wall.start
        c.wall_c = channel.wall_c[wall_faces]
        c.wall_src = channel.wall_src[wall_faces]
        c.n_wall = wall_faces.size
        c.P_face = channel.P_face[faces]
        c._P_per_cos = channel._P_per_cos[faces]
        c.body = channel.body[owned]
        c._deg = channel._deg
        # wall faces of the east wall (the profile the observables use): row k
        east = wall_faces < g.nz
        self._east_local = np.flatnonzero(east)
        self._east_rows = wall_faces[east]
        self._east_Gn = c.Gn[c.sl_wall][self._east_local]
        self._east_Gt = c.Gt[c.sl_wall][self._east_local]
        # the Jacobian: a square pattern over the seen cells, owned rows only
        m = patch.n_seen
        Dg = sp.csr_matrix((D.data, D.indices, D.indptr), shape=D.shape)
        Dg = sp.coo_matrix(Dg)
        Dg = sp.csr_matrix((Dg.data, (self._owned_pos[Dg.row], Dg.col)), shape=(m, faces.size))
        structure = (abs(Dg) @ (abs(c.Gn) + abs(c.Gt))).tocoo()
        rows = np.concatenate([structure.row, self._owned_pos])
        cols = np.concatenate([structure.col, self._owned_pos])
        pattern = SparsityPattern.from_coo(m, rows, cols)
        self._jac = FluxJacobian(pattern, Dg, [c.Gn, c.Gt])
        self.jacobian_rows = pattern.indices.astype(np.int64)
        self.jacobian_cols = pattern.cols.astype(np.int64)
        # the centre profile: the owned cells of the centre columns
        cols_c, weights = channel._centre
        i0, i1 = patch.y_range
        k0, k1 = patch.z_range
        mine = (cols_c >= i0) & (cols_c < i1)
        self._centre_cols = cols_c[mine] - i0
        self._centre_w = weights[mine]
        # the shear rate at the owned cells and the row below them
        k_hi = min(k1 + 1, g.nz)
        rows_sr = (np.arange(k0, k_hi)[:, None] * g.ny + np.arange(i0, i1)[None, :]).ravel()
        self._shear_rows = (k0, k_hi)
        self._Dy = restrict_rows(sp.csr_matrix(channel.Dy_cell)[rows_sr], patch, "Dy")
        self._Dz = restrict_rows(sp.csr_matrix(channel.Dz_cell)[rows_sr], patch, "Dz")
        self.grid = g
        self.n_sum_parts = g.nz
        self.n_max_parts = g.nz + (g.ny if "z_front" in self.names else 0)

    # ------------------------------------------------------------- evaluation
    def rhs(self, t: float, u_seen: np.ndarray) -> np.ndarray:
        return self.channel.rhs(t, u_seen)

    def jacobian(self, t: float, u_seen: np.ndarray) -> np.ndarray:
        c = self.channel
        c.follow(t)
        _, _, dgn, dgt = c._fluxes(np.asarray(u_seen, dtype=float), True)
        return self._jac.values([dgn, dgt])

    # ------------------------------------------------------------ observables
    def observable_parts(self, t: float, u_seen: np.ndarray):
        """``(sums, maxima)``: the centre profile's share (nz), and the east
        wall-face velocities (nz, ``-inf`` on rows not owned here) followed
        by the frontier estimate per column (ny) when ``z_front`` is
        observed."""
        c, g, p = self.channel, self.grid, self.patch
        u_seen = np.asarray(u_seen, dtype=float)
        c.follow(t)
        sums = np.zeros(self.n_sum_parts)
        maxima = np.full(self.n_max_parts, -np.inf)
        i0, i1 = p.y_range
        k0, k1 = p.z_range
        if self._centre_cols.size:
            V = u_seen[self._owned_pos].reshape(k1 - k0, i1 - i0)
            sums[k0:k1] = V[:, self._centre_cols] @ self._centre_w
        if self._east_local.size:
            sw = c.sl_wall
            gn, gt = self._east_Gn @ u_seen, self._east_Gt @ u_seen
            pr = c.P_face[sw][self._east_local]
            w = wall_face_velocity(gn, gt, pr, c.wall_c[self._east_local], c.params.mu_w,
                                   c.params.eps, c.wall_src[self._east_local], c._stress_args,
                                   guess=None)[0]
            maxima[self._east_rows] = w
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
        return self.channel.profile_observables(None, maxima[:nz], sums.copy(), front)
