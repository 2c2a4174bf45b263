"""The nonlinear solve of the implicit fixed-step methods (:mod:`.fixed_step`):
``u - psi - hg f(t1, u) = 0`` for one step or stage, by Newton on the matrix
``I - hg J``.

Linear algebra
    :class:`.newton_matrix.NewtonMatrix`, the LU of ``I - hg J`` (band LU from
    LAPACK or SuperLU), shared with CVODE's current-Jacobian preconditioner.

Iteration (:func:`solve`), in three stages, each tried only if the one before fails:
    1. modified Newton on the stored factorisation;
    2. the same after a new Jacobian at the guess;
    3. full Newton (a new Jacobian and factorisation at every iteration) with
       a backtracking line search on the weighted residual norm (Armijo).  A
       regularised threshold in ``f`` makes the residual almost a kink, where
       plain Newton cycles; the line search gets past it.
    A modified-Newton stage fails when the contraction rate exceeds 0.9 or
    ``max_newton`` iterations do not converge.

Stopping rule (:class:`Tolerance`)
    Newton stops when its remaining error, the last correction extrapolated
    over the iterations left (``|du| rate / (1 - rate)``; ``|du|`` itself
    after one iteration), is below ``fraction`` (option ``newton_fraction``,
    0.1) of the step's local truncation error, estimated at the current
    iterate from the difference of corrector and predictor,
    ``LTE = C / (C - c) (I - hg J)^-1 (u - u_pred)``: ``C`` is the error constant of the
    step (``u_step - u_exact = C h^(p+1) u^(p+1)``), ``c`` that of the
    predictor.  First-order steps (backward Euler) use the explicit Euler
    predictor ``u_n + h f_n`` (``c = -1/2``); second-order steps use
    ``u_(n-1) + 2 h f_n`` (the explicit midpoint rule, ``c = -1/3``), or a
    stage at ``t_n + theta h`` the quadratic through ``u_(n-1)``, ``u_n`` and
    ``f_n`` (``c = -theta^2 (1 + theta) / 6``).  The factor ``(I - hg J)^-1``
    (Shampine's filter, as in RADAU5's error estimate) removes the stiff
    components from the difference: an explicit predictor is far off on a
    stiff component out of equilibrium (``h f`` at rest under a suddenly
    applied load) while the implicit step damps it, and unfiltered the
    estimate is then of order ``h`` (measured: BDF2 on the channel at first
    order with a 29 % error at dt = 0.1).  The norm is the weighted RMS
    norm with weights ``1/(rtol |u| + atol)`` on both sides, so rtol and atol
    only say which components count; and a correction below ``newton_tol``
    (0.01) in that norm ends Newton too, so that a step whose truncation
    error vanishes (a steady state) is not iterated into round-off.
"""
from __future__ import annotations

import math

import numpy as np

from .newton_matrix import NewtonMatrix

#: Error constants ``C`` of each step kind: ``u_step - u_exact = C h^(p+1) u^(p+1)``
#: (measured on ``u' = lambda u``: 1/2, 2/9, 1/12 and (-3g^2 + 4g - 2)/(12(2-g))
#: with the opposite sign, 0.0404 for g = 2 - sqrt 2).
TRBDF2_GAMMA = 2.0 - math.sqrt(2.0)
ERROR_CONSTANT = {
    "beuler": 0.5,
    "bdf2": 2.0 / 9.0,
    "cn": 1.0 / 12.0,
    "trbdf2": -(-3 * TRBDF2_GAMMA ** 2 + 4 * TRBDF2_GAMMA - 2) / (12 * (2 - TRBDF2_GAMMA)),
}
#: Armijo's sufficient decrease and the number of halvings of the line search.
ARMIJO, HALVINGS = 1e-4, 12
#: A contraction rate above this ends a modified-Newton stage.
MAX_RATE = 0.9
#: A solve that converged at a rate above this takes a new Jacobian at the
#: next one: the rate grows as the Jacobian ages, and so does the number of
#: iterations (measured on the channel at dt = 0.05: 2 iterations a step
#: with a fresh Jacobian, 8 four steps later), each an RHS and a
#: back-substitution, against one Jacobian and factorisation for a refresh.
REFRESH_RATE = 0.3


def wrms(x, weights) -> float:
    return float(np.sqrt(np.mean((x * weights) ** 2)))


def wmax(x, weights) -> float:
    return float(np.max(np.abs(x * weights), initial=0.0))


class Tolerance:
    """The Newton stopping threshold of one step or stage: ``fraction`` of
    the weighted norm of the filtered estimate ``factor (I - hg J)^-1 (u -
    pred)`` at the current iterate ``u``, and never below ``floor``."""

    def __init__(self, matrix: NewtonMatrix, pred, factor: float, weights, fraction: float,
                 floor: float) -> None:
        self.matrix, self.pred, self.factor, self.weights = matrix, pred, abs(factor), weights
        self.fraction, self.floor = fraction, floor
        self.last_lte = 0.0

    def lte(self, u) -> float:
        """Weighted norm of the truncation-error estimate at ``u``."""
        self.last_lte = self.factor * wrms(self.matrix.solve(u - self.pred), self.weights)
        return self.last_lte

    def threshold(self, u, fresh: bool = True) -> float:
        """The threshold at ``u``; ``fresh=False`` keeps the estimate of the
        last call (one back-substitution saved per iteration: Newton's
        corrections change ``u - pred`` by far less than its size)."""
        if fresh or not self.last_lte:
            self.lte(u)
        return max(self.fraction * self.last_lte, self.floor)


def predictor_factor(constant: float, predictor_constant: float) -> float:
    """``C / (C - c)``: the truncation error per unit of ``u - u_pred``."""
    return constant / (constant - predictor_constant)


class Result:
    """How one implicit solve ended."""

    __slots__ = ("u", "f", "ok", "rate", "iterations", "stage", "newton_error", "lte")

    def __init__(self, u, f, ok, rate, iterations, stage, newton_error=math.nan, lte=math.nan):
        self.u, self.f, self.ok, self.rate, self.iterations = u, f, ok, rate, iterations
        self.stage, self.newton_error, self.lte = stage, newton_error, lte


def solve(system, matrix: NewtonMatrix, t1, guess, psi, hg, weights, tol: Tolerance,
          max_newton: int, max_newton_full: int, fallback=None) -> tuple[Result, int]:
    """Solve ``u - psi - hg f(t1, u) = 0`` from ``guess``; returns the result
    and the number of failed stages before it (0 when the stored
    factorisation sufficed).  Full Newton starts from ``fallback`` (the last
    converged state) when given: where the solution crosses a regularised
    threshold an extrapolated guess can land on the far side of the kink,
    from which the line search stalls (measured on the channel's onset)."""
    if matrix.stale:
        matrix.new_jacobian(t1, guess)
    matrix.ready(hg)
    first = _modified(system, matrix, t1, guess, psi, hg, weights, tol, max_newton, 1)
    if first.ok:
        return first, 0
    matrix.new_jacobian(t1, guess)
    matrix.factor(hg)
    second = _modified(system, matrix, t1, guess, psi, hg, weights, tol, max_newton, 2)
    second.iterations += first.iterations
    if second.ok:
        return second, 1
    start = guess if fallback is None else fallback
    if fallback is not None:
        matrix.new_jacobian(t1, start)
        matrix.factor(hg)
    third = _full(system, matrix, t1, start, psi, hg, weights, tol, max_newton_full)
    third.iterations += second.iterations
    return third, 2


def _modified(system, matrix, t1, guess, psi, hg, weights, tol, max_newton, stage) -> Result:
    u = guess.copy()
    previous, rate = None, 0.0
    for k in range(1, max_newton + 1):
        du = matrix.solve(-(u - psi - hg * system.rhs(t1, u)))
        u += du
        norm = wrms(du, weights)
        if not math.isfinite(norm):
            return Result(u, None, False, math.inf, k, stage)
        if previous is not None and previous > 0:
            rate = norm / previous
            if rate > MAX_RATE:
                matrix.rate = 1.0
                return Result(u, None, False, rate, k, stage)
        # the correction extrapolated over the remaining iterations of a
        # linearly converging sequence; at the first iteration with the rate
        # of the last solve on this matrix (CVODE's practice), itself taken
        # no smaller than 0.3 of it so that one lucky solve does not carry
        crate = rate if previous is not None else matrix.rate
        remaining = norm * min(1.0, crate / (1 - crate)) if crate < 1 else norm
        if remaining <= tol.threshold(u, fresh=k == 1):
            if previous is not None:
                matrix.rate = max(0.3 * matrix.rate, rate)
                matrix.stale = rate > REFRESH_RATE
            return Result(u, (u - psi) / hg, True, rate, k, stage, remaining, tol.last_lte)
        previous = norm
    matrix.rate = 1.0
    return Result(u, None, False, rate, max_newton, stage)


def _full(system, matrix, t1, guess, psi, hg, weights, tol, max_newton) -> Result:
    u = guess.copy()
    residual = u - psi - hg * system.rhs(t1, u)
    r_norm, rate, previous = wrms(residual, weights), 0.0, None
    for k in range(1, max_newton + 1):
        if k > 1:       # the first iteration has the Jacobian at the guess already
            matrix.new_jacobian(t1, u)
            matrix.factor(hg)
        du = matrix.solve(-residual)
        # the largest weighted correction: where full Newton is needed a few
        # cells cross the threshold, and an RMS norm would average them away
        # (left unconverged, the next step has to cross that kink again:
        # measured on the channel's start from rest)
        norm = wmax(du, weights)
        if not math.isfinite(norm):
            return Result(u, None, False, math.inf, k, 3)
        if previous:
            rate = norm / previous
        # full Newton converges quadratically near the root: the next
        # correction is far below this one, which bounds the error left
        if norm <= tol.threshold(u + du):
            u = u + du
            return Result(u, (u - psi) / hg, True, rate, k, 3, norm, tol.last_lte)
        previous = norm
        lam = 1.0
        for _ in range(HALVINGS):
            trial = u + lam * du
            trial_residual = trial - psi - hg * system.rhs(t1, trial)
            trial_norm = wrms(trial_residual, weights)
            if trial_norm <= (1.0 - ARMIJO * lam) * r_norm:
                break
            lam *= 0.5
        u, residual, r_norm = trial, trial_residual, trial_norm
    return Result(u, None, False, rate, max_newton, 3)
