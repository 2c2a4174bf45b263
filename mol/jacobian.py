"""Jacobian tools: chain-rule assembly of flux-form operators into a fixed
pattern, and a coloured finite-difference Jacobian to check it against.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from .sparsity import SparsityPattern


class FluxJacobian:
    """Jacobian of ``r(u) = D @ F(G_1 @ u, ..., G_m @ u)`` in a fixed pattern.

    A finite-volume operator takes linear stencils of the unknowns to each face
    (``G_j``, shape ``(n_faces, n)``), evaluates a pointwise nonlinear flux per
    face, and sums the face fluxes into the cells (``D``, shape ``(n, n_faces)``).
    Its Jacobian is ``sum_j D diag(dF/dg_j) G_j``.  Every product ``D[r, f] *
    G_j[f, c]`` is fixed, so it is expanded once here into ``(slot, face,
    weight)`` triplets; each evaluation is then a single weighted ``bincount``
    into the CSC value array, with no sparse-matrix products and no Python loop
    over entries.

    Parameters
    ----------
    pattern : SparsityPattern
        Target pattern; every product entry must lie inside it.
    divergence : sparse matrix, shape ``(n, n_faces)``
    gradients : sequence of sparse matrices, each ``(n_faces, n)``
    """

    def __init__(self, pattern: SparsityPattern, divergence, gradients: Sequence) -> None:
        self.pattern = pattern
        d = sp.csc_matrix(divergence)
        self._terms = []
        for g in gradients:
            g = sp.csr_matrix(g)
            slots, faces, weights = [], [], []
            for f in range(d.shape[1]):
                d_rows = d.indices[d.indptr[f]:d.indptr[f + 1]]
                d_vals = d.data[d.indptr[f]:d.indptr[f + 1]]
                g_cols = g.indices[g.indptr[f]:g.indptr[f + 1]]
                g_vals = g.data[g.indptr[f]:g.indptr[f + 1]]
                if d_rows.size == 0 or g_cols.size == 0:
                    continue
                rr, cc = np.meshgrid(d_rows, g_cols, indexing="ij")
                slots.append(np.stack([rr.ravel(), cc.ravel()]))
                weights.append(np.outer(d_vals, g_vals).ravel())
                faces.append(np.full(rr.size, f))
            if slots:
                rc = np.concatenate(slots, axis=1)
                self._terms.append((pattern.slots(rc[0], rc[1]),
                                    np.concatenate(faces), np.concatenate(weights)))
            else:
                self._terms.append((np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)))

    def values(self, dflux: Sequence[np.ndarray]) -> np.ndarray:
        """CSC values of the Jacobian given ``dF/dg_j`` per face (one array per
        gradient operator, each of shape ``(n_faces,)``)."""
        out = np.zeros(self.pattern.nnz)
        for (slots, faces, weights), df in zip(self._terms, dflux):
            out += np.bincount(slots, weights=weights * df[faces], minlength=self.pattern.nnz)
        return out


def fd_jacobian(fun: Callable[[np.ndarray], np.ndarray], u: np.ndarray,
                pattern: SparsityPattern, colouring: np.ndarray | None = None,
                *, step: float | None = None, central: bool = True) -> np.ndarray:
    """Finite-difference Jacobian of ``fun`` at ``u`` by column colouring.

    One perturbation (two if ``central``) per colour; each row's entry is read
    off the perturbed column that the pattern says it belongs to.

    Returns
    -------
    ndarray, shape ``(pattern.nnz,)``
        CSC values in ``pattern`` order.
    """
    u = np.asarray(u, dtype=float)
    colour = pattern.column_colouring() if colouring is None else np.asarray(colouring)
    eps = np.finfo(float).eps
    base_step = (eps ** (1 / 3) if central else eps ** 0.5) if step is None else step
    h = base_step * np.maximum(np.abs(u), 1.0)
    f0 = None if central else fun(u)
    values = np.zeros(pattern.nnz)
    col_colour = colour[pattern.cols]
    for c in range(int(colour.max()) + 1):
        mask = colour == c
        du = np.where(mask, h, 0.0)
        if central:
            diff = (fun(u + du) - fun(u - du)) / 2.0
        else:
            diff = fun(u + du) - f0
        sel = col_colour == c
        values[sel] = diff[pattern.indices[sel]] / h[pattern.cols[sel]]
    return values
