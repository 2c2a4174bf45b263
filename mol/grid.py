"""Cell-centred structured grids in two dimensions (y, z).

Unknowns are stored with ``y`` varying fastest: the cell ``(i, k)`` (``i`` along
``y``, ``k`` along ``z``) has flat index ``k * ny + i``, so ``u.reshape(nz, ny)``
gives ``u[k, i]``.  With this ordering a box stencil of width 1 has a Jacobian
bandwidth of ``ny + 1``, the smaller one when ``ny < nz`` (our channels are
narrower than they are deep).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid2D:
    """A uniform cell-centred grid on ``[y_lo, y_hi] x [z_lo, z_hi]``.

    Parameters
    ----------
    ny, nz : int
        Number of cells along ``y`` and ``z``.
    y_lo, y_hi, z_lo, z_hi : float
        Extent of the domain (in the problem's length unit).
    """

    ny: int
    nz: int
    y_lo: float
    y_hi: float
    z_lo: float
    z_hi: float

    def __post_init__(self) -> None:
        if self.ny < 1 or self.nz < 1:
            raise ValueError(f"grid needs at least one cell per direction, got {self.ny}x{self.nz}")
        if not (self.y_hi > self.y_lo and self.z_hi > self.z_lo):
            raise ValueError("grid extent must be positive in both directions")

    @property
    def n(self) -> int:
        """Number of cells."""
        return self.ny * self.nz

    @property
    def dy(self) -> float:
        return (self.y_hi - self.y_lo) / self.ny

    @property
    def dz(self) -> float:
        return (self.z_hi - self.z_lo) / self.nz

    @property
    def y_centres(self) -> np.ndarray:
        """Cell-centre ``y`` coordinates, shape ``(ny,)``."""
        return self.y_lo + (np.arange(self.ny) + 0.5) * self.dy

    @property
    def z_centres(self) -> np.ndarray:
        """Cell-centre ``z`` coordinates, shape ``(nz,)``."""
        return self.z_lo + (np.arange(self.nz) + 0.5) * self.dz

    @property
    def y_faces(self) -> np.ndarray:
        """Face ``y`` coordinates, shape ``(ny + 1,)``."""
        return self.y_lo + np.arange(self.ny + 1) * self.dy

    @property
    def z_faces(self) -> np.ndarray:
        """Face ``z`` coordinates, shape ``(nz + 1,)``."""
        return self.z_lo + np.arange(self.nz + 1) * self.dz

    def index(self, i, k):
        """Flat index of cell ``(i, k)``; works on integer arrays."""
        return np.asarray(k) * self.ny + np.asarray(i)

    def cell_area(self) -> float:
        return self.dy * self.dz

    def describe(self) -> dict:
        return {"ny": self.ny, "nz": self.nz, "dy": self.dy, "dz": self.dz,
                "y": [self.y_lo, self.y_hi], "z": [self.z_lo, self.z_hi]}
