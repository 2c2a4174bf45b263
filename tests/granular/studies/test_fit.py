"""The fit recovers the parameters the synthetic data were made with: steady
Q(theta) at the paper's seven angles (mu_w), time series Vs(t), Q(t) (mu_w
and mu_s), its 68 % intervals cover the truth as often as they should, and a
start 20 % off converges in few iterations.  Tiny grid (4 x 12 cells), t_end
100 (Q there is the model's value at t_end, not yet steady on that grid:
the fit compares like with like)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from problems.granular import fit
from problems.granular.studies.fit_report import covariance, identifiability

from .fit_synthetic import (PAPER_ANGLES, TINY, series, steady_q, write_series,
                            write_steady)

MU_W = 0.25
BOUNDS = {"mu_w": (0.15, 0.35)}


@pytest.fixture(scope="module")
def seven(tmp_path_factory):
    """Q at the paper's seven angles at mu_w = 0.25."""
    tmp = tmp_path_factory.mktemp("seven")
    return tmp, steady_q(tmp, {"mu_w": MU_W}, bounds=BOUNDS)


def test_noise_free_steady_q_recovers_mu_w_to_the_solver_error(seven):
    tmp, q = seven
    data = write_steady(tmp / "exact.csv", PAPER_ANGLES, q)
    result = fit(data, ["mu_w"], bounds=BOUNDS, start={"mu_w": 0.23}, **TINY)
    est = result.parameters["mu_w"]
    # exact data: the estimate sits within a small fraction of its own error
    assert abs(est["value"] - MU_W) < 0.1 * est["std_error"], est
    assert 0 < est["std_error"] < 0.01
    assert result.chi2 < 0.01 * result.dof
    solver = result.record["solver"]
    assert solver["met"] and solver["time_error_over_sigma_max"] <= 0.1
    # the finite-difference step changed Q far above the solver's error
    assert solver["fd_step_change_over_solver_error_min"] > 10
    # the tiny grid is far from the PDE, and the record says so
    assert solver["space_error_over_sigma_max"] > 1 and solver["grid_within_sigma"] is False


def test_a_grid_far_from_the_pde_is_said_before_the_first_iteration(seven, capsys):
    tmp, q = seven
    data = write_steady(tmp / "exact.csv", PAPER_ANGLES, q)
    result = fit(data, ["mu_w"], bounds=BOUNDS, start={"mu_w": 0.23}, progress=True, **TINY)
    said = capsys.readouterr().err.splitlines()
    space = result.record["solver"]["space_error_over_sigma_max"]
    warning = [k for k, line in enumerate(said) if line.startswith("warning: the grid is")]
    first = next(k for k, line in enumerate(said) if "iteration 1:" in line)
    assert len(warning) == 1 and warning[0] < first, said
    assert f"~ {space:.2g} sigma from the PDE" in said[warning[0]]


def test_noisy_steady_q_recovers_mu_w_within_three_std_errors(seven):
    tmp, q = seven
    data = write_steady(tmp / "noisy.csv", PAPER_ANGLES, q, rng=np.random.default_rng(3))
    result = fit(data, ["mu_w"], bounds=BOUNDS, **TINY)
    est = result.parameters["mu_w"]
    assert abs(est["value"] - MU_W) < 3 * est["std_error"], est
    assert result.record["identifiability"]["identifiable"]
    # a chi2 consistent with its degrees of freedom (99.9 % two-sided)
    from scipy.stats import chi2
    assert chi2.ppf(5e-4, result.dof) < result.chi2 < chi2.ppf(1 - 5e-4, result.dof)


def test_a_start_twenty_percent_off_converges_in_few_iterations(seven):
    tmp, q = seven
    data = write_steady(tmp / "exact.csv", PAPER_ANGLES, q)
    result = fit(data, ["mu_w"], bounds=BOUNDS, start={"mu_w": 1.2 * MU_W}, **TINY)
    assert result.record["converged"]
    assert abs(result.x[0] - MU_W) < 0.1 * result.std_error[0]
    assert 2 <= result.iterations <= 12, result.record["history"]
    assert result.record["iterations"] == len(result.record["history"]) == result.iterations


def test_mu_w_and_mu_s_from_vs_and_q_time_series(tmp_path):
    truth = {"mu_w": MU_W, "mu_s": 0.38}
    bounds = {"mu_w": (0.15, 0.35), "mu_s": (0.33, 0.42)}
    rows = series(tmp_path, truth, (28.0, 31.2), (5, 10, 20, 40, 60), bounds=bounds,
                  t_end=60.0)
    data = write_series(tmp_path / "series.csv", rows, rng=np.random.default_rng(1))
    result = fit(data, list(truth), bounds=bounds, start={"mu_w": 0.22, "mu_s": 0.36},
                 **{**TINY, "t_end": 60.0})
    for name, value in truth.items():
        est = result.parameters[name]
        assert abs(est["value"] - value) < 3 * est["std_error"], (name, est)
        assert est["std_error"] < 0.05 * value
    assert np.allclose(np.diag(result.correlation), 1.0)
    assert result.covariance.shape == (2, 2)


def test_the_68_percent_interval_covers_the_truth_as_often_as_it_should(tmp_path):
    """Real fits (not a linearisation) of 20 seeded noise draws on two
    angles; the count inside +-1 std_error is binomial(20, 0.683)."""
    angles, draws = (28.85, 31.2), 20
    settings = {**TINY, "t_end": 60.0}
    q = steady_q(tmp_path, {"mu_w": MU_W}, angles=angles, bounds=BOUNDS, t_end=60.0)
    inside = 0
    for seed in range(draws):
        data = write_steady(tmp_path / f"draw{seed}.csv", angles, q,
                            rng=np.random.default_rng(100 + seed))
        result = fit(data, ["mu_w"], bounds=BOUNDS, **settings)
        inside += abs(result.x[0] - MU_W) <= result.std_error[0]
    low, high = binom.interval(0.99, draws, 0.6827)
    print(f"coverage: {inside} of {draws} inside +-1 std_error (99 % range {low:g} to {high:g})")
    assert low <= inside <= high, f"{inside} of {draws} inside"


def test_collinear_columns_are_reported_as_not_told_apart():
    rng = np.random.default_rng(0)
    a = rng.normal(size=20)
    jac = np.column_stack([a, 2 * a + 1e-6 * rng.normal(size=20), rng.normal(size=20)])
    cov, s, vt = covariance(jac, 20.0, 17, weighted=True)
    std = np.sqrt(np.diag(cov))
    found = identifiability(("mu_s", "mu_2", "I0"), cov / np.outer(std, std), s, vt, 0.95, 1e8)
    assert [p["params"] for p in found["correlated_pairs"]] == [["mu_s", "mu_2"]]
    assert found["near_singular"] and not found["identifiable"]
    combo = found["least_determined_combination"]
    assert abs(combo["I0"]) < 1e-3 and abs(abs(combo["mu_s"]) - abs(combo["mu_2"])) < 1e-3


def test_steady_q_alone_does_not_tell_mu_2_and_i0_apart(tmp_path):
    """The Jacobian of steady Q at six angles (26.1 to 31.2 deg) in (mu_s,
    mu_2, I0), sigma 1 % of Q: mu_2 and I0 are reported as not told apart."""
    from problems.granular.studies.fit import prepare

    angles = PAPER_ANGLES[:-1]
    (tmp_path / "t.csv").write_text("theta,Q,sigma\n" + "".join(f"{a},1,1\n" for a in angles))
    names = ("mu_s", "mu_2", "I0")
    bounds = {"mu_s": (0.35, 0.40), "mu_2": (0.62, 0.70), "I0": (0.2, 0.35)}
    _, model, x0, _, _ = prepare(tmp_path / "t.csv", names, bounds=bounds, **TINY)
    h = 1e-3
    f0, *fs = model.predict([x0] + [x0 + np.eye(3)[j] * h * x0[j] for j in range(3)])
    jac = np.column_stack([(f - f0) / (h * x0[j]) for j, f in enumerate(fs)]) / (0.01 * f0)[:, None]
    cov, s, vt = covariance(jac, 1.0, len(f0) - 3, weighted=True)
    std = np.sqrt(np.diag(cov))
    found = identifiability(names, cov / np.outer(std, std), s, vt, 0.95, 1e8)
    assert [p["params"] for p in found["correlated_pairs"]] == [["mu_2", "I0"]], found
    assert not found["identifiable"]
    # mu_s itself is well determined by where the flow rate rises
    assert std[0] < 0.01 * x0[0]


def test_runs_through_a_process_pool_give_the_serial_fit(tmp_path):
    """Any concurrent.futures.Executor evaluates the runs (here a spawned
    process pool, as --jobs builds it): the same fit as in this process."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    angles = (28.85, 31.2)
    q = steady_q(tmp_path, {"mu_w": MU_W}, angles=angles, bounds=BOUNDS, t_end=60.0)
    data = write_steady(tmp_path / "d.csv", angles, q, rng=np.random.default_rng(5))
    settings = {**TINY, "t_end": 60.0}
    serial = fit(data, ["mu_w"], bounds=BOUNDS, **settings)
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        pooled = fit(data, ["mu_w"], bounds=BOUNDS, executor=pool, **settings)
    assert pooled.parameters == serial.parameters
    assert pooled.iterations == serial.iterations
