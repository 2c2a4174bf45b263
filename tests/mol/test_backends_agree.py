"""CVODE and scipy's stiff solvers agree on the channel within their tolerances."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import GranularChannel

from tests.conftest import AGREE_TIMES, coarse

TIMES = AGREE_TIMES
RTOL = 1e-6




@pytest.mark.parametrize("angle", [26.1, 31.2])
@pytest.mark.parametrize("method", ["cvode", "scipy-bdf", "scipy-radau"])
def test_backend_matches_tight_reference(references, angle, method):
    sol = mol.solve(GranularChannel(coarse(angle)), TIMES, method=method, rtol=RTOL, atol=1e-10)
    assert sol.success, sol.message
    ref = references[angle]
    for key in ("Vs", "Q"):
        rel = np.abs(sol[key][1:] - ref[key][1:]) / np.abs(ref[key][1:])
        # global error of a tolerance-controlled run: a modest multiple of rtol
        assert rel.max() < 100 * RTOL, (key, rel.max())


def test_cvode_and_scipy_bdf_agree_with_each_other():
    for angle in (26.1, 31.2):
        a = mol.solve(GranularChannel(coarse(angle)), TIMES, method="cvode", rtol=RTOL, atol=1e-10)
        b = mol.solve(GranularChannel(coarse(angle)), TIMES, method="scipy-bdf", rtol=RTOL, atol=1e-10)
        for key in ("Vs", "Q"):
            rel = np.abs(a[key][1:] - b[key][1:]) / np.abs(b[key][1:])
            assert rel.max() < 100 * RTOL, (angle, key, rel.max())


def test_lsoda_with_banded_jacobian_runs_the_channel():
    p = coarse(28.0)
    ref = mol.solve(GranularChannel(p), TIMES[:5], rtol=1e-10, atol=1e-14)
    sol = mol.solve(GranularChannel(p), TIMES[:5], method="scipy-lsoda", rtol=RTOL, atol=1e-10)
    assert sol.success, sol.message
    rel = np.abs(sol["Vs"][1:] - ref["Vs"][1:]) / ref["Vs"][1:]
    assert rel.max() < 100 * RTOL


@pytest.mark.parametrize("method", ["cvode", "ida"])
def test_sundials_step_count_does_not_depend_on_the_output_times(method):
    """Outputs come from interpolation, so the internal steps are the same for
    2 and for 60 output times; SUNDIALS' repeat of an already-taken step after
    an interpolated return is not counted as a step."""
    ch = GranularChannel(coarse(28.0))
    dense = mol.solve(ch, np.linspace(0, 10, 60), method=method, rtol=1e-6, atol=1e-10)
    sparse = mol.solve(GranularChannel(coarse(28.0)), [0, 10], method=method, rtol=1e-6,
                       atol=1e-10)
    assert dense.success and sparse.success
    assert dense.stats.n_steps == sparse.stats.n_steps
    assert dense["Vs"][-1] == pytest.approx(sparse["Vs"][-1], rel=1e-12)
