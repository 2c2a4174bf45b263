"""One scenario on every method of ``mol.METHODS``: the channel from rest at
28 deg on a small grid (4 x 10 cells, H = 10 d, delta = eps = 1e-2 so that
the explicit methods' stability limit, about 1.2e-3 for euler, allows a few
thousand steps) to t = 1 sqrt(d/g).

Each method must stay within its budget of steps and RHS evaluations (twice
what was measured, so a backend that regresses by a factor 2 fails) and
agree on Vs and Q at every output time with a tight CVODE reference, within
the tolerance of its class: the adaptive ones at rtol 1e-6, the fixed-step
ones at their step (first order, second order and up)."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel

PARAMS = ChannelParams(28.0, ny=4, nz=10, depth=10.0, delta=1e-2, eps=1e-2)
TIMES = [0.0, 0.25, 0.5, 0.75, 1.0]
#: Step sizes of the fixed-step methods (sqrt(d/g)): the explicit ones below
#: their stability limit (euler 1.2e-3, rk4 1.7e-3), the implicit ones at 200 steps.
DT = {"euler": 2e-4, "rk4": 5e-4, "beuler": 5e-3, "bdf2": 5e-3, "cn": 5e-3, "trbdf2": 5e-3}
#: Measured (steps, RHS evaluations) at rtol 1e-6, atol 1e-10 with mol's
#: defaults (the libraries': CVODE up to order 5, PETSc BDF of order 2, its
#: rtol scaled so that it means what it means to IDA, and so Radau's);
#: each budget is twice these.
MEASURED = {"cvode": (228, 296), "ida": (246, 317), "scipy-bdf": (145, 320),
            "scipy-radau": (41, 322), "scipy-lsoda": (220, 425), "petsc": (3074, 9231),
            "euler": (5000, 5001), "rk4": (2000, 8001), "beuler": (200, 601),
            "bdf2": (200, 517), "cn": (200, 970), "trbdf2": (200, 1685)}
#: Largest relative difference from the reference in Vs and Q over the
#: output times (measured: adaptive <= 1.1e-5 (petsc), first order 7.2e-3
#: (beuler) and 2.9e-4 (euler), second order and up <= 5.8e-4 (trbdf2)),
#: each bound about twice the worst of its class.
TOLERANCE = {"adaptive": 3e-5, "first order": 1.5e-2, "second order": 1.5e-3}
ORDER = {"euler": "first order", "beuler": "first order"}


@pytest.fixture(scope="module")
def reference():
    sol = mol.solve(GranularChannel(PARAMS), TIMES, method="cvode", rtol=1e-11, atol=1e-14)
    assert sol.success, sol.message
    return sol


def test_the_budgets_cover_every_method():
    assert set(MEASURED) == set(mol.METHODS)


@pytest.mark.parametrize("method", list(mol.METHODS))
def test_every_method_keeps_its_budget_and_agrees_on_vs_and_q(method, reference):
    options = {"dt": DT[method]} if method in mol.FIXED_STEP_METHODS else {}
    sol = mol.solve(GranularChannel(PARAMS), TIMES, method=method, rtol=1e-6, atol=1e-10,
                    **options)
    assert sol.success, sol.message
    steps, rhs = MEASURED[method]
    assert sol.stats.n_steps <= 2 * steps, f"{method}: {sol.stats.n_steps} steps"
    assert sol.stats.n_rhs <= 2 * rhs, f"{method}: {sol.stats.n_rhs} RHS evaluations"
    kind = ("adaptive" if method not in mol.FIXED_STEP_METHODS
            else ORDER.get(method, "second order"))
    for key in ("Vs", "Q"):
        error = np.max(np.abs(sol[key][1:] / reference[key][1:] - 1))
        assert error <= TOLERANCE[kind], f"{method}: {key} off by {error:.2e} ({kind})"
