"""The linear stencils of the channel's finite volumes on a graded grid: the
cell-centred derivatives (for the tangential gradients at faces), the one-sided
gradient at a boundary face, and the boundary extrapolations of the
observables.  Every weight is that of a Lagrange polynomial through the
points used, so each stencil is exact for quadratics where three points are
used (second order), on any spacing.

Lengths in d; the derivative operators act on cell velocities (sqrt(g d)) and
give shear rates (sqrt(g/d)).
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mol import Grid2D
from mol.stencils import lagrange_weights


def one_sided_gradient(h1: float, h2: float) -> tuple[float, float, float]:
    """Outward normal gradient at a boundary face of the quadratic through
    the face value ``w`` and the centres of the two cells beside it (sizes
    ``h1`` next to the face, then ``h2``): ``g_n = c w + w1 V1 + w2 V2``.
    Returns ``(c, w1, w2)``; on a uniform grid ``(8, -9, 1) / (3 h)``."""
    d1, d2 = 0.5 * h1, h1 + 0.5 * h2
    den = d1 * d2 * (d2 - d1)
    return (d1 + d2) / (d1 * d2), -d2 * d2 / den, d1 * d1 / den


class Rows:
    """Accumulates COO triplets of a sparse operator, a block of rows at a time
    (rows, columns and values broadcast together); duplicates are summed."""

    def __init__(self, ncols: int) -> None:
        self.ncols = ncols
        self.r: list[np.ndarray] = []
        self.c: list[np.ndarray] = []
        self.v: list[np.ndarray] = []

    def add(self, rows, cols, vals) -> None:
        rows, cols = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        self.r.append(rows.ravel())
        self.c.append(cols.ravel())
        self.v.append(np.broadcast_to(np.asarray(vals, dtype=float), rows.shape).ravel())

    def matrix(self, nrows: int) -> sp.csr_matrix:
        m = sp.coo_matrix((np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
                          shape=(nrows, self.ncols)).tocsr()
        m.sum_duplicates()
        return m


def cell_derivatives(g: Grid2D, full_channel: bool) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """``(Dy, Dz)``: the derivatives at cell centres, sparse ``(n, n)``.

    Interior: the three-point (second-order) derivative.  ``z``: the top row
    uses the two-point difference with the row below (the free surface gives
    no value; a wider one-sided stencil would double the band of the
    Jacobian), the bottom row the no-slip value ``V = 0`` at ``z = H``.  ``y``:
    the column beside a side wall the three-point one-sided derivative, the
    column beside the symmetry plane the mirror image ``V(-y) = V(y)``.
    """
    ny, nz = g.ny, g.nz
    idx = np.arange(g.n).reshape(nz, ny)
    yc, zc = g.y_centres, g.z_centres
    dz = Rows(g.n)
    if nz >= 3:
        wz = lagrange_weights(np.stack([zc[:-2], zc[1:-1], zc[2:]], axis=1), zc[1:-1], 1)
        for j, off in enumerate((-1, 0, 1)):
            dz.add(idx[1:-1], idx[1 + off:nz - 1 + off], wz[:, j, None])
    inv = 1.0 / (zc[1] - zc[0])
    dz.add(idx[0], idx[1], inv)
    dz.add(idx[0], idx[0], -inv)
    wb = lagrange_weights(np.array([zc[-2], zc[-1], g.z_hi]), zc[-1], 1)
    dz.add(idx[-1], idx[-2], wb[0])
    dz.add(idx[-1], idx[-1], wb[1])
    Dz = dz.matrix(g.n)

    dy = Rows(g.n)
    if ny == 1:                                        # a column: no y-derivative
        return sp.csr_matrix((g.n, g.n)), Dz
    if ny >= 3:
        wy = lagrange_weights(np.stack([yc[:-2], yc[1:-1], yc[2:]], axis=1), yc[1:-1], 1)
        for j, off in enumerate((-1, 0, 1)):
            dy.add(idx[:, 1:-1], idx[:, 1 + off:ny - 1 + off], wy[None, :, j])
    edges = [(ny - 1, ny - 2, ny - 3)]                 # the east wall
    if full_channel:
        edges.append((0, 1, 2))                        # the west wall
    for i0, i1, i2 in edges:
        if ny >= 3:
            w = lagrange_weights(yc[[i0, i1, i2]], yc[i0], 1)
            for i, wi in zip((i0, i1, i2), w):
                dy.add(idx[:, i0], idx[:, i], wi)
        else:
            inv = 1.0 / (yc[i0] - yc[i1])
            dy.add(idx[:, i0], idx[:, i0], inv)
            dy.add(idx[:, i0], idx[:, i1], -inv)
    if not full_channel:                               # mirror ghost V(-y0) = V(y0)
        w = lagrange_weights(np.array([-yc[0], yc[0], yc[1]]), yc[0], 1)
        dy.add(idx[:, 0], idx[:, 0], w[0] + w[1])
        dy.add(idx[:, 0], idx[:, 1], w[2])
    return dy.matrix(g.n), Dz


def surface_weights(z: np.ndarray) -> np.ndarray:
    """Weights that extrapolate a profile at the first three centres ``z`` to
    ``z = 0`` (quadratic; ``(15, -10, 3) / 8`` on a uniform grid)."""
    return lagrange_weights(np.asarray(z[:3], dtype=float), 0.0)


def centre_weights(y: np.ndarray, full_channel: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(columns, weights)`` that give the value on the symmetry plane
    ``y = 0`` from the cell centres ``y``: half channel, the even quadratic
    ``a + b y^2`` through the first two columns; full channel, the cubic
    through the two columns on each side."""
    y = np.asarray(y, dtype=float)
    if not full_channel:
        y0, y1 = y[0] ** 2, y[1] ** 2
        return np.array([0, 1]), np.array([y1, -y0]) / (y1 - y0)
    m = y.size // 2
    cols = np.array([m - 2, m - 1, m, m + 1])
    return cols, lagrange_weights(y[cols], 0.0)
