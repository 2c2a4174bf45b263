"""``granular-flow reproduce --quick``: every figure and its data file, and
the paper's claims that must hold in the model."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from problems.granular.cli import main
from problems.granular.model.params import TIME_UNIT_S
from problems.granular.studies.reproduce import FIG2A_TIMES, FIG3_ANGLES, tail_depths

FIGURES = ("fig2a_wall_profiles", "fig2b_wall_profiles", "fig2c_wall_profiles", "fig3_Vs_Q",
           "fig4_h_lambda", "fig5_field")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "reproduce"
    assert main(["reproduce", "--quick", "--quiet", "--out", str(out)]) == 0
    return out


def test_every_figure_has_its_data(quick):
    names = {p.name for p in quick.iterdir()}
    for fig in FIGURES:
        assert f"{fig}.png" in names and f"{fig}.csv" in names
    assert {"paper_claims.md", "reproduce.json", "fig5_frontier.csv"} <= names
    rows = list(csv.DictReader(open(quick / "fig2a_wall_profiles.csv")))
    times = sorted({float(r["t"]) for r in rows})
    assert len(times) == 61 and times[-1] * TIME_UNIT_S == pytest.approx(1.8, rel=1e-5)
    assert np.allclose(times, FIG2A_TIMES, rtol=1e-5)
    # SI columns are the dimensionless ones converted.
    r = rows[-1]
    assert float(r["t_s"]) == pytest.approx(float(r["t"]) * TIME_UNIT_S, rel=1e-5)
    fig3 = list(csv.DictReader(open(quick / "fig3_Vs_Q.csv")))
    assert {float(r["angle_deg"]) for r in fig3} == set(FIG3_ANGLES)
    assert max(float(r["t"]) for r in fig3) == 200


def test_claims_that_must_hold_in_the_model(quick):
    items = json.loads((quick / "reproduce.json").read_text())["claims"]
    text = (quick / "paper_claims.md").read_text()
    # Increase and saturation, higher acceleration and later steady state at a
    # higher angle, a finite layer at once, a finite depth without a tail,
    # a non-exponential profile, the frontier below z_c: model properties.
    for j in (1, 2, 3, 4, 6, 7, 8):
        assert items[j - 1]["holds"], items[j - 1]
    # <h> increasing is reported either way (at high angles it overshoots).
    assert len(items) == 8 and "| 5 | <h> increases with time |" in text


def test_finite_depth_helper():
    z = np.arange(5) + 0.5
    w = np.array([1.0, 0.5, 0.1, 0.0, 0.0])
    assert tail_depths(w, z, 1.0, 0.3) == pytest.approx(1.5 + 0.5)   # between rows 1 and 2
    assert np.isnan(tail_depths(np.ones(5), z, 1.0, 0.5))
