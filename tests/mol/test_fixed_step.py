"""Fixed-step methods: observed orders on a problem with a known solution,
the stability limit of the explicit ones (estimated, and a run past it
stopped), LU reuse of the implicit ones, and their behaviour on the channel."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from mol import SparsityPattern
from mol.backends.fixed_step import ORDER, TABLEAUX, step_grid
from problems.granular import GranularChannel
from problems.granular.model.channel_dae import GranularChannelDAE

from tests.conftest import AGREE_TIMES, coarse, fit_order, max_rel_error


class _Smooth(mol.SemiDiscreteSystem):
    """A rotation, a Prothero-Robinson component and a Riccati decay:
    ``u = (cos t, sin t, cos t, 1/(1+t))`` exactly."""

    n = 4
    pattern = SparsityPattern.from_coo(4, [0, 1, 2, 3, 0, 1], [1, 0, 2, 3, 0, 1])

    def __init__(self, k: float = 5.0) -> None:
        self.k = k

    def rhs(self, t, u):
        return np.array([-u[1], u[0], -self.k * (u[2] - np.cos(t)) - np.sin(t), -u[3] ** 2])

    def jacobian(self, t, u):
        dense = np.zeros((4, 4))
        dense[0, 1], dense[1, 0], dense[2, 2], dense[3, 3] = -1.0, 1.0, -self.k, -2 * u[3]
        return dense[self.pattern.indices, self.pattern.cols]

    def initial_state(self):
        return np.array([1.0, 0.0, 1.0, 1.0])

    def observables(self, t, u):
        return {"u": np.array(u)}

    @staticmethod
    def exact(t):
        return np.array([np.cos(t), np.sin(t), np.cos(t), 1.0 / (1.0 + t)])


class _Decay(mol.SemiDiscreteSystem):
    """``u' = -k u``: the spectral radius is k."""

    n = 1
    pattern = SparsityPattern.from_coo(1, [0], [0])

    def __init__(self, k: float = 1000.0) -> None:
        self.k = k

    def rhs(self, t, u):
        return -self.k * u

    def jacobian(self, t, u):
        return np.array([-self.k])

    def initial_state(self):
        return np.ones(1)

    def observables(self, t, u):
        return {"u": np.array(u)}


#: Output times off the step grid, so the Hermite output is tested as well.
SMOOTH_TIMES = np.array([0.0, 0.37, 1.13, 2.0])


@pytest.mark.parametrize("method", mol.FIXED_STEP_METHODS)
def test_observed_order_matches_the_scheme(method):
    steps, errors = [], []
    for n in (20, 40, 80, 160):
        sol = mol.solve(_Smooth(), SMOOTH_TIMES, method=method, dt=2.0 / n, rtol=1e-12,
                        atol=1e-14)
        assert sol.success, sol.message
        assert sol.stats.n_steps == n and sol.info["dt"] == pytest.approx(2.0 / n)
        exact = np.array([_Smooth.exact(t) for t in SMOOTH_TIMES[1:]])
        errors.append(np.max(np.abs(sol["u"][1:] - exact)))
        steps.append(2.0 / n)
    assert abs(fit_order(steps, errors) - ORDER[method]) < 0.2, errors


def test_step_grid_ends_on_the_final_time():
    assert step_grid(0.0, 1.0, 0.1) == (10, 0.1)      # no 11th step from round-off
    n, h = step_grid(0.0, 1.0, 0.3)
    assert n == 4 and h == 0.25


@pytest.mark.parametrize("method", list(TABLEAUX))
def test_explicit_stability_limit_is_estimated_and_a_run_past_it_stops(method):
    interval = TABLEAUX[method][3]
    limit = interval / 1000.0
    inside = mol.solve(_Decay(), [0, 1], method=method, dt=0.95 * limit)
    assert inside.success and inside.info["stability_limit_dt"] == pytest.approx(limit, rel=1e-9)
    assert abs(inside["u"][-1, 0]) < 1.0            # decayed, as it must
    past = mol.solve(_Decay(), [0, 0.5, 1], method=method, dt=1.05 * limit)
    assert not past.success and past.stats.reason == "unstable"
    assert "stability limit" in past.message and f"{limit:.3g}" in past.message
    assert past.t.tolist() == [0.0]                 # no number from the unstable run
    # Without the state check, the growth test catches the blow-up.
    grown = mol.solve(_Decay(), [0, 1], method=method, dt=1.05 * limit, stability_check_every=0)
    assert not grown.success and grown.stats.reason == "blow-up"
    assert "blew up" in grown.message and f"{limit:.3g}" in grown.message
    assert grown.t.tolist() == [0.0]


def test_implicit_methods_reuse_one_lu_on_a_linear_problem():
    sol = mol.solve(_Decay(1e6), np.linspace(0, 1, 5), method="beuler", dt=0.01)
    assert sol.success
    assert sol.info["lu_factorisations"] == 1 and sol.stats.n_nonlin_fails == 0
    assert 0 <= sol["u"][-1, 0] < 1e-12             # L-stable: the stiff mode is damped
    sol = mol.solve(_Decay(1e6), np.linspace(0, 1, 5), method="bdf2", dt=0.01)
    assert sol.info["lu_factorisations"] == 2       # the BDF2 step after the Euler start


def test_fixed_step_needs_dt_and_an_ode():
    with pytest.raises(mol.UnknownOptionError, match="needs a step size: dt"):
        mol.solve(_Decay(), [0, 1], method="bdf2")
    with pytest.raises(mol.UnknownOptionError, match="dt = -0.1 is invalid"):
        mol.solve(_Decay(), [0, 1], method="rk4", dt=-0.1)
    system = GranularChannelDAE(coarse(28))
    with pytest.raises(ValueError, match="ODE systems only"):
        mol.solve(system, [0, 1], method="beuler", dt=0.1)


def test_explicit_limit_on_the_channel_shrinks_like_delta():
    """Stiffness grows like 1/delta: the explicit limit is proportional to
    delta, and a run at any practical step is stopped as unstable."""
    limits = {}
    for delta in (1e-3, 1e-5, 1e-7):
        sol = mol.solve(GranularChannel(coarse(28, delta=delta, eps=delta)), [0, 1],
                        method="euler", dt=1e-2)
        assert not sol.success and sol.stats.reason == "unstable"
        limits[delta] = sol.info["stability_limit_dt"]
    assert limits[1e-7] < 1e-8
    for a, b in ((1e-3, 1e-5), (1e-5, 1e-7)):
        assert 50 < limits[a] / limits[b] < 200


@pytest.mark.parametrize("method", ["beuler", "bdf2", "cn", "trbdf2"])
def test_implicit_methods_converge_at_their_order_on_the_channel(method, references):
    ref = references[26.1]
    errors = []
    for dt in (0.1, 0.05):
        sol = mol.solve(GranularChannel(coarse(26.1)), AGREE_TIMES, method=method, dt=dt,
                        rtol=1e-9, atol=1e-13)
        assert sol.success, sol.message
        errors.append(max_rel_error(sol, ref, "Vs"))
    order = np.log2(errors[0] / errors[1])
    assert abs(order - ORDER[method]) < 0.4, errors
    if ORDER[method] == 2:
        assert errors[1] < 1e-3


def test_trapezoidal_rule_needs_its_backward_euler_start_on_the_channel():
    """From rest, f(u0) has a large stiff part (gravity switched on against a
    static pile).  The trapezoidal step carries it along (|R(-inf)| = 1): it
    then needs f(u1) = -f(u0) there, which the saturating yield stress gives
    only by a large excursion.  The globalised Newton gets through it, but the
    bare scheme is then wrong by 15 % at t = 0.5; two backward-Euler steps
    first (the default, Rannacher's start) damp the stiff part and the error
    falls to 0.06 %."""
    ref = mol.solve(GranularChannel(coarse(28)), [0, 0.5, 1], rtol=1e-10, atol=1e-14)
    bare = mol.solve(GranularChannel(coarse(28)), [0, 0.5, 1], method="cn", dt=0.05,
                     startup_steps=0)
    started = mol.solve(GranularChannel(coarse(28)), [0, 0.5, 1], method="cn", dt=0.05)
    assert bare.success and started.success, (bare.message, started.message)
    assert max_rel_error(bare, ref, "Vs") > 0.05
    assert max_rel_error(started, ref, "Vs") < 0.005
