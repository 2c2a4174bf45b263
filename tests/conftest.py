from __future__ import annotations

import math

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.solver_tuning import tuned

#: Output times of the backend-agreement tests (sqrt(d/g)).
AGREE_TIMES = [0, 0.5, 1, 2, 5, 10, 20, 30]


@pytest.fixture(autouse=True)
def _strict_floats():
    """Floating-point warnings in the model are errors (py-pde's practice)."""
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        yield


@pytest.fixture(scope="module")
def dask_cluster():
    """A dask ``LocalCluster`` of two worker processes of one thread each (a
    run redirects its process's output into its solver.log), closed at the
    end of the module."""
    import distributed

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
    try:
        yield cluster
    finally:
        cluster.close()


def fit_order(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def coarse(angle, **kw) -> ChannelParams:
    """The scene at ``angle`` on a coarse grid: 10 cells across the half
    channel (0.95 d), 1 d in depth."""
    p = ChannelParams(angle, **kw)
    return p.with_(ny=kw.get("ny", 10), nz=kw.get("nz", int(math.ceil(p.H))))


def max_rel_error(sol, ref, key) -> float:
    """Largest relative difference of observable ``key`` over the output
    times after the first (where both start from rest)."""
    return float(np.max(np.abs(sol[key][1:] - ref[key][1:]) / np.abs(ref[key][1:])))


def flowing_state(params, t=2.0, rtol=1e-9, atol=1e-13) -> np.ndarray:
    """The ODE-form cell field reached at ``t`` from rest (a tight CVODE run)."""
    sol = mol.solve(GranularChannel(params), [0.0, t], rtol=rtol, atol=atol, keep_fields=True,
                    **tuned("cvode"))
    assert sol.success, sol.message
    return sol.fields[-1]


@pytest.fixture(scope="session")
def references():
    """Tight CVODE references (rtol 1e-10) of the ODE form on the coarse grid
    at two angles, at :data:`AGREE_TIMES`."""
    out = {}
    for angle in (26.1, 31.2):
        sol = mol.solve(GranularChannel(coarse(angle)), AGREE_TIMES, rtol=1e-10, atol=1e-14,
                        **tuned("cvode"))
        assert sol.success, sol.message
        out[angle] = sol
    return out


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a test that takes minutes (deselect with -m 'not slow')")
