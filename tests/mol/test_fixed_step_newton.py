"""The implicit fixed-step methods' Newton: its stopping rule follows the
method's own truncation error (on a nonlinear problem with a known solution),
the band and sparse factorisations agree, the counters are reported, and on
the channel's default graded grid the start from rest finishes at small and
large steps, with a failure that says which way to go."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from mol import SparsityPattern
from mol.backends import fixed_step_newton as newton
from mol.backends.newton_matrix import NewtonMatrix
from mol.backends.fixed_step import ORDER
from problems.granular import ChannelParams, GranularChannel

from tests.conftest import fit_order

IMPLICIT = ["beuler", "bdf2", "cn", "trbdf2"]


class _NonlinearPR(mol.SemiDiscreteSystem):
    """A Riccati decay ``u0' = -u0^2`` (``u0 = 1/(1+t)``) and a stiff,
    cubic Prothero-Robinson component ``u1' = -k (u1^3 - g^3) + g'`` with
    ``g = 2 + sin t`` (``u1 = g``): both nonlinear, so Newton iterates."""

    n = 2
    pattern = SparsityPattern.from_coo(2, [0, 1], [0, 1])

    def __init__(self, k: float = 50.0) -> None:
        self.k = k

    def rhs(self, t, u):
        g = 2.0 + np.sin(t)
        return np.array([-u[0] ** 2, -self.k * (u[1] ** 3 - g ** 3) + np.cos(t)])

    def jacobian(self, t, u):
        return np.array([-2.0 * u[0], -3.0 * self.k * u[1] ** 2])

    def initial_state(self):
        return np.array([1.0, 2.0])

    def observables(self, t, u):
        return {"u": np.array(u)}

    @staticmethod
    def exact(t):
        return np.array([1.0 / (1.0 + t), 2.0 + np.sin(t)])


TIMES = np.array([0.0, 0.5, 1.0, 2.0])
#: Newton converged far below the truncation error: the method's own error.
TIGHT = {"newton_fraction": 1e-9, "newton_tol": 1e-12}


@pytest.mark.parametrize("method", IMPLICIT)
def test_newton_error_sits_below_a_tenth_of_the_truncation_error(method):
    exact = np.array([_NonlinearPR.exact(t) for t in TIMES[1:]])
    steps, errors = [], []
    for n in (20, 40, 80):
        run = mol.solve(_NonlinearPR(), TIMES, method=method, dt=2.0 / n, rtol=1e-6, atol=1e-10)
        own = mol.solve(_NonlinearPR(), TIMES, method=method, dt=2.0 / n, rtol=1e-6,
                        atol=1e-10, **TIGHT)
        assert run.success and own.success, run.message
        error = np.max(np.abs(run["u"][1:] - exact))
        own_error = np.max(np.abs(own["u"][1:] - exact))
        # the solution error is the method's own error to within 10 %
        assert abs(error - own_error) <= 0.1 * own_error, (error, own_error)
        # Newton's error (against the tightly solved run) is below a tenth of it
        assert np.max(np.abs(run["u"][1:] - own["u"][1:])) <= 0.1 * own_error
        assert 0 < run.info["newton_error_over_lte_max"] <= 0.1
        # and the rule saves iterations against a fixed tight tolerance
        assert run.stats.n_nonlin_iters < own.stats.n_nonlin_iters
        steps.append(2.0 / n)
        errors.append(error)
    assert abs(fit_order(steps, errors) - ORDER[method]) < 0.2, errors


def test_band_and_sparse_factorisations_solve_alike():
    rng = np.random.default_rng(1)
    n = 40
    rows, cols = np.nonzero(np.abs(np.subtract.outer(np.arange(n), np.arange(n))) <= 2)

    class _Banded:
        pass

    banded = _Banded()
    banded.n, banded.pattern = n, SparsityPattern.from_coo(n, rows, cols)
    values = rng.standard_normal(banded.pattern.nnz)
    banded.jacobian = lambda t, u: values
    band = NewtonMatrix(banded)
    assert band.band
    wide = _Banded()
    # one far entry makes the pattern wide: SuperLU
    wide.n = n
    wide.pattern = SparsityPattern.from_coo(n, np.append(rows, n - 1), np.append(cols, 0))
    wide_values = np.zeros(wide.pattern.nnz)
    order = wide.pattern.slots(rows, cols)
    wide_values[order] = values[banded.pattern.slots(rows, cols)]
    wide.jacobian = lambda t, u: wide_values
    sparse = NewtonMatrix(wide)
    assert not sparse.band
    b = rng.standard_normal(n)
    for matrix in (band, sparse):
        matrix.new_jacobian(0.0, None)
        matrix.factor(0.3)
    dense = np.eye(n) - 0.3 * banded.pattern.to_csc(values).toarray()
    expected = np.linalg.solve(dense, b)
    assert np.allclose(band.solve(b), expected, rtol=1e-10, atol=1e-12)
    assert np.allclose(sparse.solve(b), expected, rtol=1e-10, atol=1e-12)
    assert band.n_factor == sparse.n_factor == 1


@pytest.mark.parametrize("method", IMPLICIT)
def test_counters_are_reported(method):
    sol = mol.solve(_NonlinearPR(), TIMES, method=method, dt=0.1)
    st = sol.stats
    assert sol.success and st.n_steps == 20
    assert st.n_err_test_fails == 0                       # no error test
    assert st.n_lin_setups == sol.info["lu_factorisations"] >= 1
    assert st.n_nonlin_iters >= st.n_steps                # at least one per solve
    assert st.n_nonlin_fails is not None and st.n_jac >= 1
    assert sol.info["error_test"].startswith("none")


@pytest.mark.parametrize("dt", [0.005, 0.4])
def test_start_from_rest_on_the_default_grid(dt):
    """The default graded grid at 28 deg from rest: backward Euler leaves
    rest at a small and a large step (at dt = 0.005 the former Newton test
    failed at the first step)."""
    system = GranularChannel(ChannelParams(28.0))
    sol = mol.solve(system, [0.0, 2 * dt], method="beuler", dt=dt, rtol=1e-6, atol=1e-10)
    assert sol.success, sol.message
    assert sol.stats.n_steps == 2 and sol["Vs"][-1] > 0
    assert sol.info["linear_solver"].startswith("band")


def test_a_failed_first_step_is_retaken_by_sub_steps_and_a_failure_gives_the_way():
    """With too few full-Newton iterations to leave rest in one step, the
    start procedure's sub-steps get there; without it the failure says that
    a smaller dt would not help the first step (its guess is the initial
    state at every dt) and names the options that do."""
    params = ChannelParams(28.0)
    sub = mol.solve(GranularChannel(params), [0.0, 0.01], method="beuler", dt=0.01,
                    max_newton_full=20)
    assert sub.success, sub.message
    assert sub.info["substepped_steps"] == [0]
    bare = mol.solve(GranularChannel(params), [0.0, 0.01], method="beuler", dt=0.01,
                     max_newton_full=20, start_substeps=0)
    assert not bare.success and bare.stats.reason == "newton-failure"
    assert "does not bring Newton's guess closer" in bare.message
    assert "start_substeps" in bare.message and "smaller dt brings" not in bare.message


class _BreaksLater(mol.SemiDiscreteSystem):
    """``u' = -u`` whose right-hand side is not finite after t = 0.25: Newton
    fails at the third step of 0.1, sub-steps or not."""

    n = 1
    pattern = SparsityPattern.from_coo(1, [0], [0])

    def rhs(self, t, u):
        return -u if t <= 0.25 else np.full(1, np.inf)

    def jacobian(self, t, u):
        return np.array([-1.0])

    def initial_state(self):
        return np.ones(1)

    def observables(self, t, u):
        return {"u": np.array(u)}


@pytest.mark.parametrize("substeps", [0, 6])
def test_a_later_failure_says_a_smaller_dt_brings_the_guess_closer(substeps):
    with np.errstate(invalid="ignore", over="ignore"):
        sol = mol.solve(_BreaksLater(), [0.0, 1.0], method="bdf2", dt=0.1,
                        start_substeps=substeps)
    assert not sol.success and sol.stats.reason == "newton-failure"
    assert "step 3 of 10" in sol.message and sol.t_fail == pytest.approx(0.2)
    assert "smaller dt brings it closer" in sol.message
    assert ("retaken as 7 backward-Euler sub-steps" in sol.message) == bool(substeps)
