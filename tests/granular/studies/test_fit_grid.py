"""The fit's grid, chosen against the data's sigma from the error model:
the cheapest refinement of the default grid predicted within 0.2 sigma of
the PDE at every point; the scene's grid kept (and the reason said) where
the error model does not apply."""
from __future__ import annotations

import json

import pytest

from problems.granular import fit
from problems.granular.app import error_model
from problems.granular.studies.fit import prepare
from problems.granular.studies.fit_grid import SPACE_FRACTION, choose_grid

Q28 = 3.0          # a flow rate at 28 deg, model units (the choice scales with sigma / Q)


def _data(tmp_path, rows, header="theta,Q,sigma"):
    path = tmp_path / "data.csv"
    path.write_text(header + "\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows))
    return path


def _predicted_q(factor):
    """The error model's distance to the PDE of Q at 28 deg (relative)."""
    entry = error_model.table()["28"]
    return entry["space"][factor]["Q"] + entry["uncertainty"]["Q"]


@pytest.mark.parametrize("factor", [0.5, 0.7, 1.0])
def test_the_cheapest_refinement_within_the_fraction_of_sigma_is_chosen(tmp_path, factor):
    # sigma just large enough for `factor`: it is chosen; a little smaller: a finer one
    at_edge = _predicted_q(factor) * Q28 / SPACE_FRACTION
    for sigma, expect_finer in ((at_edge * 1.001, False), (at_edge * 0.999, True)):
        _, model, *_ = prepare(_data(tmp_path, [(28.0, Q28, sigma)]), ("mu_w",))
        choice = model.grid_choice
        assert choice["met"] is True
        chosen = choice["refine"]
        assert (chosen > factor) is expect_finer, (sigma, choice)
        assert choice["predicted_space_over_sigma_max"] <= SPACE_FRACTION
        # every cheaper refinement is predicted above the fraction
        for f in error_model.FACTORS:
            if f < chosen:
                assert choice["predicted_by_refinement"][f"{f:g}"] > SPACE_FRACTION


def test_the_runs_are_built_on_the_chosen_grid(tmp_path):
    data = _data(tmp_path, [(28.0, Q28, 0.01 * Q28)])
    _, chosen, *_ = prepare(data, ("mu_w",))
    assert chosen.grid_choice["refine"] == 1.4
    _, given, *_ = prepare(data, ("mu_w",), refine=1.4)
    assert given.grid_choice["refine"] is None
    assert "--refine" in given.grid_choice["why_not"]
    a, b = chosen.groups[0][0].channel, given.groups[0][0].channel
    assert (a.cells_y, a.cells_z) == (b.cells_y, b.cells_z)
    _, default, *_ = prepare(data, ("mu_w",), refine=1.0)
    c = default.groups[0][0].channel
    assert a.cells_y * a.cells_z > 1.5 * c.cells_y * c.cells_z


def test_out_of_reach_the_nearest_grid_is_taken_and_not_called_met(tmp_path):
    tiny = 0.05 * _predicted_q(2.0) * Q28         # far below any grid's distance
    _, model, *_ = prepare(_data(tmp_path, [(28.0, Q28, tiny)]), ("mu_w",))
    choice = model.grid_choice
    by = {float(k): v for k, v in choice["predicted_by_refinement"].items()}
    assert choice["met"] is False
    assert choice["refine"] == min(by, key=by.get)
    assert choice["predicted_space_over_sigma_max"] > SPACE_FRACTION


@pytest.mark.parametrize("settings, rows, header, words", [
    ({"grid": (4, 12)}, [(28.0, Q28, 0.03)], "theta,Q,sigma", "--grid"),
    ({"mu_s": 0.4}, [(28.0, Q28, 0.03)], "theta,Q,sigma", "--mu-s"),
    ({"t_end": 300.0}, [(28.0, Q28, 0.03)], "theta,Q,sigma", "t <= 200"),
    ({}, [(25.0, Q28, 0.03)], "theta,Q,sigma", "theta = 25"),
    ({}, [(28.0, Q28, 0.03, 60.0)], "theta,Q,sigma,W", "width"),
])
def test_where_the_error_model_does_not_apply_the_grid_is_kept_and_why_said(
        tmp_path, settings, rows, header, words):
    _, model, *_ = prepare(_data(tmp_path, rows, header), ("mu_w",), **settings)
    choice = model.grid_choice
    assert choice["refine"] is None and words in choice["why_not"], choice


def test_a_fitted_coefficient_may_differ_from_the_default(tmp_path):
    data = _data(tmp_path, [(28.0, Q28, 0.01 * Q28)])
    _, model, *_ = prepare(data, ("mu_w", "mu_s"), start={"mu_w": 0.3, "mu_s": 0.4},
                           bounds={"mu_w": (0.2, 0.4), "mu_s": (0.35, 0.45)})
    assert model.grid_choice["refine"] == 1.4


def test_a_fit_says_and_records_its_grid(tmp_path, capsys):
    # a wide sigma: the coarsest refinement (0.5) is enough, so the fit is quick
    sigma = 1.5 * _predicted_q(0.5) * Q28 / SPACE_FRACTION
    data = _data(tmp_path, [(28.0, Q28, sigma)])
    out = tmp_path / "fit"
    fit(data, ["mu_w"], bounds={"mu_w": (0.15, 0.35)}, t_end=20.0, out=out,
        max_evaluations=2, progress=True)
    record = json.loads((out / "fit.json").read_text())
    grid = record["solver"]["grid"]
    assert grid["refine"] == 0.5 and grid["met"] is True
    _, coarse, *_ = prepare(data, ("mu_w",), t_end=20.0, bounds={"mu_w": (0.15, 0.35)},
                            refine=0.5)
    c = coarse.groups[0][0].channel
    assert record["inputs"]["grids"][0]["cells"] == [c.cells_y, c.cells_z]
    said = capsys.readouterr().err
    assert f"grid: the default refined by 0.5 ({c.cells_y}x{c.cells_z} cells), chosen" in said


def test_time_series_points_before_t1_are_counted(tmp_path):
    rows = [(28.0, 0.5, 0.1, 0.2, 0.05), (28.0, 5.0, 1.5, 4.0, 0.05)]
    _, model, *_ = prepare(_data(tmp_path, rows, "theta,t,Vs,Q,sigma"), ("mu_w",), t_end=5.0)
    assert model.grid_choice["points_before_t1"] == 2      # Vs and Q of the row at t = 0.5
    assert model.grid_choice["refine"] is not None
