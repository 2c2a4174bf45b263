"""The generic toolkit: patterns, colouring, flux Jacobian assembly, front door."""
from __future__ import annotations

import time

import numpy as np
import pytest
import scipy.sparse as sp

import mol
from mol import FluxJacobian, Grid2D, SparsityPattern, fd_jacobian
from problems.verification.tolerance import Decay


def test_box_stencil_pattern_counts_and_bandwidth():
    g = Grid2D(5, 7, 0, 1, 0, 2)
    pat = SparsityPattern.box_stencil(g, 1)
    # interior cells couple to 9, edges to 6, corners to 4
    expected = 9 * 3 * 5 + 6 * (2 * 3 + 2 * 5) + 4 * 4
    assert pat.nnz == expected
    assert pat.indices.dtype == np.int32 and pat.indptr.dtype == np.int32
    assert pat.bandwidths() == (g.ny + 1, g.ny + 1)


def test_colouring_is_valid():
    g = Grid2D(6, 9, 0, 1, 0, 1)
    pat = SparsityPattern.box_stencil(g, 1)
    colour = pat.column_colouring()
    ones = pat.to_csc(np.ones(pat.nnz))          # sparse: no n x n array
    for c in np.unique(colour):
        cols = np.flatnonzero(colour == c)
        assert ones[:, cols].sum(axis=1).max() <= 1   # no row shared by two columns
    assert colour.max() + 1 <= 9


def test_flux_jacobian_of_a_nonlinear_diffusion_matches_fd():
    """r = D F(G u) with F(g) = g + g^3 on a 1-D grid: exact chain rule."""
    n = 12
    g = Grid2D(n, 1, 0, 1, 0, 1)
    pat = SparsityPattern.box_stencil(g, 1)
    G = sp.diags([-np.ones(n - 1), np.ones(n - 1)], [0, 1], shape=(n - 1, n))
    D = -G.T
    jac = FluxJacobian(pat, D, [G])
    u = np.random.default_rng(1).normal(size=n)

    def r(v):
        gv = G @ v
        return D @ (gv + gv ** 3)

    values = jac.values([1 + 3 * (G @ u) ** 2])
    np.testing.assert_allclose(values, fd_jacobian(r, u, pat), rtol=1e-8, atol=1e-8)


def test_flux_jacobian_sums_each_entry_as_a_bincount_of_its_products_to_the_last_bit():
    # the default channel grid's two gradients (normal and tangential), random
    # dF/dg: each value is the sum, from zero and in the order face by face
    # (D's columns), then D's entries, then G's, of D[r, f] G[f, c] dF/dg[f],
    # as a weighted bincount of those products adds them
    from problems.granular import ChannelParams, GranularChannel

    channel = GranularChannel(ChannelParams(28.0))
    jac = channel._jac
    d = sp.csc_matrix(channel.ops.jacobian_divergence())
    gradients = [sp.csr_matrix(channel.Gn), sp.csr_matrix(channel.Gt)]
    rng = np.random.default_rng(7)
    dflux = [rng.standard_normal(d.shape[1]) * 10.0 ** rng.uniform(-8, 8, d.shape[1])
             for _ in gradients]
    expected = np.zeros(jac.pattern.nnz)
    for g, df in zip(gradients, dflux):
        rows, cols, faces, weights = [], [], [], []
        for f in range(d.shape[1]):
            for k in range(d.indptr[f], d.indptr[f + 1]):
                for m in range(g.indptr[f], g.indptr[f + 1]):
                    rows.append(d.indices[k])
                    cols.append(g.indices[m])
                    faces.append(f)
                    weights.append(d.data[k] * g.data[m])
        slots = jac.pattern.slots(np.array(rows), np.array(cols))
        expected += np.bincount(slots, weights=np.array(weights) * df[np.array(faces)],
                                minlength=jac.pattern.nnz)
    np.testing.assert_array_equal(jac.values(dflux), expected)
    # which is D diag(dF/dg) G in the pattern
    dense = sum(d @ sp.diags(df) @ g for df, g in zip(dflux, gradients))
    np.testing.assert_allclose(jac.pattern.to_csc(jac.values(dflux)).toarray(), dense.toarray(),
                               rtol=1e-12, atol=1e-12 * abs(dense).max())


#: du/dt = -k u, u(0) = 1, observable u: exact exp(-k t) (the verification problem).
_Decay = Decay


@pytest.mark.parametrize("method", [m for m in mol.METHODS if m not in mol.FIXED_STEP_METHODS])
def test_every_adaptive_backend_solves_a_stiff_linear_system_within_tolerance(method):
    times = np.linspace(0, 2, 9)
    rtol = 1e-6
    sol = mol.solve(_Decay(), times, method=method, rtol=rtol, atol=1e-6 * rtol)
    assert sol.success, sol.message
    exact = np.exp(-np.outer(times, _Decay().k))
    # the global error per unit rtol lies in one fixed band for every
    # backend, whatever its step count (measured 0.08 to 0.6: docs/numerics.md
    # "What rtol means"); PETSc's BDF through its tolerance map
    per_rtol = np.abs(sol["u"] - exact).max() / rtol
    assert 0.02 < per_rtol < 2, per_rtol
    assert sol.stats.n_rhs > 0 and sol.stats.n_jac > 0 and sol.stats.n_steps > 0


def test_unknown_option_is_an_error():
    with pytest.raises(mol.UnknownOptionError, match="no_such_option"):
        mol.solve(_Decay(), [0, 1], method="cvode", no_such_option=3)


def test_unknown_method_is_an_error():
    with pytest.raises(ValueError, match="unknown method"):
        mol.solve(_Decay(), [0, 1], method="euler-magic")


@pytest.mark.parametrize("method", ["cvode", "scipy-bdf"])
def test_failure_reports_where_and_keeps_the_data(method):
    times = np.linspace(0, 10, 11)
    sol = mol.solve(_Decay(), times, method=method, max_steps=15)
    assert not sol.success and sol.status < 0
    assert "t =" in sol.message
    assert 0 < sol.t_fail < 10 and sol.last_step > 0
    assert sol.t.size == sol["u"].shape[0] < times.size
    with pytest.raises(mol.SolverFailure) as info:
        mol.solve(_Decay(), times, method=method, max_steps=15, throw=True)
    assert info.value.solution.t.size >= 1


def test_solve_piecewise_restarts_at_each_jump():
    """u' = -k u with k jumping from 1 to 10 at t = 1: exact exp(-t), then
    exp(-1) exp(-10 (t - 1)); the jump time is an output and counters add up."""
    times = np.linspace(0, 2, 9)
    sol = mol.solve_piecewise([(_Decay(k=(1.0,)), 1.0), (_Decay(k=(10.0,)), 2.0)], times,
                              rtol=1e-9, atol=1e-13)
    assert sol.success and sol.info["segments"] == 2
    assert sol.t.tolist() == times.tolist()            # 1.0 is already an output time
    exact = np.where(times <= 1, np.exp(-times), np.exp(-1) * np.exp(-10 * (times - 1)))
    np.testing.assert_allclose(sol["u"][:, 0], exact, rtol=1e-6)
    one = mol.solve(_Decay(k=(1.0,)), times[times <= 1], rtol=1e-9, atol=1e-13)
    assert sol.stats.n_rhs > one.stats.n_rhs
    with pytest.raises(ValueError, match="last segment"):
        mol.solve_piecewise([(_Decay(), 1.0)], times)


class _Relax(_Decay):
    """u' = 1 - u from u = 0: relative rate e^-t / (1 - e^-t)."""

    def __init__(self):
        super().__init__(k=(1.0,))

    def rhs(self, t, u):
        return 1.0 - u

    def initial_state(self):
        return np.zeros(1)

    def observables(self, t, u):
        return {"u": float(u[0])}


def test_steady_stop_ends_the_run_when_the_rates_fall_below_the_bound():
    stopper = mol.SteadyStop(keys=("u",), rel_rate=1e-4, window=2.0)
    times = np.linspace(0, 50, 501)
    sol = mol.solve(_Relax(), times, rtol=1e-10, atol=1e-12, observers=[stopper])
    assert sol.success and sol.status == 1
    # The rate e^-t/(1-e^-t) falls to 1e-4 at t = ln(1e4 + 1) = 9.21; the stop
    # comes once the whole window of 2 behind the output is below it, i.e.
    # near 11.21 (within an output spacing of 0.1, the rates being differences).
    assert 11.21 - 0.1 < stopper.t_steady <= 11.21 + 0.1 and sol.t[-1] == stopper.t_steady
    with pytest.raises(ValueError):
        mol.SteadyStop(rel_rate=0)


class _SlowDecay(_Decay):
    """_Decay whose callbacks take known minimum times (sleeps)."""

    RHS_S, JAC_S, OBS_S = 2e-4, 1e-3, 3e-3

    def rhs(self, t, u):
        time.sleep(self.RHS_S)
        return super().rhs(t, u)

    def jacobian(self, t, u):
        time.sleep(self.JAC_S)
        return super().jacobian(t, u)

    def observables(self, t, u):
        time.sleep(self.OBS_S)
        return super().observables(t, u)


@pytest.mark.parametrize("method", ["cvode", "ida", "scipy-bdf", "bdf2"])
def test_stats_time_the_model_callbacks_within_the_wall_time(method):
    times = np.linspace(0, 1, 6)
    extra = {"dt": 0.05} if method in mol.FIXED_STEP_METHODS else {}
    st = mol.solve(_SlowDecay(), times, method=method, **extra).stats
    assert st.n_rhs > 0 and st.n_jac > 0
    assert st.rhs_time >= st.n_rhs * _SlowDecay.RHS_S
    assert st.jac_time >= st.n_jac * _SlowDecay.JAC_S
    # the 5 outputs after t0 (the initial one is recorded before the solve starts)
    assert 5 * _SlowDecay.OBS_S <= st.observables_time < 6 * _SlowDecay.OBS_S + 0.05
    assert st.rhs_time + st.jac_time + st.observables_time <= st.wall_time


@pytest.mark.parametrize("method", ["cvode", "ida", "scipy-bdf", "scipy-radau"])
def test_an_array_rtol_is_refused_where_the_library_takes_one_number(method):
    with pytest.raises(ValueError, match=r"rtol must be a scalar for method") as info:
        mol.solve(_Decay(), [0, 1], method=method, rtol=np.full(3, 1e-6))
    assert "allowed for" in str(info.value) and method not in mol.array_rtol_methods()
    # the scalar of the same value runs
    assert mol.solve(_Decay(), [0, 1], method=method, rtol=1e-6).success


@pytest.mark.parametrize("method", ["scipy-lsoda", "petsc", "bdf2"])
def test_an_array_rtol_is_taken_per_unknown_where_the_library_takes_one(method):
    """A tight rtol on the first unknown only: that unknown is far more
    accurate than under the loose scalar, the second far less than under the
    tight one (the steps serve every unknown, so neither matches exactly)."""
    times = np.linspace(0, 2, 9)
    exact = np.exp(-np.outer(times, _Decay().k))
    kw = {"dt": 1e-3} if method == "bdf2" else {}
    err = {}
    for label, rtol in (("tight", 1e-9), ("loose", 1e-4), ("mixed", np.array([1e-9, 1e-4, 1e-4]))):
        sol = mol.solve(_Decay(), times, method=method, rtol=rtol, atol=1e-14, **kw)
        assert sol.success, sol.message
        err[label] = np.abs(sol["u"] - exact).max(axis=0)
    assert method in mol.array_rtol_methods()
    if method == "bdf2":        # fixed steps: the tolerances weight only Newton's test
        np.testing.assert_allclose(err["mixed"], err["tight"], rtol=0.05, atol=1e-12)
        return
    assert err["mixed"][0] < err["loose"][0] / 10
    assert err["mixed"][1] > 30 * err["tight"][1]


def _out_of_range(spec):
    """A value each kind of spec refuses (None where the kind has none)."""
    from mol import option_specs as specs

    if isinstance(spec, specs.Integer):
        return spec.low - 1
    if isinstance(spec, specs.Real):
        return spec.low - 1.0 if not spec.open_low else spec.low
    if isinstance(spec, specs.Choice):
        return "no-such-choice"
    return None


@pytest.mark.parametrize("method", list(mol.METHODS))
def test_every_option_range_is_checked_once_by_its_spec(method):
    """A value out of an option's range is refused with the spec's own words
    (OPTION_SPECS is the one place a range is stated), before anything runs."""
    from mol.solving import _lookup

    module, fixed = _lookup(method)
    base = {"dt": 0.1} if method in mol.FIXED_STEP_METHODS else {}
    checked = 0
    for name, spec in module.OPTION_SPECS.items():
        bad = _out_of_range(spec)
        if name in fixed or bad is None:
            continue
        allowed = spec.allowed() if callable(spec.allowed) else spec.allowed
        with pytest.raises(mol.UnknownOptionError) as info:
            mol.check_options(method, {**base, name: bad})
        assert str(info.value) == f"option {name} = {bad!r} is invalid: allowed {allowed}"
        checked += 1
    assert checked >= 3
    assert set(module.OPTION_SPECS) == set(module.OPTIONS)      # every option has its spec


def test_fd_steps_follow_the_error_weights_of_creep_level_unknowns():
    """f(u) = tanh(u / r) with r = 1e-7 at u ~ r (a regularised switch): a
    step relative to max(|u|, 1) (6e-6, 60 widths) misses the derivative;
    steps from the error weights of an atol below r resolve it."""
    r, n = 1e-7, 5
    pat = SparsityPattern.from_coo(n, np.arange(n), np.arange(n))
    u = r * np.linspace(-2, 2, n)
    exact = 1 / r / np.cosh(u / r) ** 2

    def f(v):
        return np.tanh(v / r)

    weighted = fd_jacobian(f, u, pat, rtol=1e-4, atol=1e-2 * r)
    np.testing.assert_allclose(weighted, exact, rtol=1e-6)
    unit_scale = fd_jacobian(f, u, pat, step=np.finfo(float).eps ** (1 / 3))
    assert np.max(np.abs(unit_scale / exact - 1)) > 0.5
