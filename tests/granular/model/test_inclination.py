"""The inclination as a function of time: a piecewise-linear ramp theta(t)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from problems.granular import ChannelParams
from problems.granular.model.channel import GranularChannel
from problems.granular.model.channel_dae import GranularChannelDAE
from problems.granular.cli import main
from problems.granular.model.column import GranularColumn
from problems.granular.model.inclination import AngleRamp
from problems.granular.app.runner import run


@pytest.mark.parametrize("build,mu_w", [(GranularChannel, None), (GranularChannelDAE, None),
                                        (GranularColumn, 0.0)])
def test_the_ramped_rhs_and_jacobian_at_t_are_those_of_the_constant_angle_theta_t(build, mu_w):
    extra = {} if mu_w is None else {"mu_w": mu_w}
    params = ChannelParams(angle_deg=26.0, ny=4, nz=12, depth=20.0, **extra)
    ramp = AngleRamp([(0.0, 26.0), (10.0, 30.0), (20.0, 22.0)])
    ramped = build(params, theta=ramp)
    rng = np.random.default_rng(3)
    u = rng.random(ramped.n) * 0.5
    for t, deg in ((0.0, 26.0), (5.0, 28.0), (10.0, 30.0), (17.5, 24.0), (50.0, 22.0)):
        assert ramp.degrees(t) == pytest.approx(deg)
        fixed = build(params.with_(angle_deg=deg))
        np.testing.assert_allclose(ramped.rhs(t, u), fixed.rhs(t, u), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ramped.jacobian(t, u), fixed.jacobian(t, u), rtol=1e-12,
                                   atol=1e-12)


def test_a_fine_staircase_converges_to_the_ramp_at_second_order():
    """Midpoint staircases of N steps approach the linear ramp 28 -> 30 deg
    over t = 0..20 as N^-2 (measured: 1.5e-3, 3.8e-4, 9.8e-5 in Vs(20))."""
    params = ChannelParams(angle_deg=28.0, ny=4, nz=20, depth=40.0)
    T = 20.0
    ramp = run(params, t_end=T, rtol=1e-9, atol=1e-13, ramp=((T, 30.0),))
    errors = []
    for n in (4, 8, 16):
        edges = np.linspace(0, T, n + 1)
        mids = 28 + 2 * (0.5 * (edges[:-1] + edges[1:])) / T
        steps = tuple((edges[k], mids[k]) for k in range(1, n))
        stair = run(params.with_(angle_deg=mids[0]), t_end=T, rtol=1e-9, atol=1e-13,
                    schedule=steps)
        errors.append(abs(stair.solution["Vs"][-1] / ramp.solution["Vs"][-1] - 1))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.8), (errors, orders)
    assert errors[-1] < 2e-4


def test_a_ramp_below_the_threshold_stops_the_flow_and_says_when_it_crossed(tmp_path):
    out = tmp_path / "down"
    assert main(["run", "--angle", "28", "--angle-ramp", "10:20", "--grid", "4x20", "--t-end",
                 "40", "--quiet", "--no-plots", "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    t_cross = 10 * (28 - math.degrees(math.atan(record["system"]["params"]["mu_s"]))) / 8
    assert record["verdict"].startswith("the flow stopped at t = ")
    assert f"theta(t) fell to the threshold at t = {t_cross:.4g}" in record["verdict"]
    assert record["system"]["angle_ramp"] == [[0.0, 28.0], [10.0, 20.0]]
    assert record["scene"]["inclination"]["ramp"] == [[10.0, 20.0]]
    for bad in (["--angle-ramp", "5:20", "--angle-step", "8:22"], ["--angle-ramp", "50:20"]):
        with pytest.raises(SystemExit) as info:
            main(["run", "--angle", "28", "--t-end", "40", "--quiet", "--out",
                  str(tmp_path / "x")] + bad)
        assert info.value.code == 2
    assert not (tmp_path / "x").exists()


def test_the_ramp_crossing_times():
    ramp = AngleRamp([(0.0, 28.0), (10.0, 20.0), (20.0, 28.0), (30.0, 20.0)])
    assert ramp.last_fall_below(24.0, 100.0) == pytest.approx(25.0)
    assert ramp.last_fall_below(24.0, 12.0) == pytest.approx(5.0)
    assert ramp.last_fall_below(19.0, 100.0) is None
    with pytest.raises(ValueError, match="increase"):
        AngleRamp([(0.0, 28.0), (0.0, 20.0)])
