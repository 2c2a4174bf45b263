"""One scenario on every method of ``mol.METHODS``: the channel from rest at
28 deg on a small grid (4 x 10 cells, H = 10 d, delta = eps = 1e-2 so that
the explicit methods' stability limit, about 1.2e-3 for euler, allows a few
thousand steps) to t = 1 sqrt(d/g).

Accuracy is checked against an independent reference, never against the
method itself: a tight IDA run (rtol 1e-11), and for IDA a tight scipy Radau
run (rtol 1e-11).  The two references differ by 6.9e-11 in Vs and Q
(measured), far below every error asserted here.

* adaptive methods: the global error of a tolerance-controlled run is a modest
  multiple of rtol, and falls when rtol is tightened (tolerance
  proportionality);
* fixed-step methods: the error falls with the step at the method's order,
  and the step and RHS counts are those the method's definition implies."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel

PARAMS = ChannelParams(28.0, ny=4, nz=10, depth=10.0, delta=1e-2, eps=1e-2)
TIMES = [0.0, 0.25, 0.5, 0.75, 1.0]
T_END = TIMES[-1]
#: Step sizes of the fixed-step methods (sqrt(d/g)): the explicit ones below
#: their stability limit (euler 1.2e-3, rk4 1.7e-3), the implicit ones at 200
#: steps (each dividing the output interval).  rk4 at 1.25e-3: its error (1.5e-8) stays above the
#: references' 1e-10 when the step is halved.
DT = {"euler": 2e-4, "rk4": 1.25e-3, "beuler": 5e-3, "bdf2": 5e-3, "cn": 5e-3, "trbdf2": 5e-3}
#: The declared order of each fixed-step method.
ORDER = {"euler": 1, "rk4": 4, "beuler": 1, "bdf2": 2, "cn": 2, "trbdf2": 2}
#: RHS evaluations per step of the explicit methods (plus one at the start).
EXPLICIT_STAGES = {"euler": 1, "rk4": 4}
#: Efficiency guards of the methods whose counts depend on their own control
#: (adaptive) or Newton iterations (implicit fixed-step): measured (steps, RHS
#: evaluations) at rtol 1e-6, atol 1e-10 (adaptive, with mol's defaults: the
#: libraries' own, CVODE up to order 5, PETSc BDF of order 2 and Radau with
#: their rtol scaled to mean what it means to IDA) or at DT (implicit); each
#: budget is twice the measured value, so a regression by a factor 2 fails.
MEASURED = {"cvode": (228, 296), "ida": (246, 317), "scipy-bdf": (145, 320),
            "scipy-radau": (41, 322), "scipy-lsoda": (220, 425), "petsc": (3074, 9231),
            "beuler": (200, 369), "bdf2": (200, 270), "cn": (200, 329), "trbdf2": (200, 676)}
#: The adaptive runs' largest error in Vs and Q, in units of rtol: measured at
#: most 4.3 (cvode) at rtol 1e-6; the bound is 20 (the global error of a
#: tolerance-controlled run is a modest multiple of rtol, with a margin of 4.6).
ADAPTIVE_ERROR_PER_RTOL = 20.0
#: A 100 x tighter rtol must cut the error by at least this factor (error ~
#: rtol^a with a >= 1/2; measured 17 (ida) to 85 (petsc)).
PROPORTIONALITY = 10.0
#: The fitted order of a fixed-step method within this of its declared order
#: (measured 0.99 .. 1.00 for first order, 1.95 .. 1.96 for second order).
#: rk4's error is set by the stiff modes near its stability limit and falls
#: faster than dt^4 there (measured order 6.8 from 1.2e-3 to 6e-4, 5.3 from 1e-3 to 5e-4): for it
#: only the lower bound holds.
ORDER_SLACK = 0.25
AT_LEAST = {"rk4"}


REFERENCE = {"ida": "scipy-radau"}            # the reference of each method: IDA, else this


class _References(dict):
    """Tight runs, made when first asked for."""

    def __missing__(self, method):
        sol = mol.solve(GranularChannel(PARAMS), TIMES, method=method, rtol=1e-11, atol=1e-14)
        assert sol.success, sol.message
        self[method] = sol
        return sol


@pytest.fixture(scope="module")
def references():
    return _References()


def _error(sol, references, method) -> float:
    """Largest relative difference in Vs and Q from the reference of another
    backend, over the output times after the start."""
    ref = references[REFERENCE.get(method, "ida")]
    return max(float(np.max(np.abs(sol[k][1:] / ref[k][1:] - 1))) for k in ("Vs", "Q"))


def _solve(method, **options):
    sol = mol.solve(GranularChannel(PARAMS), TIMES, method=method, **options)
    assert sol.success, sol.message
    return sol


def test_every_method_is_covered():
    adaptive = set(mol.METHODS) - set(mol.FIXED_STEP_METHODS)
    assert set(ORDER) == set(mol.FIXED_STEP_METHODS)
    assert adaptive | set(EXPLICIT_STAGES) | set(ORDER) == set(mol.METHODS)
    assert adaptive <= set(MEASURED)


def test_the_references_agree(references):
    assert _error(references["scipy-radau"], references, "scipy-radau") < 1e-9
    assert all(REFERENCE.get(m, "ida") != m for m in mol.METHODS)   # none judged by itself


@pytest.mark.parametrize("method", [m for m in mol.METHODS if m not in mol.FIXED_STEP_METHODS])
def test_adaptive_method_error_is_a_multiple_of_rtol_and_falls_with_it(method, references):
    errors = []
    for rtol in (1e-6, 1e-8):
        sol = _solve(method, rtol=rtol, atol=rtol * 1e-4)
        errors.append(_error(sol, references, method))
        if rtol == 1e-6:
            steps, rhs = MEASURED[method]
            assert 0 < sol.stats.n_steps <= 2 * steps, f"{method}: {sol.stats.n_steps} steps"
            assert sol.stats.n_steps <= sol.stats.n_rhs <= 2 * rhs, f"{method}: {sol.stats.n_rhs}"
    assert errors[0] <= ADAPTIVE_ERROR_PER_RTOL * 1e-6, f"{method}: {errors[0]:.2e} at rtol 1e-6"
    assert errors[1] <= errors[0] / PROPORTIONALITY, f"{method}: {errors}"


@pytest.mark.parametrize("method", list(mol.FIXED_STEP_METHODS))
def test_fixed_step_method_converges_at_its_order(method, references):
    dt = DT[method]
    errors = []
    for h in (dt, dt / 2):
        sol = _solve(method, dt=h)
        steps = round(T_END / h)
        assert sol.stats.n_steps == steps
        if method in EXPLICIT_STAGES:
            assert sol.stats.n_rhs == EXPLICIT_STAGES[method] * steps + 1
        elif h == dt:
            assert steps <= sol.stats.n_rhs <= 2 * MEASURED[method][1], sol.stats.n_rhs
        errors.append(_error(sol, references, method))
    order = float(np.log2(errors[0] / errors[1]))
    assert order >= ORDER[method] - ORDER_SLACK, f"{method}: order {order:.2f}, {errors}"
    if method not in AT_LEAST:
        assert order <= ORDER[method] + ORDER_SLACK, f"{method}: order {order:.2f}, {errors}"
