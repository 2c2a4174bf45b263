"""The channel on one rank's patch of the grid (:mod:`mol.distributed`):
the same finite volumes as :class:`~.channel.GranularChannel`, restricted to
the faces of the owned cells and to the cells those faces read.

The restriction (:func:`~.channel_operators.restrict`) is a selection of rows
and columns of the channel's sparse operators: the divergence ``D`` keeps the
owned cells' rows and the faces they touch; the face gradients ``Gn`` and
``Gt`` keep those faces' rows and the seen cells' columns; every per-face
array (pressures, face lengths, the wall's coefficients) is selected alike.
:class:`LocalChannel` is a :class:`~.channel.GranularChannel` set up from
those operators, so every method runs the whole channel's code on the patch.
The Coulomb closure runs on the owned cells' wall faces only, on the ranks
that own a wall column.

Observables: the wall-face velocity of each owned wall face and the rank's
share of the centre profile go into the reduction; Vs, Q, h and lambda are
then computed on every rank from the reduced wall profile, as in one
process.  ``z_front`` is the largest of the ranks' own estimates per column,
each from its rows and the row below, which equals the one-process
value (the frontier depth grows with the deepest flowing row).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mol.distributed import Patch, restrict_rows

from .channel import GranularChannel
from .channel_operators import restrict
from .inclined import front_depth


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
