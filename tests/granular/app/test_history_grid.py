"""An inclination history on the default graded grid: one grid for every
segment, the state carried across each change of angle unchanged."""
from __future__ import annotations

import numpy as np
import pytest

from problems.granular import ChannelParams
from problems.granular.app.config import RunConfig
from problems.granular.app.runner import run, run_params

RTOL = 1e-4     # the default IDA tolerance: two runs of one history agree to it


def _at(result, t):
    sol = result.solution
    j = int(np.argmin(np.abs(sol.t - t)))
    assert sol.t[j] == pytest.approx(t, abs=1e-12)
    return sol["Q"][j], sol["Vs"][j]


def test_every_segment_of_a_history_is_built_on_the_first_segments_grid():
    config = RunConfig.of(ChannelParams(angle_deg=28.0), t_end=8, schedule=((5.0, 30.0),
                                                                           (6.0, 20.0)))
    params = run_params(config)
    assert params.graded
    # the deepest flowing layer and pile of the three angles
    assert params.layer == pytest.approx(params.with_(angle_deg=30.0, layer=None).layer_depth)
    faces = [params.with_(angle_deg=a).z_faces() for a in (28.0, 30.0, 20.0)]
    for f in faces[1:]:
        np.testing.assert_array_equal(f, faces[0])


def test_a_step_up_carries_the_flow_rate_across_the_change_on_the_default_grid():
    """28 -> 30 deg at t = 5: up to the step the history is the 28 deg run on
    the history's grid; Q(5) is where the second segment starts, and after
    the step the flow accelerates from there."""
    history = run(ChannelParams(angle_deg=28.0), t_end=8, schedule=((5.0, 30.0),))
    grid_params = run_params(RunConfig.of(ChannelParams(angle_deg=28.0), t_end=8,
                                          schedule=((5.0, 30.0),)))
    before = run(grid_params, t_end=5)
    assert history.system.n == before.system.n
    q_hist, vs_hist = _at(history, 5.0)
    q_ref, vs_ref = _at(before, 5.0)
    assert q_hist == pytest.approx(q_ref, rel=RTOL)
    assert vs_hist == pytest.approx(vs_ref, rel=RTOL)
    # the steeper angle drives a faster flow than staying at 28 deg would
    stay = run(grid_params, t_end=8)
    assert history.solution["Q"][-1] > 1.2 * stay.solution["Q"][-1]


def test_a_history_without_an_actual_change_equals_the_fixed_angle_run():
    fixed = run(ChannelParams(angle_deg=28.0), t_end=8)
    same = run(ChannelParams(angle_deg=28.0), t_end=8, schedule=((5.0, 28.0),))
    assert same.system.n == fixed.system.n == 3040      # the default 28 deg grid
    for key in ("Vs", "Q"):
        assert same.solution[key][-1] == pytest.approx(fixed.solution[key][-1], rel=RTOL)


def test_a_step_below_the_threshold_on_the_default_grid_stops_the_flow():
    """The documented ``--angle 28 --angle-step 100:20`` history, shortened:
    the step to 20 deg at t = 3 runs on one grid and the flow decelerates."""
    result = run(ChannelParams(angle_deg=28.0), t_end=6, schedule=((3.0, 20.0),))
    q3, _ = _at(result, 3.0)
    assert result.solution.success
    assert result.solution["Q"][-1] < 0.5 * q3


def test_the_stop_time_after_a_step_down_does_not_depend_on_the_output_times():
    """Outputs 0.1 apart after a step below the threshold resolve when the flow
    stops; without them the first output at the creep level came up to the
    spacing of the default outputs late (several time units late in a run)."""
    params = ChannelParams(angle_deg=28.0, ny=4, nz=20)
    stops = []
    for t_end, times in ((40.0, None), (60.0, None), (40.0, (0.0, 5.0, 10.0, 40.0))):
        result = run(params, t_end=t_end, schedule=((10.0, 20.0),), times=times)
        t = result.solution.t
        after = t[(t > 10.0) & (result.solution["Vs"] <= result.system.flow_threshold)]
        assert after.size, result.verdict
        stops.append(after[0])
        assert f"the flow stopped at t = {after[0]:.4g}" in result.verdict
        assert np.all(np.diff(t[(t > 10.0) & (t <= after[0])]) <= 0.1 + 1e-9)
    assert max(stops) - min(stops) <= 0.1 + 1e-9, stops
