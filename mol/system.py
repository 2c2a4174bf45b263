"""The semi-discrete system interface that every integrator backend consumes.

A system knows its unknowns, its right-hand side, its Jacobian values in a fixed
pattern and how to turn a state into observables.  It knows nothing of
integrators; integrators know nothing of the physics behind it.

Contract a system must meet
---------------------------
1. ``n`` (int) unknowns; ``pattern`` is a :class:`~mol.sparsity.SparsityPattern`
   of shape ``(n, n)`` derived from the stencil.
2. ``rhs(t, u)`` returns ``du/dt`` as a new float array of shape ``(n,)``; it
   never modifies ``u``.
3. ``jacobian(t, u)`` returns ``d rhs / du`` as CSC values aligned with
   ``pattern.indices`` (shape ``(pattern.nnz,)``); entries outside the pattern
   are structurally zero.
4. ``initial_state()`` returns the state at the initial time, shape ``(n,)``.
5. ``observables(t, u)`` returns a dict of named float scalars or arrays, the
   same keys and shapes for every state; ``observable_names`` lists them.
6. ``describe()`` returns a JSON-serialisable dict of everything that defines
   the system (parameters, grid, regularisation) for provenance records.
7. ``algebraic_mask`` is ``None`` for an ODE system, or a boolean array of shape
   ``(n,)`` marking algebraic components of a DAE (used by the IDA backend).
"""
from __future__ import annotations

import numpy as np

from .sparsity import SparsityPattern


class SemiDiscreteSystem:
    """Base class of semi-discrete systems ``du/dt = f(t, u)``; see the module
    docstring for the contract.  Subclasses set ``n`` and ``pattern`` and
    implement ``rhs`` and ``jacobian``."""

    n: int
    pattern: SparsityPattern
    algebraic_mask: np.ndarray | None = None
    observable_names: tuple[str, ...] = ()

    def rhs(self, t: float, u: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n)

    def observables(self, t: float, u: np.ndarray) -> dict:
        return {}

    def describe(self) -> dict:
        return {"n": self.n, "nnz": self.pattern.nnz}
