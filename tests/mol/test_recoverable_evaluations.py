"""A system that cannot be evaluated at a trial state (it raises
FloatingPointError: an inner solve that did not converge, say) makes the
integrator retry the step, on every backend, instead of ending the run; a
state that keeps failing ends it at its own time with the reason."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from mol.sparsity import SparsityPattern

RATES = np.array([1.0, 3.0, 10.0, 30.0])


class Decay(mol.SemiDiscreteSystem):
    """u_i' = -k_i (u_i - 1), u(0) = 0: u_i = 1 - exp(-k_i t).  Evaluations at
    times in [t_bad, t_bad_end) raise, the first ``bad_calls`` of them (all of
    them when ``bad_calls`` is None)."""

    def __init__(self, t_bad: float, bad_calls: int | None, t_bad_end: float = np.inf) -> None:
        self.n = RATES.size
        self.pattern = SparsityPattern.from_coo(self.n, np.arange(self.n), np.arange(self.n))
        self.t_bad, self.t_bad_end, self.left = t_bad, t_bad_end, bad_calls

    def _guard(self, t) -> None:
        if self.t_bad <= t < self.t_bad_end and (self.left is None or self.left > 0):
            if self.left is not None:
                self.left -= 1
            raise FloatingPointError("inner solve did not converge")

    def rhs(self, t, u):
        self._guard(t)
        return -RATES * (u - 1.0)

    def jacobian(self, t, u):
        return -RATES.copy()


def exact(t):
    return 1.0 - np.exp(-RATES * t)


#: PETSc is part of the test set-up: a missing petsc4py fails these, it does not skip them
ADAPTIVE = ["cvode", "ida", "petsc"]


@pytest.mark.parametrize("method", ADAPTIVE)
def test_a_few_failed_evaluations_are_retried(method):
    times = np.linspace(0.0, 2.0, 11)
    sol = mol.solve(Decay(0.5, 3), times, method=method, rtol=1e-8, atol=1e-12)
    assert sol.success, sol.message
    assert sol.info["failed_evaluations"] == 3
    assert np.allclose(sol.u_final, exact(2.0), rtol=0, atol=1e-6)


@pytest.mark.parametrize("method", ADAPTIVE)
def test_a_state_that_keeps_failing_ends_the_run_at_its_time(method):
    times = np.linspace(0.0, 2.0, 11)
    sol = mol.solve(Decay(0.5, None), times, method=method, rtol=1e-8, atol=1e-12)
    assert not sol.success
    assert sol.t_fail is not None and sol.t_fail <= 0.5 + 1e-9
    assert sol.t[-1] >= 0.4 - 1e-12                      # the outputs before it are kept
    assert "evaluation" in sol.message and "inner solve did not converge" in sol.message
    assert np.allclose(sol.u_final, exact(sol.t[-1]), atol=1e-6)


@pytest.mark.parametrize("scheme", ["beuler", "bdf2"])
def test_fixed_step_methods_report_the_failing_time(scheme):
    times = np.linspace(0.0, 2.0, 11)
    sol = mol.solve(Decay(0.5, None), times, method=scheme, dt=0.05, rtol=1e-8, atol=1e-12)
    assert not sol.success
    assert sol.t_fail is not None and 0.4 <= sol.t_fail <= 0.5 + 1e-9
    assert "inner solve did not converge" in sol.message


def test_unreported_counters_say_why():
    sol = mol.solve(Decay(9.0, 0), np.linspace(0.0, 1.0, 3), method="cvode", rtol=1e-6,
                    atol=1e-10, jacobian="saved")
    stats = sol.stats
    for name in ("n_lin_setups", "n_err_test_fails", "n_nonlin_fails", "n_nonlin_iters"):
        assert getattr(stats, name) is None and "scikit-sundae" in stats.not_reported[name]
    # the default, jacobian="current", counts its factorisations of I - gamma J
    current = mol.solve(Decay(9.0, 0), np.linspace(0.0, 1.0, 3), method="cvode", rtol=1e-6,
                        atol=1e-10)
    assert 0 < current.stats.n_lin_setups <= current.stats.n_jac
    assert "n_lin_setups" not in current.stats.not_reported
    ida = mol.solve(Decay(9.0, 0), np.linspace(0.0, 1.0, 3), method="ida", rtol=1e-6, atol=1e-10)
    assert ida.stats.n_lin_setups == ida.stats.n_jac > 0
    assert "n_lin_setups" not in ida.stats.not_reported
