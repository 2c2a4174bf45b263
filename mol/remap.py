"""Conservative remapping of cell averages from one tensor-product grid onto
another (:class:`~mol.grid.Grid2D`, uniform or graded, any extents).

In each direction the source averages are reconstructed as one linear
function per cell: the central slope through the neighbouring centres (exact
for a linear field on a graded grid), limited so that the reconstruction
stays within the range of the cell and its two neighbours (Barth and
Jespersen's limiter: no new extrema, no negative values from non-negative
data).  A target cell's average is the exact integral of that reconstruction
over it, divided by its width: every slope integrates to zero over its own
cell, so the integral over any union of source cells is kept to rounding
(conservative), and a linear field is reproduced exactly (second order).  The
reconstruction is zero outside the source's extent, so a target cell beyond
it averages in rest.  The 2-D remap is the 1-D remap along each axis in
turn, which keeps the integral over the common extent as well.

The ends of each direction say what lies beyond them (a ghost cell, mirrored
about the end face): ``"even"`` (zero normal gradient: a symmetry plane, a
stress-free surface; the end cell keeps its central slope unlimited, exact for
a profile symmetric about the face), ``"odd"`` (a zero value at the face: a
no-slip wall; the limiter's bound there is 0) or ``"linear"`` (the slope of
the two end cells carried through the face).
"""
from __future__ import annotations

import numpy as np

from .grid import Grid2D

#: What a direction's end may say about the field beyond it.
ENDS = ("even", "odd", "linear")


def limited_slopes(faces, values, lo: str = "linear", hi: str = "linear") -> np.ndarray:
    """Limited slopes (value per unit length) of the cell averages ``values``
    (shape ``(n, ...)``, along axis 0) on the cells with ``faces`` (shape
    ``(n + 1,)``); ``lo`` and ``hi`` are the ends (:data:`ENDS`)."""
    f = np.asarray(faces, float)
    v = np.asarray(values, float)
    for end in (lo, hi):
        if end not in ENDS:
            raise ValueError(f"remap end {end!r}: allowed {', '.join(ENDS)}")
    c = 0.5 * (f[:-1] + f[1:])
    if v.shape[0] == 1:
        return np.zeros_like(v)
    shape = (-1,) + (1,) * (v.ndim - 1)

    def ghost(end, face, k, k1):
        cg = 2 * face - c[k]
        if end == "even":
            return cg, v[k]
        if end == "odd":
            return cg, -v[k]
        return cg, v[k] + (v[k1] - v[k]) * (cg - c[k]) / (c[k1] - c[k])

    cl, vl = ghost(lo, f[0], 0, 1)
    ch, vh = ghost(hi, f[-1], -1, -2)
    cc = np.concatenate([[cl], c, [ch]])
    vv = np.concatenate([vl[None], v, vh[None]])
    slope = (vv[2:] - vv[:-2]) / (cc[2:] - cc[:-2]).reshape(shape)
    # the bounds beyond an odd end are its face value, 0, not the ghost's
    bound = vv.copy()
    for end, k in ((lo, 0), (hi, -1)):
        if end == "odd":
            bound[k] = 0.0
    near = np.stack([bound[:-2], v, bound[2:]])
    reach = np.abs(slope) * (0.5 * np.diff(f)).reshape(shape)    # centre to face
    room = np.minimum(near.max(axis=0) - v, v - near.min(axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        phi = np.clip(np.where(reach > room, room / reach, 1.0), 0.0, 1.0)
    # an even end's extremum is its mirror's: the end cell keeps the central
    # slope (exact for a parabola symmetric about the end face)
    for end, k in ((lo, 0), (hi, -1)):
        if end == "even":
            phi[k] = 1.0
    return slope * phi


def remap_1d(faces, values, new_faces, lo: str = "linear", hi: str = "linear",
             axis: int = 0) -> np.ndarray:
    """The averages of ``values`` (cell averages on ``faces`` along ``axis``)
    over the cells with ``new_faces``; the reconstruction is zero outside
    ``[faces[0], faces[-1]]``.  The same faces return a copy of ``values``."""
    f, g = np.asarray(faces, float), np.asarray(new_faces, float)
    v = np.moveaxis(np.asarray(values, float), axis, 0)
    if v.shape[0] != f.size - 1:
        raise ValueError(f"remap_1d: {v.shape[0]} values on {f.size - 1} cells")
    if f.shape == g.shape and np.array_equal(f, g):
        return np.moveaxis(v.copy(), 0, axis)
    s = limited_slopes(f, v, lo, hi)
    h = np.diff(f)
    c = 0.5 * (f[:-1] + f[1:])
    shape = (-1,) + (1,) * (v.ndim - 1)
    start = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v * h.reshape(shape), 0)])

    def primitive(x):
        """Integral of the reconstruction from faces[0] to each of ``x``."""
        x = np.clip(x, f[0], f[-1])
        k = np.clip(np.searchsorted(f, x, side="right") - 1, 0, f.size - 2)
        a, m = (x - f[k]).reshape(shape), (f[k] - c[k]).reshape(shape)
        return start[k] + v[k] * a + 0.5 * s[k] * ((a + m) ** 2 - m ** 2)

    total = primitive(g)
    out = (total[1:] - total[:-1]) / np.diff(g).reshape(shape)
    return np.moveaxis(out, 0, axis)


def remap(grid: Grid2D, values, new_grid: Grid2D, ends=(("linear", "linear"),
                                                        ("linear", "linear"))) -> np.ndarray:
    """The cell averages of ``values`` (on ``grid``, shape ``(nz, ny)`` or
    flat ``(n,)``) over the cells of ``new_grid``, shape ``(new_grid.nz,
    new_grid.ny)``: along ``z`` then along ``y``.  ``ends`` is ``((z_lo,
    z_hi), (y_lo, y_hi))`` (:data:`ENDS`)."""
    (z_lo, z_hi), (y_lo, y_hi) = ends
    v = np.asarray(values, float).reshape(grid.nz, grid.ny)
    v = remap_1d(grid.z_faces, v, new_grid.z_faces, z_lo, z_hi, axis=0)
    return remap_1d(grid.y_faces, v, new_grid.y_faces, y_lo, y_hi, axis=1)
