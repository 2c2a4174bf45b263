"""Cell-centred structured grids in two dimensions (y, z), uniform or graded.

Unknowns are stored with ``y`` varying fastest: the cell ``(i, k)`` (``i`` along
``y``, ``k`` along ``z``) has flat index ``k * ny + i``, so ``u.reshape(nz, ny)``
gives ``u[k, i]``.  With this ordering a box stencil of width 1 has a Jacobian
bandwidth of ``ny + 1``, the smaller one when ``ny < nz`` (order the longer
direction as ``z``).

A grid is a tensor product of two sets of cell faces.  Cell centres are the
midpoints of their faces, so a cell's mean of a linear function is its value
at the centre.  :func:`graded_faces` builds faces that are fine at one end and
grow geometrically (with a bounded ratio) toward the other: the usual way to
resolve a boundary layer or a boundary singularity at a fixed cost.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def graded_faces(length: float, fine: float, coarse: float, growth: float,
                 reverse: bool = False, layers=()) -> np.ndarray:
    """Faces of ``[0, length]`` whose cells start at ``fine`` next to 0 and grow
    by ``growth`` per cell up to a cap: ``coarse``, or the size of a layer.

    ``layers`` is a sequence of ``(end, size)`` pairs with increasing ``end``
    and non-decreasing ``size`` (at most ``coarse``): from 0 to the first
    ``end`` cells are capped at the first ``size``, and so on; beyond the last
    layer the cap is ``coarse``.  The sizes are then scaled by one common
    factor (within ``1 + coarse / length`` of 1) so that they fill the
    interval exactly: neighbouring cells never differ by more than
    ``growth``; with ``growth = 1`` every cell is ``fine``.  ``reverse``
    mirrors the grid (fine next to ``length``).  Refining the family (every
    size ``/ r``, ``growth ** (1 / r)``) refines nearly one smooth mapping:
    only the final common factor differs between levels (by about 1 %).

    Returns
    -------
    ndarray, shape ``(n + 1,)``
        Increasing face coordinates from 0 to ``length``.
    """
    if not (length > 0 and 0 < fine <= coarse and growth >= 1):
        raise ValueError(f"graded_faces needs length > 0, 0 < fine <= coarse, growth >= 1; "
                         f"got {length}, {fine}, {coarse}, {growth}")
    layers = [(float(e), float(s)) for e, s in layers]
    caps = [s for _, s in layers] + [coarse]
    if any(b < a for a, b in zip(caps, caps[1:])) or min(caps) < fine:
        raise ValueError("graded_faces: layer sizes must grow from fine to coarse")

    def cap(z):
        for end, size in layers:
            if z < end:
                return size
        return coarse

    sizes, z, h = [], 0.0, min(fine, length)
    while z < length:                 # growth 1: every cell stays at ``fine``
        h = min(h * growth, cap(z)) if sizes else h
        sizes.append(h)
        z += h
    sizes = np.array(sizes)
    if sizes.size > 1 and (z - length) > 0.5 * sizes[-1]:
        sizes = sizes[:-1]                       # nearer to the length without the last
    sizes *= length / sizes.sum()
    faces = np.concatenate([[0.0], np.cumsum(sizes)])
    faces[-1] = length
    if reverse:
        faces = length - faces[::-1]
        faces[0] = 0.0
    return faces


@dataclass(frozen=True)
class Grid2D:
    """A cell-centred grid on ``[y_lo, y_hi] x [z_lo, z_hi]``.

    Parameters
    ----------
    ny, nz : int
        Number of cells along ``y`` and ``z``.
    y_lo, y_hi, z_lo, z_hi : float
        Extent of the domain (in the problem's length unit).
    y_edges, z_edges : tuple of float, optional
        Face coordinates of a graded grid (``ny + 1`` and ``nz + 1`` increasing
        values from ``lo`` to ``hi``); ``None`` is uniform.  Build graded grids
        with :meth:`from_faces`.
    """

    ny: int
    nz: int
    y_lo: float
    y_hi: float
    z_lo: float
    z_hi: float
    y_edges: tuple | None = field(default=None, repr=False)
    z_edges: tuple | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.ny < 1 or self.nz < 1:
            raise ValueError(f"grid needs at least one cell per direction, got {self.ny}x{self.nz}")
        if not (self.y_hi > self.y_lo and self.z_hi > self.z_lo):
            raise ValueError("grid extent must be positive in both directions")
        for name, edges, n in (("y", self.y_edges, self.ny), ("z", self.z_edges, self.nz)):
            if edges is not None:
                e = np.asarray(edges)
                if e.shape != (n + 1,) or np.any(np.diff(e) <= 0):
                    raise ValueError(f"{name} faces must be {n + 1} increasing values")

    @classmethod
    def from_faces(cls, y_faces, z_faces) -> "Grid2D":
        """A grid with the given face coordinates in ``y`` and ``z``."""
        def edges(f):
            f = np.asarray(f, dtype=float)
            h = np.diff(f)
            # equal sizes (to rounding) are stored as a uniform direction
            return None if np.allclose(h, h.mean(), rtol=1e-12, atol=0) else tuple(f.tolist())

        yf, zf = np.asarray(y_faces, dtype=float), np.asarray(z_faces, dtype=float)
        return cls(yf.size - 1, zf.size - 1, float(yf[0]), float(yf[-1]), float(zf[0]),
                   float(zf[-1]), edges(yf), edges(zf))

    @property
    def n(self) -> int:
        """Number of cells."""
        return self.ny * self.nz

    @property
    def uniform(self) -> bool:
        return self.y_edges is None and self.z_edges is None

    def _uniform_size(self, axis: str) -> float:
        """The one cell size along ``axis`` of a direction that is uniform;
        a graded direction has none, and a single number would be misread
        (the largest cell is not the one that resolves a boundary layer)."""
        edges = self.y_edges if axis == "y" else self.z_edges
        if edges is not None:
            sizes = np.diff(np.asarray(edges))
            raise ValueError(
                f"Grid2D.d{axis} is the cell size of a grid uniform in {axis}; this grid is "
                f"graded in {axis} ({sizes.min():.3g} to {sizes.max():.3g}): use "
                f"d{axis}_cells (every size, in order), d{axis}_min, d{axis}_max or "
                f"{'column_widths' if axis == 'y' else 'row_heights'}(lo, hi)")
        lo, hi, n = (self.y_lo, self.y_hi, self.ny) if axis == "y" else \
            (self.z_lo, self.z_hi, self.nz)
        return (hi - lo) / n

    @property
    def dy(self) -> float:
        """Cell width in ``y`` of a grid uniform in ``y``; raises
        :class:`ValueError` on a grid graded in ``y`` (see :attr:`dy_cells`)."""
        return self._uniform_size("y")

    @property
    def dz(self) -> float:
        """Cell height in ``z`` of a grid uniform in ``z``; raises
        :class:`ValueError` on a grid graded in ``z`` (see :attr:`dz_cells`)."""
        return self._uniform_size("z")

    @property
    def dy_cells(self) -> np.ndarray:
        """Width of every column of cells, in ``y`` order, shape ``(ny,)``
        (the same as :attr:`y_widths`)."""
        return self.y_widths

    @property
    def dz_cells(self) -> np.ndarray:
        """Height of every row of cells, in ``z`` order, shape ``(nz,)``
        (the same as :attr:`z_widths`)."""
        return self.z_widths

    @property
    def dy_min(self) -> float:
        """The narrowest column (length unit of the grid)."""
        return float(self.y_widths.min())

    @property
    def dy_max(self) -> float:
        """The widest column (length unit of the grid)."""
        return float(self.y_widths.max())

    @property
    def dz_min(self) -> float:
        """The lowest row (length unit of the grid)."""
        return float(self.z_widths.min())

    @property
    def dz_max(self) -> float:
        """The highest row (length unit of the grid)."""
        return float(self.z_widths.max())

    def row_heights(self, z0: float, z1: float) -> np.ndarray:
        """Heights of the rows that hold some of ``[z0, z1]`` (those whose
        cells overlap it), in ``z`` order: what resolves a layer lying
        there.  Empty when the interval misses the grid."""
        f = self.z_faces
        return np.diff(f)[(f[1:] > min(z0, z1)) & (f[:-1] < max(z0, z1))]

    def column_widths(self, y0: float, y1: float) -> np.ndarray:
        """Widths of the columns that hold some of ``[y0, y1]``, in ``y``
        order (see :meth:`row_heights`)."""
        f = self.y_faces
        return np.diff(f)[(f[1:] > min(y0, y1)) & (f[:-1] < max(y0, y1))]

    @property
    def y_faces(self) -> np.ndarray:
        """Face ``y`` coordinates, shape ``(ny + 1,)``."""
        if self.y_edges is not None:
            return np.array(self.y_edges)
        return self.y_lo + np.arange(self.ny + 1) * ((self.y_hi - self.y_lo) / self.ny)

    @property
    def z_faces(self) -> np.ndarray:
        """Face ``z`` coordinates, shape ``(nz + 1,)``."""
        if self.z_edges is not None:
            return np.array(self.z_edges)
        return self.z_lo + np.arange(self.nz + 1) * ((self.z_hi - self.z_lo) / self.nz)

    @property
    def y_widths(self) -> np.ndarray:
        """Cell widths in ``y``, shape ``(ny,)``."""
        return np.diff(self.y_faces)

    @property
    def z_widths(self) -> np.ndarray:
        """Cell heights in ``z``, shape ``(nz,)``."""
        return np.diff(self.z_faces)

    @property
    def y_centres(self) -> np.ndarray:
        """Cell-centre ``y`` coordinates, shape ``(ny,)``."""
        f = self.y_faces
        return 0.5 * (f[:-1] + f[1:])

    @property
    def z_centres(self) -> np.ndarray:
        """Cell-centre ``z`` coordinates, shape ``(nz,)``."""
        f = self.z_faces
        return 0.5 * (f[:-1] + f[1:])

    def index(self, i, k):
        """Flat index of cell ``(i, k)`` (``i`` along ``y``, ``k`` along ``z``):
        ``k * ny + i``, so ``y`` varies fastest and ``u.reshape(nz, ny)[k, i]``
        is the cell's value; works on integer arrays."""
        return np.asarray(k) * self.ny + np.asarray(i)

    def cell_areas(self) -> np.ndarray:
        """Area of every cell in flat order, shape ``(n,)``."""
        return np.outer(self.z_widths, self.y_widths).ravel()

    def describe(self) -> dict:
        out = {"ny": self.ny, "nz": self.nz, "y": [self.y_lo, self.y_hi],
               "z": [self.z_lo, self.z_hi], "uniform": self.uniform}
        if self.uniform:
            out.update(dy=self.dy, dz=self.dz)
        else:
            hy, hz = self.y_widths, self.z_widths
            out.update(dy_min=float(hy.min()), dy_max=float(hy.max()),
                       dz_min=float(hz.min()), dz_max=float(hz.max()))
        out.update(y_faces=self.y_faces.tolist(), z_faces=self.z_faces.tolist())
        return out
