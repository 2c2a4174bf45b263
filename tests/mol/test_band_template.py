"""SUNDIALS' direct band solver fed from compact band storage
(mol.backends.band_template): the same runs bit for bit as through the
library's own dense n x n array, in a fraction of its memory, and past the
size that array allowed."""
from __future__ import annotations

import threading
import tracemalloc
from contextlib import nullcontext

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mol
from mol.backends import sundials
from mol.backends.band_template import CompactBand
from mol.sparsity import SparsityPattern
from problems.granular import ChannelParams, GranularChannel


def banded_pattern(n, lower, upper, keep):
    """Every entry within the bandwidths where ``keep`` (n x n booleans) says,
    the outermost diagonals always, so that the bandwidths are exact."""
    i, j = np.indices((n, n))
    inside = (i - j <= lower) & (j - i <= upper)
    chosen = inside & (keep | (i - j == min(lower, n - 1)) | (j - i == min(upper, n - 1)))
    rows, cols = np.nonzero(chosen)
    return SparsityPattern.from_coo(n, rows, cols)


@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 40), lower=st.integers(0, 12), upper=st.integers(0, 12),
       seed=st.integers(0, 2 ** 31))
def test_the_view_holds_every_band_entry_at_its_own_place(n, lower, upper, seed):
    rng = np.random.default_rng(seed)
    lower, upper = min(lower, n - 1), min(upper, n - 1)
    pattern = banded_pattern(n, lower, upper, rng.random((n, n)) < 0.5)
    band = CompactBand(pattern, *pattern.bandwidths())
    values = rng.standard_normal(pattern.nnz)
    from sksundae import _cy_ida

    with band.handed_over(_cy_ida):
        view = _cy_ida.np.zeros((n, n))        # the library's allocation
    assert band.taken and view is band.given
    band.fill(view, values)
    # what the library reads back, column by column within the band, is the matrix
    dense = pattern.to_csc(values).toarray()
    for j in range(n):
        rows = np.arange(max(0, j - band.upper), min(n, j + band.lower + 1))
        np.testing.assert_array_equal(view[rows, j], dense[rows, j])
    # distinct band entries, distinct places; the whole view inside the store
    i, j = np.indices((n, n))
    inside = (i - j <= band.lower) & (j - i <= band.upper)
    places = (band.upper + i + j * (band.width - 1))[inside]
    assert np.unique(places).size == places.size
    assert np.max(band.upper + i + j * (band.width - 1)) < band.store.size
    assert band.nbytes == 8 * n * (band.lower + band.upper + 1)


def test_fill_writes_the_librarys_own_array_when_the_view_was_not_taken():
    pattern = banded_pattern(9, 2, 1, np.ones((9, 9), bool))
    band = CompactBand(pattern, 2, 1)
    values = np.arange(1.0, pattern.nnz + 1)
    dense = np.zeros((9, 9))
    band.fill(dense, values)                   # band.taken is False
    np.testing.assert_array_equal(dense, pattern.to_csc(values).toarray())
    assert not band.store.any()


def test_a_pattern_beyond_its_bandwidths_is_refused():
    pattern = banded_pattern(6, 2, 2, np.ones((6, 6), bool))
    with pytest.raises(ValueError, match="beyond the bandwidths 1, 2"):
        CompactBand(pattern, 1, 2)


def dense_template(monkeypatch):
    """Runs through the library's own n x n array (the hand-over undone)."""
    monkeypatch.setattr(sundials, "band_handover", lambda band, library: nullcontext())


def traced_run(method, system, times, **options):
    tracemalloc.start()
    try:
        sol = mol.solve(system, times, method=method, **options)
        return sol, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("method, options", [("ida", {}), ("cvode", {"jacobian": "saved"})])
def test_the_default_grid_runs_bit_for_bit_as_through_the_dense_array(method, options,
                                                                      monkeypatch):
    times = np.linspace(0.0, 3.0, 7)
    compact, compact_peak = traced_run(method, GranularChannel(ChannelParams(28.0)), times,
                                       **options)
    n = compact.u_final.size
    assert compact.success and compact.info["linear_solver"] == "band (bandwidths 21, 20)"
    with monkeypatch.context() as m:
        dense_template(m)
        dense, dense_peak = traced_run(method, GranularChannel(ChannelParams(28.0)), times,
                                       **options)
    assert dense.success and dense.stats.n_steps == compact.stats.n_steps
    np.testing.assert_array_equal(compact.u_final, dense.u_final)
    for key in ("Vs", "Q"):
        np.testing.assert_array_equal(compact[key], dense[key])
    # the library's n x n array (74 MB at 3,040 unknowns) is gone: what the
    # run allocates at its peak is a fraction of it
    assert dense_peak > 8 * n * n
    assert compact_peak < 0.3 * 8 * n * n


def test_band_runs_past_the_size_of_the_dense_array():
    # 12,012 unknowns: the dense array would be 1.15 GB, above band_max_bytes
    # (1 GiB), and band by name was refused; its compact band and LU are 23 MB
    params = ChannelParams(28.0, width=19.0).with_(ny=42, nz=286)
    system = GranularChannel(params)
    lower, upper = system.pattern.bandwidths()
    assert 8 * system.n ** 2 > sundials.BAND_MAX_BYTES
    sol, peak = traced_run("ida", system, np.array([0.0, 0.02, 0.05]), linear_solver="band")
    assert sol.success and sol.info["linear_solver"].startswith("band (")
    assert peak < 0.1 * 8 * system.n ** 2
    assert sundials.direct_band_bytes(system.n, lower, upper) < 0.03 * 8 * system.n ** 2
    # the same steps as the sparse direct solver, to the tolerance
    sparse = mol.solve(GranularChannel(params), np.array([0.0, 0.02, 0.05]), method="ida",
                       linear_solver="sparse")
    np.testing.assert_allclose(sol["Vs"], sparse["Vs"], rtol=1e-6)


def test_only_the_holding_thread_gets_the_view_and_numpy_is_otherwise_untouched():
    from sksundae import _cy_ida

    pattern = banded_pattern(50, 3, 2, np.ones((50, 50), bool))
    band = CompactBand(pattern, 3, 2)
    other = {}
    with band.handed_over(_cy_ida):
        proxy = _cy_ida.np
        worker = threading.Thread(target=lambda: other.update(a=proxy.zeros((50, 50))))
        worker.start()
        worker.join()
        assert not np.shares_memory(proxy.zeros((50, 49)), band.store)
        assert not np.shares_memory(proxy.zeros((50, 50), np.float32), band.store)
        assert not band.taken
        first = proxy.zeros((50, 50), np.float64)
        # the first such array only (the solver's own): a later one is numpy's
        again = proxy.zeros((50, 50))
        assert np.shares_memory(first, band.store) and first is band.given
        assert not np.shares_memory(again, band.store) and not again.any()
        assert proxy.float64 is np.float64 and proxy.asarray is np.asarray
    assert band.taken
    assert other["a"].shape == (50, 50) and not np.shares_memory(other["a"], band.store)
    # outside the hand-over the library's zeros is numpy's own
    assert not np.shares_memory(_cy_ida.np.zeros((50, 50)), band.store)


def test_a_band_is_handed_to_its_own_library_only():
    from sksundae import _cy_cvode, _cy_ida

    pattern = banded_pattern(20, 2, 2, np.ones((20, 20), bool))
    for_ida, for_cvode = CompactBand(pattern, 2, 2), CompactBand(pattern, 2, 2)
    with for_cvode.handed_over(_cy_cvode):
        pass                                   # the proxy in place on both modules
    with for_ida.handed_over(_cy_ida):
        assert not np.shares_memory(_cy_cvode.np.zeros((20, 20)), for_ida.store)
        with for_cvode.handed_over(_cy_cvode):
            ida_array = _cy_ida.np.zeros((20, 20))
            cvode_array = _cy_cvode.np.zeros((20, 20))
    assert ida_array is for_ida.given and cvode_array is for_cvode.given
    # fill writes the store only through the view it gave, else the array passed
    values = np.arange(1.0, pattern.nnz + 1)
    other = np.zeros((20, 20))
    for_ida.fill(other, values)
    np.testing.assert_array_equal(other, pattern.to_csc(values).toarray())


@pytest.mark.parametrize("method, options", [("ida", {}), ("cvode", {"jacobian": "saved"})])
def test_a_restarted_run_stays_that_of_the_dense_array(method, options, monkeypatch):
    # a corrector of 2 iterations and 1 convergence failure a step at delta =
    # eps = 1e-9: the library fails and is started again from the last
    # accepted step, on the same band, and the runs stay those of the dense array
    params = ChannelParams(28.0, delta=1e-9, eps=1e-9).with_(ny=6, nz=20)
    fragile = dict(max_conv_fails=1, max_nonlin_iters=2, rtol=1e-6, atol=1e-10, **options)
    times = [0, 0.5, 1, 2, 3, 4, 5]
    compact = mol.solve(GranularChannel(params), times, method=method, **fragile)
    assert compact.success and compact.info["restarts"], compact.message
    with monkeypatch.context() as m:
        dense_template(m)
        dense = mol.solve(GranularChannel(params), times, method=method, **fragile)
    assert dense.info["restarts"] == compact.info["restarts"]
    np.testing.assert_array_equal(compact.u_final, dense.u_final)


class _BandedDecay(mol.SemiDiscreteSystem):
    """``du/dt = -A u - u^3 / 10``, ``A`` diagonally dominant on a pattern
    that leaves entries of its band out (their band places stay zero)."""

    def __init__(self, n=10, lower=3, upper=2):
        rng = np.random.default_rng(7)
        keep = (rng.random((n, n)) < 0.2) | np.eye(n, dtype=bool)
        self.n, self.pattern = n, banded_pattern(n, lower, upper, keep)
        p = self.pattern
        self.diag = p.indices == p.cols
        self.a = np.where(self.diag, 3.0, 0.4 * rng.standard_normal(p.nnz))
        self.matrix = p.to_csc(self.a).tocsr()

    def rhs(self, t, u):
        return -(self.matrix @ u) - 0.1 * u ** 3

    def jacobian(self, t, u):
        values = -self.a.copy()
        values[self.diag] -= 0.3 * u ** 2
        return values

    def initial_state(self):
        return np.linspace(-1.0, 1.0, self.n)


def dense_ida_solve(n):
    """A separate solve through scikit-sundae itself, with its dense solver
    and a full ``n x n`` Jacobian: ``y' = -M y``."""
    import sksundae

    m = 3.0 * np.eye(n) + 0.2 * np.cos(np.add.outer(np.arange(n), 2 * np.arange(n)))

    def resfn(t, y, yp, res):
        res[:] = yp + m @ y

    def jacfn(t, y, yp, res, cj, jj):
        jj[:, :] = m + cj * np.eye(n)

    solver = sksundae.ida.IDA(resfn, linsolver="dense", jacfn=jacfn, rtol=1e-8, atol=1e-12)
    y0 = np.ones(n)
    return solver.solve(np.array([0.0, 1.0]), y0, -m @ y0).y[-1]


@pytest.mark.parametrize("method, options", [("ida", {}), ("cvode", {"jacobian": "saved"})])
def test_a_solve_of_the_same_size_inside_a_run_keeps_its_own_array(method, options,
                                                                   monkeypatch):
    # an observer that solves another problem of as many unknowns through
    # scikit-sundae, with a dense solver (whose first start allocates an
    # n x n array): that solve gets numpy's array, not the run's band, and
    # neither disturbs the other
    system = _BandedDecay()
    alone = dense_ida_solve(system.n)

    class Nested:
        def __init__(self):
            self.got = []

        def on_output(self, t, u, observables):
            self.got.append(dense_ida_solve(system.n))

    def run():
        nested = Nested()
        sol = mol.solve(_BandedDecay(), np.linspace(0.0, 2.0, 4), method=method,
                        linear_solver="band", observers=[nested], **options)
        return sol, nested.got

    dense_ida_solve(system.n)       # both libraries' modules behind the proxy
    mol.solve(_BandedDecay(), [0.0, 0.1], method="ida", linear_solver="band")
    mol.solve(_BandedDecay(), [0.0, 0.1], method="cvode", linear_solver="band",
              jacobian="saved")
    compact, inside = run()
    with monkeypatch.context() as m:
        dense_template(m)
        dense, _ = run()
    assert compact.success and len(inside) == 4
    for got in inside:
        np.testing.assert_array_equal(got, alone)
    np.testing.assert_array_equal(compact.u_final, dense.u_final)
    assert compact.stats.n_steps == dense.stats.n_steps


def test_band_max_bytes_counts_cvodes_saved_copy_of_the_band():
    # CVODE keeps a copy of its band matrix (2 l + u + 1 values a column) for
    # the Jacobian it reuses, IDA none: at a bound that holds IDA's band,
    # its LU and the compact band, CVODE's band is refused, with what it needs
    system = GranularChannel(ChannelParams(28.0))
    n, (lower, upper) = system.n, system.pattern.bandwidths()
    ida_bytes = 8 * n * (3 * lower + 2 * upper + 2)
    cvode_bytes = ida_bytes + 8 * n * (2 * lower + upper + 1)
    assert sundials.direct_band_bytes(n, lower, upper) == ida_bytes
    assert sundials.direct_band_bytes(n, lower, upper, saved_copy=True) == cvode_bytes
    times = [0.0, 0.01]
    sol = mol.solve(system, times, method="ida", linear_solver="band", band_max_bytes=ida_bytes)
    assert sol.success
    with pytest.raises(mol.UnknownOptionError, match=f"needs {cvode_bytes / 1e6:.4g} MB"):
        mol.solve(system, times, method="cvode", jacobian="saved", linear_solver="band",
                  band_max_bytes=cvode_bytes - 1)
    sol = mol.solve(system, times, method="cvode", jacobian="saved", linear_solver="band",
                    band_max_bytes=cvode_bytes)
    assert sol.success and sol.info["linear_solver"].startswith("band (")
    # auto: the band where it fits, SuperLU_MT where only IDA's would
    auto = mol.solve(system, times, method="cvode", jacobian="saved", band_max_bytes=ida_bytes)
    assert auto.info["linear_solver"].startswith("sparse (")
