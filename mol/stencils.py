"""Finite-difference weights on arbitrary (non-uniform) points.

Graded grids need the weights of interpolation and differentiation at points
that are not equally spaced; these are the Lagrange-polynomial weights,
vectorised over many stencils at once.
"""
from __future__ import annotations

import numpy as np


def lagrange_weights(nodes, x, derivative: int = 0) -> np.ndarray:
    """Weights ``w`` such that ``sum_j w[..., j] f(nodes[..., j])`` is the value
    (``derivative=0``) or the first derivative (``derivative=1``) at ``x`` of the
    polynomial through the ``m`` nodes.

    Parameters
    ----------
    nodes : array_like, shape ``(..., m)``
        Distinct node coordinates of each stencil.
    x : array_like, broadcastable to ``nodes.shape[:-1]``
        Where to evaluate.

    Returns
    -------
    ndarray, shape ``(..., m)``
    """
    nodes = np.asarray(nodes, dtype=float)
    x = np.broadcast_to(np.asarray(x, dtype=float), nodes.shape[:-1])
    m = nodes.shape[-1]
    out = np.empty(nodes.shape)
    for j in range(m):
        others = [l for l in range(m) if l != j]
        denom = np.prod([nodes[..., j] - nodes[..., l] for l in others], axis=0)
        if derivative == 0:
            num = np.prod([x - nodes[..., l] for l in others], axis=0)
        elif derivative == 1:
            num = np.zeros(x.shape)
            for skip in others:
                num = num + np.prod([x - nodes[..., l] for l in others if l != skip]
                                    + [np.ones(x.shape)], axis=0)
        else:
            raise ValueError("derivative must be 0 or 1")
        out[..., j] = num / denom
    return out
