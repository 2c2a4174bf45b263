"""The default run against the converged solution of the PDE (space, time
and regularisation together), stored in ``problems/granular/data/converged.json``
by ``scripts/converged_solution.py``."""
from __future__ import annotations

import json
from importlib import resources

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.solver_tuning import DEFAULT_ATOL, DEFAULT_BACKEND, DEFAULT_RTOL


def _converged():
    return json.loads(resources.files("problems.granular").joinpath("data/converged.json").read_text())


def _worst(params, method, rtol, atol, since=1.0):
    data = _converged()
    ref, times = data["angles"]["28"], np.array(data["t"])
    system = GranularChannel(params)
    system.select_observables(["Vs", "Q"])
    sol = mol.solve(system, list(times), method=method, rtol=rtol, atol=atol)
    assert sol.success, sol.message
    sel = times >= since
    err = {k: np.abs(np.asarray(sol[k])[sel] / np.asarray(ref[k])[sel] - 1).max() for k in ("Vs", "Q")}
    unc = {k: (np.asarray(ref[f"{k}_uncertainty"])[sel] / np.abs(np.asarray(ref[k])[sel])).max()
           for k in ("Vs", "Q")}
    return err, unc


def test_the_default_run_is_within_half_a_percent_of_the_converged_solution():
    err, unc = _worst(ChannelParams(28.0), DEFAULT_BACKEND, DEFAULT_RTOL, DEFAULT_ATOL)
    assert max(unc.values()) < 1.5e-3, unc          # the reference is sharp enough to tell
    assert err["Vs"] < 5e-3 and err["Q"] < 5e-3, err


def test_the_former_uniform_half_d_grid_misses_it():
    """The check can fail: the uniform 0.5 d grid is 1-2 % off in Q."""
    err, _ = _worst(ChannelParams(28.0, ny=19, nz=70), "cvode", 1e-6, 1e-10)
    assert err["Q"] > 1e-2, err
