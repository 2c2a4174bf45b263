"""The contract a system brought to mol meets: only ``n``, ``pattern`` and
``rhs`` are required; ``initial_state`` or ``u0`` gives the start; states
come time first; observers see every output and can stop the solve."""
from __future__ import annotations

import numpy as np
import pytest

import mol


class Bare:
    """du/dt = -k u with nothing but the required members (not a subclass
    of mol.SemiDiscreteSystem): exact u(t) = u0 exp(-k t)."""

    def __init__(self, k=(1.0, 3.0)):
        self.k = np.asarray(k, dtype=float)
        self.n = self.k.size
        self.pattern = mol.SparsityPattern.from_coo(self.n, np.arange(self.n), np.arange(self.n))

    def rhs(self, t, u):
        return -self.k * u


def test_a_system_without_observables_solves_and_keeps_its_states():
    system, times = Bare(), np.linspace(0.0, 1.0, 6)
    sol = mol.solve(system, times, method="scipy-bdf", rtol=1e-8, atol=1e-12,
                    u0=[1.0, 2.0], keep_fields=True)
    assert sol.success and sol.observables == {}
    assert sol.fields.shape == (times.size, system.n)          # (m, n): time first
    exact = np.array([1.0, 2.0]) * np.exp(-np.outer(times, system.k))
    np.testing.assert_allclose(sol.fields, exact, rtol=1e-6)
    np.testing.assert_allclose(sol.u_final, exact[-1], rtol=1e-6)
    assert "jacobian" in sol.info and "finite differences" in sol.info["jacobian"]
    assert set(sol.to_xarray().data_vars) == {"u"}


def test_the_initial_state_comes_from_u0_or_initial_state():
    with pytest.raises(ValueError, match=r"initial_state\(\).*pass u0.*shape \(2,\)"):
        mol.solve(Bare(), [0.0, 1.0], method="scipy-bdf")

    class WithStart(Bare):
        def initial_state(self):
            return np.array([4.0, 4.0])

    sol = mol.solve(WithStart(), [0.0, 1.0], method="scipy-bdf", rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(sol.u_final, 4.0 * np.exp(-np.array([1.0, 3.0])), rtol=1e-6)
    # u0 wins over initial_state
    sol = mol.solve(WithStart(), [0.0, 1.0], method="scipy-bdf", u0=[1.0, 0.0], rtol=1e-8)
    assert sol.u_final[1] == 0.0 and sol.u_final[0] == pytest.approx(np.exp(-1.0), rel=1e-6)


def test_a_missing_required_member_is_named():
    class NoPattern:
        n = 2

        def rhs(self, t, u):
            return -u

    with pytest.raises(TypeError, match=r"lacks pattern \(a mol.SparsityPattern"):
        mol.solve(NoPattern(), [0.0, 1.0], u0=[1.0, 1.0])


def test_recorder_is_reachable_and_observers_see_every_output():
    import mol.solving

    assert mol.Recorder is mol.solving.Recorder and callable(mol.solve)

    class StopBelow:
        def __init__(self):
            self.seen = []
            self.steps = 0

        def on_output(self, t, u, observables):
            self.seen.append((t, u[0], observables))
            return u[0] < 0.5                      # ask to stop

        def on_step(self, t):
            self.steps += 1

    ob = StopBelow()
    times = np.linspace(0.0, 2.0, 21)
    sol = mol.solve(Bare(), times, method="cvode", u0=[1.0, 1.0], observers=[ob], rtol=1e-8)
    # stopped at the first output where exp(-t) < 0.5, t = 0.7 (ln 2 = 0.693)
    assert sol.status == 1 and sol.success and sol.t[-1] == pytest.approx(0.7)
    assert [t for t, _, _ in ob.seen] == pytest.approx(list(sol.t))   # the initial one too
    assert ob.seen[0][2] == {} and ob.steps >= 1


def test_a_steady_stop_without_scalar_observables_is_refused_not_passed():
    # with nothing to watch it would call the first full window steady
    with pytest.raises(ValueError, match="SteadyStop watches scalar observables"):
        mol.solve(Bare(), np.linspace(0.0, 50.0, 11), method="cvode", u0=[1.0, 1.0],
                  observers=[mol.SteadyStop(window=5.0)])
