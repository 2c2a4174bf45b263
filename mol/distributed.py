"""One system over several MPI ranks: what a distributed solve asks of a
system, and the rank's patch of the grid that it hands over.

A grid system (``grid.ny * grid.nz == n``, one unknown per cell in the
grid's natural order ``k * ny + i``) is partitioned by PETSc's DMDA into
rectangular patches, one per rank.  A rank *owns* the cells of its patch and
*sees* them plus a halo of ``width`` cells on every side (clipped at the
grid's edges): its ghosted local vector, refreshed from the neighbours
before every evaluation.  No rank holds the whole state during the solve.

Contract
--------
A system that can be distributed has a method ``distributed(patch)``
(:class:`Patch`) returning a *local system* with

* ``rhs(t, u_seen)``: ``du/dt`` of the owned cells, shape
  ``(patch.n_owned,)``, from the values of the seen cells ``u_seen`` (shape
  ``(patch.n_seen,)``, in the order of ``patch.seen``);
* ``jacobian(t, u_seen)``: the values of ``d rhs / du`` at the positions
  ``(jacobian_rows[j], jacobian_cols[j])``, both indices into ``patch.seen``
  (rows are owned cells);
* ``observable_parts(t, u_seen)``: ``(sums, maxima)``, two 1-D float arrays
  of fixed lengths ``n_sum_parts`` and ``n_max_parts``, which every rank
  computes from its own cells alone; the solve adds the sums and takes the
  maxima over the ranks (one reduction each);
* ``observables_from_parts(t, sums, maxima)``: the observables (a dict, as
  :meth:`mol.SemiDiscreteSystem.observables`), the same on every rank.

The owned cells' values come in and go out in the order of ``patch.owned``.
Everything else (``n``, ``pattern``, ``grid``, ``initial_state``) is the
whole system's, which every rank builds at set-up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Patch:
    """A rank's part of an ``ny x nz`` grid.

    ``y_range = (i0, i1)`` and ``z_range = (k0, k1)`` are the owned columns
    and rows (half-open); ``seen_y`` and ``seen_z`` the same with the halo.
    ``owned`` and ``seen`` are the natural indices ``k * ny + i`` of those
    cells, rows of ``z`` outermost (increasing)."""

    ny: int
    nz: int
    y_range: tuple[int, int]
    z_range: tuple[int, int]
    seen_y: tuple[int, int]
    seen_z: tuple[int, int]
    rank: int
    size: int

    @staticmethod
    def _cells(ny, yr, zr) -> np.ndarray:
        i = np.arange(*yr)
        k = np.arange(*zr)
        return (k[:, None] * ny + i[None, :]).ravel()

    @property
    def owned(self) -> np.ndarray:
        return self._cells(self.ny, self.y_range, self.z_range)

    @property
    def seen(self) -> np.ndarray:
        return self._cells(self.ny, self.seen_y, self.seen_z)

    @property
    def n_owned(self) -> int:
        return (self.y_range[1] - self.y_range[0]) * (self.z_range[1] - self.z_range[0])

    @property
    def n_seen(self) -> int:
        return (self.seen_y[1] - self.seen_y[0]) * (self.seen_z[1] - self.seen_z[0])

    def owned_in_seen(self) -> np.ndarray:
        """Positions of the owned cells in the seen ones."""
        return np.searchsorted(self.seen, self.owned)


def stencil_reach(pattern, ny: int) -> int:
    """The largest ``max(|di|, |dk|)`` between a row's cell and a column's
    cell over the entries of ``pattern`` (natural order on an ``ny``-wide
    grid): the halo a rank needs to evaluate its own rows."""
    rows = pattern.indices.astype(np.int64)
    cols = pattern.cols.astype(np.int64)
    di = np.abs(rows % ny - cols % ny)
    dk = np.abs(rows // ny - cols // ny)
    return int(max(di.max(initial=0), dk.max(initial=0)))


def restrict_rows(matrix, patch: Patch, what: str):
    """``matrix`` (a scipy sparse matrix over the whole grid's cells in its
    columns) restricted to the seen cells, with a check that nothing was cut
    off: a row reaching outside the halo is a ``ValueError`` naming
    ``what``."""
    import scipy.sparse as sp

    m = sp.csr_matrix(matrix)
    kept = m[:, patch.seen]
    if kept.nnz != m.nnz:
        raise ValueError(f"{what} reaches beyond the halo of {patch.seen_y}, {patch.seen_z}: "
                         f"the system's stencil_width is too small")
    return kept


def mpi_comm(comm):
    """An mpi4py communicator from ``comm`` (mpi4py's, petsc4py's, or
    ``None``: ``None``)."""
    if comm is None:
        return None
    if hasattr(comm, "tompi4py"):
        return comm.tompi4py()
    return comm


def comm_size(comm) -> int:
    """The number of ranks of ``comm`` (1 for ``None``)."""
    c = mpi_comm(comm)
    return 1 if c is None else int(c.Get_size())
