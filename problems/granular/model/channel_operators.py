"""The channel's finite volumes as data: the sparse operators and the face
blocks of :class:`~.channel.GranularChannel`, for the whole grid
(:func:`whole_channel`) or restricted to one rank's patch (:func:`restrict`).
The channel is built from a :class:`ChannelOperators` alone, so the whole
channel and a patch of it run the same code on their own operators.

Faces are numbered in blocks, each contiguous: interior y-faces, interior
z-faces, bottom faces, side-wall faces (east wall first, then the west wall of
a full channel, each top to bottom).  A restriction keeps the faces of the
owned cells in that order, so the blocks stay contiguous.

Units: lengths in d, pressures in rho_s g d (at ``params.theta``), the
gradient operators give shear rates (sqrt(g/d)) from cell velocities
(sqrt(g d)), ``D`` gives accelerations from stresses (divided by phi).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from mol import SparsityPattern
from mol.distributed import Patch, restrict_rows

from .stencils import Rows, cell_derivatives, centre_weights, one_sided_gradient

@dataclasses.dataclass(frozen=True)
class ChannelOperators:
    """What a channel (whole or a patch) evaluates with.

    ``D`` (rows x faces) is the divergence onto the output cells, ``Gn`` and
    ``Gt`` (faces x input cells) the normal and tangential face gradients;
    ``rows_in_input`` places each output cell among the input cells (the
    Jacobian's diagonal).  Per face: ``P_face`` (pressure at params.theta),
    ``face_length`` (across the face, d), ``face_row`` (the z-face row ``k``
    between cells ``k`` and ``k + 1``, -1 off the z-faces).  Per wall face:
    ``wall_c`` (``d g_n / d w``), ``wall_src`` (manufactured source),
    ``wall_index`` (its number among the whole channel's wall faces).
    ``Dy_cell``, ``Dz_cell``: the cell-centred derivatives at the output
    cells, a ``cells_shape`` block of rows x columns of the grid.
    ``centre_cols`` / ``centre_weights``: the output columns that make the
    centre value and their weights (empty where none is owned)."""

    D: sp.csr_matrix
    Gn: sp.csr_matrix
    Gt: sp.csr_matrix
    rows_in_input: np.ndarray
    blocks: dict
    P_face: np.ndarray
    face_length: np.ndarray
    face_row: np.ndarray
    wall_c: np.ndarray
    wall_src: np.ndarray
    wall_index: np.ndarray
    body: np.ndarray
    Dy_cell: sp.csr_matrix
    Dz_cell: sp.csr_matrix
    cells_shape: tuple
    centre_cols: np.ndarray
    centre_weights: np.ndarray

    @property
    def n_inputs(self) -> int:
        return self.Gn.shape[1]

    def pattern(self) -> SparsityPattern:
        """The Jacobian's pattern over the input cells (square), with the
        output rows in their input positions."""
        structure = (abs(self.jacobian_divergence()) @ (abs(self.Gn) + abs(self.Gt))).tocoo()
        rows = np.concatenate([structure.row, self.rows_in_input])
        cols = np.concatenate([structure.col, self.rows_in_input])
        return SparsityPattern.from_coo(self.n_inputs, rows, cols)

    def jacobian_divergence(self) -> sp.csr_matrix:
        """``D`` with its rows placed among the input cells (inputs x faces)."""
        if self.D.shape[0] == self.n_inputs and np.array_equal(
                self.rows_in_input, np.arange(self.n_inputs)):
            return self.D
        coo = self.D.tocoo()
        return sp.csr_matrix((coo.data, (self.rows_in_input[coo.row], coo.col)),
                             shape=(self.n_inputs, self.D.shape[1]))


def whole_channel(params, grid, body=None, wall_source=None) -> ChannelOperators:
    """The operators of the whole channel on ``grid`` (module docstring and
    :mod:`~.channel` for the stencils)."""
    p, g = params, grid
    ny, nz = g.ny, g.nz
    idx = np.arange(g.n).reshape(nz, ny)          # idx[k, i]
    pcos = p.phi * math.cos(p.theta)
    yc, zc, hy, hz = g.y_centres, g.z_centres, g.y_widths, g.z_widths
    Dy, Dz = cell_derivatives(g, p.full_channel)

    gn, gt = Rows(g.n), Rows(g.n)
    pressure, length, row, blocks, face = [], [], [], {}, 0
    div_r, div_c, div_v = [], [], []

    def new_faces(name, count, P, h, k=None):
        nonlocal face
        f = np.arange(face, face + count)
        face += count
        # a block's faces may come in parts (the two walls of a full channel)
        blocks[name] = slice(blocks[name].start if name in blocks else int(f[0]), face)
        pressure.append(P)
        length.append(np.broadcast_to(h, (count,)))
        row.append(np.full(count, -1) if k is None else k)
        return f

    def interior(name, lo, hi, h_lo, h_hi, spacing, tangent, P, h, k=None):
        """Faces between the cells ``lo`` and ``hi`` (sizes ``h_lo``, ``h_hi``
        across the face, centres ``spacing`` apart): two-point normal
        gradient, the tangential one (``tangent``, the cell-centred
        derivative along the face) interpolated from the two centres."""
        f = new_faces(name, lo.size, P, h, k)
        gn.add(f, hi, 1.0 / spacing)
        gn.add(f, lo, -1.0 / spacing)
        tmp = (sp.diags(h_hi / (h_lo + h_hi)) @ tangent[lo]
               + sp.diags(h_lo / (h_lo + h_hi)) @ tangent[hi]).tocoo()
        gt.add(f[tmp.row], tmp.col, tmp.data)
        div_r.extend([lo, hi]); div_c.extend([f, f]); div_v.extend([1 / h_lo, -1 / h_hi])

    # interior y-faces between (i, k) and (i+1, k), then z-faces between
    # (i, k) and (i, k+1)
    interior("yfaces", idx[:, :-1].ravel(), idx[:, 1:].ravel(), np.tile(hy[:-1], nz),
             np.tile(hy[1:], nz), np.tile(np.diff(yc), nz), Dz, pcos * np.repeat(zc, ny - 1),
             np.repeat(hz, ny - 1))
    interior("zfaces", idx[:-1].ravel(), idx[1:].ravel(), np.repeat(hz[:-1], ny),
             np.repeat(hz[1:], ny), np.repeat(np.diff(zc), ny), Dy,
             pcos * np.repeat(g.z_faces[1:-1], ny), np.tile(hy, nz - 1),
             np.repeat(np.arange(nz - 1), ny))

    # bottom faces (outward +z), V = 0 on the face: the quadratic through
    # the face and the two cells above it (second order)
    c1, c2 = idx[-1], idx[-2]
    f = new_faces("bottom", ny, np.full(ny, pcos * p.H), hy)
    c, w1, w2 = one_sided_gradient(hz[-1], hz[-2])
    gn.add(f, c1, w1)
    gn.add(f, c2, w2)
    div_r.append(c1); div_c.append(f); div_v.append(np.full(ny, 1 / hz[-1]))

    # side-wall faces (outward normal), east first then west (full channel)
    walls = [(idx[:, -1], idx[:, -2], hy[-1], hy[-2])]
    if p.full_channel:
        walls.append((idx[:, 0], idx[:, 1], hy[0], hy[1]))
    wall_c = []
    for c1, c2, h1, h2 in walls:
        f = new_faces("wall", nz, pcos * zc, hz)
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
        div_r.append(c1); div_c.append(f); div_v.append(np.full(nz, 1 / h1))
    n_wall = blocks["wall"].stop - blocks["wall"].start

    D = sp.coo_matrix((np.concatenate(div_v), (np.concatenate(div_r), np.concatenate(div_c))),
                      shape=(g.n, face)).tocsr()
    cols, weights = centre_weights(yc, p.full_channel)
    return ChannelOperators(
        D=D / p.phi, Gn=gn.matrix(face), Gt=gt.matrix(face), rows_in_input=np.arange(g.n),
        blocks=blocks, P_face=np.concatenate(pressure), face_length=np.concatenate(length),
        face_row=np.concatenate(row), wall_c=np.concatenate(wall_c),
        wall_src=np.zeros(n_wall) if wall_source is None else np.asarray(wall_source, float),
        wall_index=np.arange(n_wall),
        body=np.zeros(g.n) if body is None else np.asarray(body, float),
        Dy_cell=Dy, Dz_cell=Dz, cells_shape=(nz, ny), centre_cols=cols, centre_weights=weights)


def restrict(ops: ChannelOperators, patch: Patch) -> ChannelOperators:
    """``ops`` (the whole channel's) on ``patch``: the owned cells' rows of
    ``D`` and the faces they touch, those faces' rows of ``Gn`` and ``Gt`` on
    the seen cells (a ``ValueError`` if a row reaches beyond the halo), and
    every per-face and per-cell array selected alike."""
    owned = patch.owned
    D = sp.csr_matrix(ops.D)[owned]
    faces = np.unique(D.indices)
    at = lambda i: int(np.searchsorted(faces, i))  # noqa: E731 (position among kept faces)
    blocks = {name: slice(at(b.start), at(b.stop)) for name, b in ops.blocks.items()}
    wall = faces[blocks["wall"]] - ops.blocks["wall"].start
    (i0, i1), (k0, k1) = patch.y_range, patch.z_range
    mine = (ops.centre_cols >= i0) & (ops.centre_cols < i1)
    return ChannelOperators(
        D=D[:, faces], Gn=restrict_rows(sp.csr_matrix(ops.Gn)[faces], patch, "Gn"),
        Gt=restrict_rows(sp.csr_matrix(ops.Gt)[faces], patch, "Gt"),
        rows_in_input=patch.owned_in_seen(), blocks=blocks, P_face=ops.P_face[faces],
        face_length=ops.face_length[faces], face_row=ops.face_row[faces],
        wall_c=ops.wall_c[wall], wall_src=ops.wall_src[wall], wall_index=ops.wall_index[wall],
        body=ops.body[owned],
        Dy_cell=restrict_rows(sp.csr_matrix(ops.Dy_cell)[owned], patch, "Dy"),
        Dz_cell=restrict_rows(sp.csr_matrix(ops.Dz_cell)[owned], patch, "Dz"),
        cells_shape=(k1 - k0, i1 - i0), centre_cols=ops.centre_cols[mine] - i0,
        centre_weights=ops.centre_weights[mine])
