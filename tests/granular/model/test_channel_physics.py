"""Known answers of docs/model.md for the channel model: budget, symmetry, threshold,
the accelerating layer above mu_2, and the scene choices (depth, regularisation)."""
from __future__ import annotations

import math

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.runner import KEY_TIMES, run

from tests.conftest import coarse


@pytest.mark.parametrize("grid", [dict(ny=6, nz=20), dict()], ids=["uniform", "graded"])
def test_momentum_budget_holds_to_round_off(grid):
    """phi * sum(dV/dt) dA = phi sin(theta) A + wall force + bottom force."""
    for full in (False, True):
        p = ChannelParams(29.0, depth=15, full_channel=full, **grid)
        system = GranularChannel(p)
        g = system.grid
        rng = np.random.default_rng(11)
        Z = np.repeat(g.z_centres, g.ny)
        u = np.clip(1 - Z / 8, 0, None) * rng.uniform(0.5, 1.5, system.n)
        lhs = p.phi * system.rhs(0, u) @ g.cell_areas()
        forces = system.boundary_forces(u)
        area = g.cell_areas().sum()
        rhs = p.phi * math.sin(p.theta) * area + forces["wall"] + forces["bottom"]
        assert abs(lhs - rhs) <= 1e-12 * (abs(p.phi * math.sin(p.theta) * area))
        assert forces["wall"] < 0 and forces["bottom"] <= 0    # both resist the flow


#: Output times of the budget run: every 0.05 from t = 0.5 (the wall friction
#: jumps from 0 to mu_w P as the pile starts at t = 0+, which no quadrature
#: of the outputs resolves) to t = 3.
BUDGET_TIMES = np.linspace(0.5, 3.0, 51)
#: The budget's mismatch relative to the momentum gained: Simpson's rule on
#: the outputs (error ~dt^4: measured 1.6e-8 at dt = 0.05, 1.1e-7 at 0.1) and
#: the run's own error (rtol 1e-10); the bound is 1e-6, 60 x the measured value.
BUDGET_TOLERANCE = 1e-6


def _momentum_budget(params, model_params=None):
    """``(gained, impulse)`` over :data:`BUDGET_TIMES` of a run of the model
    built from ``model_params`` (default ``params``): the change of the total
    momentum ``phi * integral V dA`` and the time integral of gravity plus the
    wall friction and the bottom stress, each recomputed from the run's
    outputs with the laws of the model and the constants of ``params``:

    * wall (y = W/2, outward normal +y): ``-mu_w P V_w / sqrt(V_w^2 + eps^2)``
      on every wall face, ``V_w`` the observable ``V_wall``;
    * bottom (z = H, no slip): ``tau_xz = mu(I) P (dV/dz) / |gdot|`` with
      ``|gdot| = sqrt((dV/dz)^2 + delta^2)`` (``dV/dy = 0`` along ``V = 0``) and
      ``dV/dz`` that of the quadratic through ``V = 0`` at ``H`` and the two
      cells above it."""
    from scipy.integrate import simpson

    system = GranularChannel(model_params or params)
    g, p = system.grid, params
    times = np.concatenate([[0.0], BUDGET_TIMES])
    sol = mol.solve(system, times, rtol=1e-10, atol=1e-14, keep_fields=True)
    assert sol.success, sol.message
    fields, vw = sol.fields[1:], sol["V_wall"][1:]
    momentum = p.phi * fields @ g.cell_areas()

    pcos = p.phi * math.cos(p.theta)
    gravity = p.phi * math.sin(p.theta) * g.cell_areas().sum()
    wall = -(p.mu_w * pcos * g.z_centres * vw / np.sqrt(vw ** 2 + p.eps ** 2)) @ g.z_widths

    V = fields.reshape(len(fields), g.nz, g.ny)
    s1, s2 = g.z_hi - g.z_centres[-1], g.z_hi - g.z_centres[-2]   # heights above the bottom
    # V = a s + b s^2 through (s1, V1) and (s2, V2); dV/dz = -dV/ds = -a at s = 0
    a = (V[:, -1] * s2 ** 2 - V[:, -2] * s1 ** 2) / (s1 * s2 ** 2 - s2 * s1 ** 2)
    gz, P = -a, pcos * p.H
    gr = np.sqrt(gz ** 2 + p.delta ** 2)
    mu = p.mu_s + (p.mu_2 - p.mu_s) / (p.I0 * math.sqrt(P) / gr + 1)
    bottom = (mu * P * gz / gr) @ g.y_widths

    impulse = simpson(gravity + wall + bottom, x=BUDGET_TIMES)
    # both boundaries carry a large share: the budget tests each of them
    assert np.all(wall < -0.2 * gravity) and np.all(bottom < -0.2 * gravity)
    return momentum[-1] - momentum[0], impulse


BUDGET_PARAMS = ChannelParams(29.0, depth=15, ny=6, nz=20)


def test_momentum_gained_in_a_run_equals_gravity_minus_wall_and_bottom_friction():
    """Known answer 3 integrated over a run: the momentum the pile gains from
    t = 0.5 to 3 equals the impulse of gravity, Coulomb wall friction and the
    bottom stress, all computed from the run's outputs."""
    gained, impulse = _momentum_budget(BUDGET_PARAMS)
    assert gained > 0
    assert abs(gained - impulse) <= BUDGET_TOLERANCE * gained, (gained, impulse)


def test_the_momentum_budget_detects_a_wall_friction_off_by_a_tenth_of_a_percent():
    """A model whose wall friction coefficient is 0.1 % low fails the same
    budget (the check can fail)."""
    p = BUDGET_PARAMS
    gained, impulse = _momentum_budget(p, p.with_(mu_w=0.999 * p.mu_w))
    assert abs(gained - impulse) > 100 * BUDGET_TOLERANCE * gained, (gained, impulse)


def test_full_channel_rhs_is_the_mirrored_half_channel_rhs():
    half = GranularChannel(ChannelParams(28.0, ny=5, nz=12, depth=10))
    full = GranularChannel(ChannelParams(28.0, ny=5, nz=12, depth=10, full_channel=True))
    u = np.random.default_rng(5).uniform(0, 1, half.n).reshape(12, 5)
    mirrored = np.concatenate([u[:, ::-1], u], axis=1).ravel()
    f_half = half.rhs(0, u.ravel()).reshape(12, 5)
    f_full = full.rhs(0, mirrored).reshape(12, 10)
    np.testing.assert_allclose(f_full[:, 5:], f_half, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(f_full[:, :5], f_half[:, ::-1], rtol=1e-12, atol=1e-12)


def test_full_channel_run_equals_half_channel_run():
    times = [0, 1, 3, 6]
    out = {}
    for full in (False, True):
        p = coarse(28.0, full_channel=full)
        out[full] = mol.solve(GranularChannel(p), times, rtol=1e-8, atol=1e-12)
        assert out[full].success
    for key in ("Vs", "Q", "V_wall", "V_centre"):
        np.testing.assert_allclose(out[True][key], out[False][key], rtol=1e-5, atol=1e-9)


def test_no_flow_below_the_threshold():
    p = coarse(20.0)
    assert p.below_threshold
    res = run(p, t_end=50.0)
    assert res.solution.success
    vmax = np.abs(res.solution.observables["V_wall"]).max()
    assert vmax < res.system.flow_threshold      # creep only, set by delta and eps
    assert np.all(res.solution["h"] == 0)
    assert "no flow develops" in res.verdict


def test_above_mu2_the_layer_keeps_accelerating_without_breakdown():
    p = coarse(34.0)
    assert not p.has_steady_state
    res = run(p, t_end=60.0)
    sol = res.solution
    assert sol.success, sol.message
    dvs = np.diff(sol["Vs"][sol.t >= 20])
    assert np.all(dvs > 0)                          # still accelerating at the end
    assert "no steady state exists" in res.verdict


def test_doubling_the_depth_changes_no_observable():
    """The choice of H: observables change by < 0.2 % when H is doubled."""
    angle = 31.2
    p = coarse(angle)
    times = [0] + [t for t in KEY_TIMES if t <= 100]
    a = mol.solve(GranularChannel(p), times)
    b = mol.solve(GranularChannel(p.with_(depth=2 * p.H, nz=2 * p.cells_z)), times)
    assert a.success and b.success
    for key in ("Vs", "Q", "h"):
        rel = np.abs(a[key][1:] - b[key][1:]) / np.abs(b[key][1:])
        assert rel.max() < 2e-3, (key, rel.max())


def test_regularisation_defaults_are_converged():
    """Dividing delta and eps by 10 changes Vs, Q and h by < 0.2 % at every
    key time from t = 0.5 on (coarse grid, where the creep pollution is the same)."""
    p = coarse(28.0)
    times = [0] + [t for t in KEY_TIMES if t <= 60]
    a = mol.solve(GranularChannel(p), times, rtol=1e-7, atol=1e-12)
    b = mol.solve(GranularChannel(p.with_(delta=p.delta / 10, eps=p.eps / 10)), times,
                  rtol=1e-7, atol=1e-12)
    assert a.success and b.success
    for key in ("Vs", "Q", "h"):
        rel = np.abs(a[key][1:] - b[key][1:]) / np.abs(b[key][1:])
        assert rel.max() < 2e-3, (key, rel.max())


def test_regularisation_too_large_is_detected_by_the_same_check():
    """The check can fail: delta = eps = 1e-4 is visibly off at early times."""
    p = coarse(28.0, delta=1e-4, eps=1e-4)
    times = [0, 0.5, 1, 2]
    a = mol.solve(GranularChannel(p), times, rtol=1e-7, atol=1e-12)
    b = mol.solve(GranularChannel(p.with_(delta=1e-5, eps=1e-5)), times, rtol=1e-7, atol=1e-12)
    rel = np.abs(a["h"][1:] - b["h"][1:]) / b["h"][1:]
    assert rel.max() > 2e-3


def test_steady_force_balance_width_averaged():
    """known answer 6: in a steady state <tau_xz>/P = tan(theta) - mu_w z / W
    wherever the walls slide (friction fully mobilised above that depth)."""
    p = coarse(27.03)
    system = GranularChannel(p)
    sol = mol.solve(system, [0, 300, 400], rtol=1e-8, atol=1e-12, keep_fields=True)
    assert sol.success
    u = sol.fields[-1]
    assert np.max(np.abs(system.rhs(0, u))) < 1e-4          # steady
    z, tau = system.width_averaged_shear(u)
    w = system.wall_velocity(u)
    # faces above which every wall row slides (|V_w| >> eps)
    sliding_rows = np.abs(w) > 1e3 * p.eps
    depth_rows = np.argmin(sliding_rows)                     # first stuck row
    assert depth_rows > 3
    sel = slice(0, depth_rows - 1)
    predicted = math.tan(p.theta) - p.mu_w * z[sel] / p.width
    P = p.phi * math.cos(p.theta) * z[sel]
    np.testing.assert_allclose(-tau[sel] / P, predicted, atol=1e-4)   # tau_xz < 0: V falls with z
    # and below the flowing layer the stress ratio has dropped under the yield
    assert -tau[depth_rows + 2] / (p.phi * math.cos(p.theta) * z[depth_rows + 2]) < p.mu_s
