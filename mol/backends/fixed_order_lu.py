"""Sparse LU of ``D - hg J`` on a fixed pattern, its fill-reducing ordering
computed once.

SUNDIALS' SuperLU_MT (``linear_solver=sparse``) redoes its column ordering
at every factorisation; so does scipy's ``splu`` when it is given an
ordering.  The pattern of the iteration matrix does not change during a
run, so :class:`FixedOrderLU` orders it once (:func:`fill_reducing_order`:
SuperLU's minimum degree on ``A + A^T``, the ordering with the least fill
measured on the channel's matrices, docs/performance.md "Scaling with the
grid"), keeps the index arrays that permute the matrix's values into that
order symmetrically (rows and columns alike, so that the diagonal stays on
the diagonal), and factorises every new matrix with ``splu`` in its natural
ordering.  Pivoting stays on (threshold :data:`PIVOT_THRESHOLD` towards the
diagonal): the factors are exact LU factors of the permuted matrix, and a
solve is exact to round-off.  No Python loop runs over entries: the
permutation is one gather of the value array.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

#: SuperLU's ordering computed once for the pattern (scipy's ``permc_spec``).
ORDERING = "MMD_AT_PLUS_A"
#: SuperLU's ``diag_pivot_thresh``: the diagonal is the pivot unless it is
#: below this share of its column's largest entry (threshold partial pivoting).
PIVOT_THRESHOLD = 0.1
#: SuperLU's panel size (columns factorised together).  1 factorised the
#: channel's Newton matrices in 0.7 of the time of scipy's default (10):
#: 15.3 against 20.8 ms at 9,984 unknowns and 24.5 against 33.8 ms at 15,040
#: (medians of 15; 4 was as fast, 2 between; 2026-12-18, 2-core x86_64,
#: shared: ``OPENBLAS_NUM_THREADS=1 benchmarks/lu_factor_cost.py --rounds 15``).
PANEL_SIZE = 1
#: Bytes per entry of the LU factors: a double and an ``int32`` row index.
ENTRY_BYTES = 12


def fill_reducing_order(matrix: sp.csc_matrix) -> tuple[np.ndarray, int]:
    """``(order, fill)``: the ordering of :data:`ORDERING` for the pattern of
    ``matrix`` (position ``k`` of the ordered matrix holds row and column
    ``order[k]``), and the entries of the LU factors of ``matrix`` in it.
    One SuperLU factorisation with that ordering."""
    from scipy.sparse.linalg import splu

    lu = splu(matrix, permc_spec=ORDERING, diag_pivot_thresh=PIVOT_THRESHOLD,
              options=dict(SymmetricMode=True))
    return np.argsort(lu.perm_c), int(lu.L.nnz + lu.U.nnz)


class FixedOrderLU:
    """LU of ``D - hg J`` for Jacobian values ``J`` in ``pattern``'s CSC order
    and a diagonal ``D``, every factorisation in the ordering computed once at
    construction (on the pattern with diagonally dominant values, so that the
    fill it reports is that of the ordering itself).

    Attributes: ``order`` (the ordering), ``fill`` (entries of the factors in
    it), ``n_orderings`` (1), ``n_factor`` (factorisations)."""

    kind = f"sparse LU (SuperLU, {ORDERING} ordering computed once)"

    def __init__(self, pattern) -> None:
        n = pattern.n
        self.n = n
        # the pattern with its diagonal, in CSC order; each J entry's and each
        # diagonal entry's slot in it
        ones = sp.csc_matrix((np.ones(pattern.nnz), pattern.indices, pattern.indptr),
                             shape=(n, n))
        union = (ones + sp.identity(n, format="csc")).tocsc()
        union.sort_indices()
        keys = (np.repeat(np.arange(n, dtype=np.int64), np.diff(union.indptr)) * n
                + union.indices)
        self.jac_slots = np.searchsorted(keys, pattern.cols.astype(np.int64) * n + pattern.indices)
        self.diag_slots = np.searchsorted(keys, np.arange(n, dtype=np.int64) * (n + 1))
        self.values = np.zeros(union.nnz)
        # the ordering, from diagonally dominant values in the pattern
        probe = union.copy()
        probe.data[:] = -1.0
        probe.data[self.diag_slots] = np.diff(union.indptr) + 1.0
        self.order, self.fill = fill_reducing_order(probe)
        self.n_orderings = 1
        # the symmetric permutation as a gather: the ordered matrix's value
        # array is values[gather]
        numbered = union.copy()
        numbered.data = np.arange(union.nnz, dtype=float)
        ordered = numbered[self.order][:, self.order].tocsc()
        ordered.sort_indices()
        self.gather = ordered.data.astype(np.int64)
        self.ordered = sp.csc_matrix((np.zeros(union.nnz), ordered.indices, ordered.indptr),
                                     shape=(n, n))
        self.lu = None
        self.n_factor = 0

    @property
    def bytes(self) -> int:
        """Bytes of the LU factors in the ordering (their fill at the probe)."""
        return ENTRY_BYTES * self.fill

    def factor(self, jac, hg: float, diagonal=None) -> None:
        """Factorise ``D - hg J`` (``D`` the identity when ``diagonal`` is
        None) in the stored ordering."""
        from scipy.sparse.linalg import splu

        values = self.values
        values[:] = 0.0
        values[self.jac_slots] = -hg * np.asarray(jac, dtype=float)
        values[self.diag_slots] += 1.0 if diagonal is None else diagonal
        self.ordered.data = values[self.gather]
        self.lu = splu(self.ordered, permc_spec="NATURAL", diag_pivot_thresh=PIVOT_THRESHOLD,
                       panel_size=PANEL_SIZE, options=dict(SymmetricMode=True))
        self.n_factor += 1

    def solve(self, b) -> np.ndarray:
        """``(D - hg J)^-1 b`` with the last factorisation."""
        x = np.empty(self.n)
        x[self.order] = self.lu.solve(np.asarray(b, dtype=float)[self.order])
        return x
