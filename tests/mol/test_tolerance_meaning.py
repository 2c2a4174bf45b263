"""What rtol means across the adaptive backends: on two linear problems with
exact semi-discrete solutions (problems.verification.tolerance) the global
error per unit rtol of every backend lies within a factor 3 of the common
centre (the geometric mean over the backends), and what rtol meant is in
``Solution.info["tolerance_meaning"]``."""
from __future__ import annotations

import math

import numpy as np
import petsc4py  # noqa: F401  (a missing petsc4py is a failure, not a skip)
import pytest

import mol
from problems.verification.tolerance import METHODS, PROBLEMS, Decay, error_per_rtol

RTOLS = (1e-4, 1e-6)
#: (problem, method) pairs allowed to be more accurate than the centre by
#: more than 3: none (ARKIMEX's factor 0.2 brought it inside, where its
#: former 0.1 left it 4.4 times more accurate on the stiff decay).
MORE_ACCURATE_THAN_ASKED = {}


@pytest.fixture(scope="module")
def means():
    """``{(problem, method): geometric mean of error / rtol over RTOLS}``."""
    out = {}
    for problem in PROBLEMS:
        for label in METHODS:
            runs = [error_per_rtol(problem, label, r)[0] for r in RTOLS]
            out[problem, label] = math.exp(np.mean(np.log(runs)))
    return out


@pytest.mark.parametrize("problem", list(PROBLEMS))
def test_error_per_unit_rtol_is_within_a_factor_3_of_the_centre(means, problem):
    mine = {label: means[problem, label] for label in METHODS}
    centre = math.exp(np.mean(np.log(list(mine.values()))))
    for label, value in mine.items():
        assert value <= 3 * centre, (label, value, centre)        # never looser than asked
        below = MORE_ACCURATE_THAN_ASKED.get((problem, label), 3.0)
        assert value >= centre / below, (label, value, centre)


def test_without_its_map_petsc_bdf_loses_proportionality():
    """What the BDF 2 map corrects: with the tolerances as given, PETSc's
    BDF error per unit rtol grows from rtol 1e-4 to 1e-6 (as rtol^-1/3)."""
    times = np.linspace(0, 2, 9)
    per = []
    for rtol in RTOLS:
        sol = mol.solve(Decay(), times, method="petsc", rtol=rtol, atol=1e-6 * rtol,
                        tolerance_map="none")
        per.append(np.abs(sol["u"] - Decay().exact(times)).max() / rtol)
    assert per[1] > 3 * per[0] and per[1] > 5


@pytest.mark.parametrize("method, options, says", [
    ("cvode", {}, "local error per step, weighted RMS norm"),
    ("ida", {}, "(SUNDIALS)"),
    ("scipy-radau", {}, "given rtol x 20"),
    ("petsc", {}, "TS given rtol x 0.05 and atol x 0.05"),
    ("beuler", {"dt": 0.1}, "Newton tolerance only"),
    ("rk4", {"dt": 1e-4}, "unused"),
])
def test_the_solution_says_what_rtol_meant(method, options, says):
    sol = mol.solve(Decay(k=(1.0,)), [0, 0.5], method=method, rtol=1e-3, atol=1e-9, **options)
    assert says in sol.info["tolerance_meaning"]
