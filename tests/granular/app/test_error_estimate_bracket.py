"""The error estimate's bracket (``run --error-estimate``) applied to the
measured runs of the error model: on every grid and rtol ``--target-error``
can choose it holds the true error against the converged solution."""
from __future__ import annotations

import numpy as np
import pytest

from problems.granular.app import error_model

#: The angles whose estimate runs are stored (data/error_estimate.json).
ANGLES = (26.1, 28.0, 29.5, 31.2)


@pytest.mark.parametrize("angle", ANGLES)
def test_the_bracket_holds_the_true_error_on_every_grid_the_target_can_choose(angle):
    entries = error_model.measured_brackets(angle)
    # every grid and rtol of the model has its estimate
    assert len(entries) == len(error_model.FACTORS) * len(error_model.RTOLS)
    for e in entries:
        for k in error_model.KEYS:
            b = e[k]
            # the true error is known to within the converged solution's uncertainty
            assert b["low"] <= b["true_high"] and b["true_low"] <= b["high"], (e["refine"],
                                                                             e["rtol"], k, b)
            assert b["low"] <= b["central"] <= b["high"]


def test_the_bracket_holds_where_richardson_at_order_2_is_five_times_high():
    """At 28 deg on the default grid refined by 1.4 (what --target-error 1e-3
    takes) |d|/3 is 1.8e-3 in Q against a true error of 3.6e-4."""
    e = next(e for e in error_model.measured_brackets(28.0)
             if e["refine"] == 1.4 and e["rtol"] == 1e-4)["Q"]
    assert e["space"][1] / 3 > 4 * e["true"]
    assert e["low"] <= e["true"] <= e["high"]


def test_grids_that_do_not_converge_monotonically_widen_the_high_end():
    t = np.array([0.0, 1.0, 2.0])
    fine = {"Vs": np.ones(3), "Q": np.ones(3)}
    coarse = {"Vs": np.full(3, 1.01), "Q": np.full(3, 1.01)}
    # Vs: the coarser pair differs more (monotone); Q: it swings back
    coarser = {"Vs": np.full(3, 1.03), "Q": np.full(3, 1.005)}
    est = error_model.estimate(fine, coarse, None, t, coarser=coarser)
    assert est["Vs"]["monotone"] is True and est["Q"]["monotone"] is False
    assert est["Vs"]["max_from_t1"]["high"] == pytest.approx(0.01)
    assert est["Q"]["max_from_t1"]["high"] == pytest.approx(0.015)
    assert est["Vs"]["max_from_t1"]["low"] == pytest.approx(0.01 / error_model.SPACE_LOW)
    assert np.isnan(est["Vs"]["total"][0])


def test_a_prediction_is_placed_against_the_bracket():
    m = {"Vs": {"low": 1e-4, "high": 1e-3}, "Q": {"low": 2e-4, "high": 5e-3}}
    assert error_model.within({"Vs": 5e-4, "Q": 1e-4}, m) == {"Vs": "within", "Q": "below"}
    assert error_model.within({"Vs": 2e-3, "Q": 1e-3}, m) == {"Vs": "above", "Q": "within"}
