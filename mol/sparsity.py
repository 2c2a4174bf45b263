"""Jacobian sparsity patterns built from the stencil, never from probing.

A :class:`SparsityPattern` is a fixed set of ``(row, col)`` positions stored in
compressed sparse column (CSC) order with ``int32`` indices, which is the layout
scikit-sundae's sparse (SuperLU_MT) solver reads and what the other adapters
translate from.  Jacobian *values* are always a 1-D array aligned with
:attr:`SparsityPattern.indices`.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .grid import Grid2D

INDEX_DTYPE = np.int32


class SparsityPattern:
    """Fixed CSC sparsity pattern of a square ``n x n`` Jacobian.

    Parameters
    ----------
    n : int
        Number of unknowns.
    indptr, indices : array_like of int
        CSC column pointers (length ``n + 1``) and row indices (length ``nnz``),
        rows sorted within each column.
    """

    def __init__(self, n: int, indptr, indices) -> None:
        self.n = int(n)
        self.indptr = np.ascontiguousarray(indptr, dtype=INDEX_DTYPE)
        self.indices = np.ascontiguousarray(indices, dtype=INDEX_DTYPE)
        if self.indptr.shape != (self.n + 1,) or self.indptr[-1] != self.indices.size:
            raise ValueError("inconsistent CSC pattern")
        cols = np.repeat(np.arange(self.n, dtype=INDEX_DTYPE), np.diff(self.indptr))
        self.cols = cols
        # Keys for locating (row, col) positions by binary search: CSC order is
        # sorted by (col, row), hence by col * n + row.
        self._keys = cols.astype(np.int64) * self.n + self.indices

    # ----------------------------------------------------------------- build
    @classmethod
    def from_coo(cls, n: int, rows, cols) -> "SparsityPattern":
        """Pattern holding every ``(rows[j], cols[j])`` (duplicates merged)."""
        m = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsc()
        m.sum_duplicates()
        m.sort_indices()
        return cls(n, m.indptr, m.indices)

    @classmethod
    def box_stencil(cls, grid: Grid2D, width: int = 1) -> "SparsityPattern":
        """Pattern of a box stencil: cell ``(i, k)`` couples to every cell
        ``(i + a, k + b)`` with ``|a|, |b| <= width`` inside the grid."""
        i, k = np.meshgrid(np.arange(grid.ny), np.arange(grid.nz), indexing="xy")
        i, k = i.ravel(), k.ravel()
        rows, cols = [], []
        for a in range(-width, width + 1):
            for b in range(-width, width + 1):
                ia, kb = i + a, k + b
                ok = (ia >= 0) & (ia < grid.ny) & (kb >= 0) & (kb < grid.nz)
                rows.append(grid.index(i[ok], k[ok]))
                cols.append(grid.index(ia[ok], kb[ok]))
        return cls.from_coo(grid.n, np.concatenate(rows), np.concatenate(cols))

    # ----------------------------------------------------------------- query
    @property
    def nnz(self) -> int:
        return int(self.indices.size)

    def slots(self, rows, cols) -> np.ndarray:
        """Positions in the CSC value array of the entries ``(rows, cols)``.

        Raises
        ------
        ValueError
            If any entry lies outside the pattern (the stencil was wrong).
        """
        keys = np.asarray(cols, dtype=np.int64) * self.n + np.asarray(rows, dtype=np.int64)
        pos = np.searchsorted(self._keys, keys)
        pos = np.minimum(pos, self.nnz - 1)
        bad = self._keys[pos] != keys
        if np.any(bad):
            j = int(np.flatnonzero(bad)[0])
            raise ValueError(f"entry ({int(np.ravel(rows)[j])}, {int(np.ravel(cols)[j])}) "
                             "is outside the sparsity pattern")
        return pos.astype(np.int64)

    def to_csc(self, values) -> sp.csc_matrix:
        """A scipy CSC matrix with the given values in this pattern."""
        return sp.csc_matrix((np.asarray(values, dtype=float), self.indices, self.indptr),
                             shape=(self.n, self.n))

    def bandwidths(self) -> tuple[int, int]:
        """``(lower, upper)`` bandwidths: ``row - col`` ranges over ``[-upper, lower]``."""
        d = self.indices.astype(np.int64) - self.cols
        return int(max(d.max(), 0)), int(max(-d.min(), 0))

    def column_colouring(self) -> np.ndarray:
        """Greedy colouring of the columns in index order: no two columns of
        one colour share a row, so one finite-difference perturbation per
        colour recovers every entry.  The columns that share a row are the
        off-diagonal entries of ``A^T A`` (``A`` the pattern's 0/1 matrix),
        one sparse product; the greedy pass over them is compiled
        (:func:`_greedy_colours`).  Returns the colour of each column, shape
        ``(n,)``."""
        a = sp.csc_matrix((np.ones(self.nnz, dtype=np.int32), self.indices, self.indptr),
                          shape=(self.n, self.n))
        shared = (a.T @ a).tocsr()
        shared.sort_indices()
        return _greedy_colours(self.n, shared.indptr.astype(np.int64),
                               shared.indices.astype(np.int64))


def _greedy_colours(n: int, indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Each column in turn takes the smallest colour none of its neighbours
    (``indices[indptr[c]:indptr[c+1]]``, itself included) has yet: the
    sequential greedy colouring, in machine code (numba)."""
    return _greedy_kernel()(n, indptr, indices)


_KERNEL = []


def _greedy_kernel():
    """The compiled greedy pass (numba, cached on disk), built on first use."""
    if not _KERNEL:
        from numba import njit

        @njit(cache=True)
        def greedy(n, indptr, indices):
            colour = np.full(n, -1, dtype=np.int64)
            # mark[k] == c: colour k is taken by a neighbour of column c
            mark = np.full(n + 1, -1, dtype=np.int64)
            for c in range(n):
                for p in range(indptr[c], indptr[c + 1]):
                    k = colour[indices[p]]
                    if k >= 0:
                        mark[k] = c
                k = 0
                while mark[k] == c:
                    k += 1
                colour[c] = k
            return colour

        _KERNEL.append(greedy)
    return _KERNEL[0]
