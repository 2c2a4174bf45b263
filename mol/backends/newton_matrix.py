"""``I - hg J`` at a stored Jacobian and its LU: the Newton matrix of the
implicit fixed-step methods (:mod:`.fixed_step_newton`) and the
preconditioner of CVODE's current-Jacobian path (:mod:`.cvode`).

LAPACK's band LU (``dgbtrf`` once per factorisation, ``dgbtrs`` per
solve) when the pattern is narrow (bandwidth at most a quarter of the
unknowns, as for SUNDIALS' band solver in :mod:`.sundials`), else SuperLU
(``splu``, ``MMD_AT_PLUS_A`` ordering, the fastest of its orderings
measured).  On a 3,040-unknown graded grid of bandwidths 21 and 20 one
band factorisation takes 3 ms against 10 to 15 ms for SuperLU, with
about the same solve time (``benchmarks/fixed_step_cost.py``).
``factorisation="fixed-order"`` takes :class:`.fixed_order_lu.FixedOrderLU`
instead (SuperLU with its ordering computed once for the pattern, at any
width), ``"superlu"`` SuperLU with its ordering redone per factorisation and
``"band"`` LAPACK's band LU at any width.  The Jacobian and
its factorisation are kept across steps; ``hg`` changing (BDF2 after its
Euler start) refactorises the stored Jacobian without evaluating a new one.
"""
from __future__ import annotations

import numpy as np


class NewtonMatrix:
    """``I - hg J`` at a stored Jacobian, factorised once per ``(J, hg)``.

    ``n_factor`` counts factorisations; the Jacobian evaluations are counted
    by the system wrapper around it."""

    #: The factorisations by name (``factorisation``; None: band where narrow,
    #: else superlu).
    FACTORISATIONS = ("band", "superlu", "fixed-order")

    def __init__(self, system, factorisation: str | None = None) -> None:
        pattern = system.pattern
        self.system, self.pattern, self.n = system, pattern, system.n
        lower, upper = pattern.bandwidths()
        if factorisation is None:
            factorisation = "band" if lower + upper + 1 <= max(self.n // 4, 3) else "superlu"
        if factorisation not in self.FACTORISATIONS:
            raise ValueError(f"factorisation = {factorisation!r} is invalid: allowed "
                             f"{', '.join(self.FACTORISATIONS)} or None")
        self.band = factorisation == "band"
        self.fixed = None
        if factorisation == "fixed-order":
            from .fixed_order_lu import FixedOrderLU

            self.fixed = FixedOrderLU(pattern)
        self.lower, self.upper = lower, upper
        self.jac = self.hg = self.lu = None
        self.n_factor, self.stale = 0, False
        #: contraction rate of the last modified-Newton solve (1: unknown)
        self.rate = 1.0
        if self.band:
            # LAPACK band storage with room for the fill-in of pivoting:
            # entry (i, j) sits in row lower + upper + i - j.  Fortran order,
            # factorised in place: LAPACK's wrappers copy a C-ordered array
            # at every factorisation and every solve.
            self.slot_rows = lower + upper + pattern.indices.astype(np.int64) - pattern.cols
            self.ab = np.zeros((2 * lower + upper + 1, self.n), order="F")
        self.kind = ("band LU (LAPACK dgbtrf)" if self.band else
                     self.fixed.kind if self.fixed is not None else "SuperLU (splu)")

    def new_jacobian(self, t, u) -> None:
        self.jac = np.asarray(self.system.jacobian(t, u), dtype=float)
        self.lu, self.rate, self.stale = None, 1.0, False

    def factor(self, hg: float, diagonal=None) -> None:
        """Factorise ``I - hg J`` at the stored Jacobian (``D - hg J`` with
        ``diagonal`` ``D``: a DAE's mass matrix, zeros on algebraic rows)."""
        if self.fixed is not None:
            self.fixed.factor(self.jac, hg, diagonal)
            self.lu = self.fixed
        elif self.band:
            from scipy.linalg import lapack

            ab = self.ab
            ab[:] = 0.0
            ab[self.slot_rows, self.pattern.cols] = -hg * self.jac
            ab[self.lower + self.upper] += 1.0 if diagonal is None else diagonal
            lu, piv, info = lapack.dgbtrf(ab, self.lower, self.upper, overwrite_ab=1)
            if info < 0:
                raise ValueError(f"dgbtrf: argument {-info} is invalid")
            # info > 0: an exact zero pivot; the solve then gives non-finite
            # corrections, which Newton reports as a failure.
            self.lu = (lu, piv)
        else:
            import scipy.sparse as sp
            from scipy.sparse.linalg import splu

            unit = (sp.identity(self.n, format="csc") if diagonal is None
                    else sp.diags(np.asarray(diagonal, dtype=float), format="csc"))
            matrix = unit - hg * self.pattern.to_csc(self.jac)
            self.lu = splu(matrix.tocsc(), permc_spec="MMD_AT_PLUS_A")
        self.hg = hg
        self.n_factor += 1

    def ready(self, hg: float) -> None:
        """A factorisation for ``hg`` (refactorising the stored Jacobian if
        ``hg`` changed)."""
        if self.lu is None or self.hg != hg:
            self.factor(hg)

    def solve(self, b) -> np.ndarray:
        if self.fixed is not None:
            return self.fixed.solve(b)
        if self.band:
            from scipy.linalg import lapack

            lu, piv = self.lu
            x, info = lapack.dgbtrs(lu, self.lower, self.upper, b, piv)
            return x
        return self.lu.solve(b)
