"""``granular-flow reproduce --quick``: every figure and its data file, and
the paper's claims that must hold in the model."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from problems.granular.cli import main
from problems.granular.model.params import TIME_UNIT_S
from problems.granular.studies.reproduce import (FIG2A_TIMES, FIG3_ANGLES, FIG4_ANGLES, FIG5,
                                                 tail_depths)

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


# ------------------------------------------------ the paper's answers, from the data
#: The model's constants (docs/model.md, the paper's): W = 19 d, mu_s = tan 20.9
#: deg, mu_w = tan 13.1 deg.
WIDTH, MU_S, MU_W = 19.0, math.tan(math.radians(20.9)), math.tan(math.radians(13.1))
#: The CSV files print 7 significant digits: a decrease below 2e-6 of the
#: maximum is the rounding of two neighbours (each within 5e-7).
PRINTED_DROP = 2e-6


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _by_angle(rows, *keys):
    out = {}
    for r in rows:
        out.setdefault(float(r["angle_deg"]), []).append([float(r[k]) for k in keys])
    return {a: np.array(v).T for a, v in out.items()}


def _critical_depth(angle):
    """z_c = W (tan(theta) - mu_s) / mu_w, the width-averaged estimate."""
    return WIDTH * (math.tan(math.radians(angle)) - MU_S) / MU_W


def test_the_critical_depth_estimate_is_the_models():
    # docs/model.md: about 12 d at 28 deg and 20 d at 32.15 deg
    assert _critical_depth(28.0) == pytest.approx(12.0, abs=0.5)
    assert _critical_depth(32.15) == pytest.approx(20.0, abs=0.5)


def test_vs_and_q_increase_saturate_and_accelerate_more_at_higher_angles(quick):
    """Fig. 3 data: Vs and Q never decrease; at 26.1 deg the steady state is
    reached by t ~ 150-200 (they change by less than 1 % from t = 150 to 200,
    measured 0.07 % and 0.09 %); the acceleration Vs(1) / 1 grows with the
    angle, and so does the distance from the steady state at t = 150..200
    (the steady state comes later)."""
    series = _by_angle(_rows(quick / "fig3_Vs_Q.csv"), "t", "Vs", "Q")
    angles = sorted(series)
    assert angles == sorted(FIG3_ANGLES)
    accel, late = [], []
    for a in angles:
        t, vs, q = series[a]
        assert t[0] == 0 and vs[0] == q[0] == 0 and t[-1] == 200
        for x in (vs, q):
            assert np.min(np.diff(x)) >= -PRINTED_DROP * x.max(), a
        accel.append(vs[np.argmin(np.abs(t - 1.0))])
        i150 = np.argmin(np.abs(t - 150.0))
        late.append(abs(vs[-1] / vs[i150] - 1))
        if a == 26.1:
            assert late[-1] < 0.01 and abs(q[-1] / q[i150] - 1) < 0.01
    assert np.all(np.diff(accel) > 0), accel
    assert np.all(np.diff(late) > 0), late


def test_a_finite_layer_flows_at_once_and_the_profile_is_not_exponential(quick):
    """Fig. 4 data: <h> > 1 d at the first output (t = 0.05: a finite layer,
    not a creeping pile; measured 1.9 to 4.1 d), <h>/lambda > 1 wherever
    lambda is fitted (1 for a purely exponential profile; measured >= 2.5), and
    <h> at t = 0.5 at 28 deg within 5 % of the 2.72 d of the independent
    implementation of docs/model.md (0.5 d grid, delta 3e-6; its spread with
    delta alone is 2 %, and this grid is 1 d: measured 2.79, 2.5 % above)."""
    series = _by_angle(_rows(quick / "fig4_h_lambda.csv"), "t", "h", "lambda")
    assert set(series) == set(FIG4_ANGLES)
    for a, (t, h, lam) in series.items():
        assert t[1] > 0 and h[1] > 1.0, (a, h[1])
        fitted = np.isfinite(lam) & (t > 0)
        assert fitted.sum() > 0.9 * (t.size - 1)
        assert np.all(h[fitted] / lam[fitted] > 1), a
    t, h, _ = series[28.0]
    assert h[np.argmin(np.abs(t - 0.5))] == pytest.approx(2.72, rel=0.05)


def test_the_velocity_vanishes_at_a_finite_depth(quick):
    """Fig. 2 data: every wall profile falls below 1e-5 of its surface value
    well above the bottom of the pile (no exponential tail down to H).  Below
    that the creep of the regularised model remains (about 6e-8 at the bottom,
    delta = 1e-7), which is 1e-6 of the earliest profile's surface value."""
    for name in ("fig2a_wall_profiles", "fig2b_wall_profiles", "fig2c_wall_profiles"):
        rows = _rows(quick / f"{name}.csv")
        for t in sorted({float(r["t"]) for r in rows} - {0.0}):
            z = np.array([float(r["z"]) for r in rows if float(r["t"]) == t])
            w = np.array([float(r["V_wall"]) for r in rows if float(r["t"]) == t])
            still = w < 1e-5 * w.max()
            assert still.any(), (name, t)
            assert z[still].min() < z.max() - 5.0, (name, t, z[still].min())


def test_the_frontier_is_symmetric_deepens_and_lies_below_the_critical_depth(quick):
    """Fig. 5 data at 26.1 deg: the flowing/static frontier is symmetric in y
    (known answer 5), deepens with time (apparent erosion), and at t = 200 its
    deepest point lies at or below z_c (the width-averaged force balance: where
    the whole width is static the stress ratio tan(theta) - mu_w z / W is at
    most mu_s)."""
    rows = _rows(quick / "fig5_frontier.csv")
    times = sorted({float(r["t"]) for r in rows})
    assert times == list(FIG5[1])
    deepest = []
    for t in times:
        front = {float(r["y"]): float(r["z_front"]) for r in rows if float(r["t"]) == t}
        assert all(front[-y] == pytest.approx(z, abs=1e-9) for y, z in front.items())
        deepest.append(max(front.values()))
    assert np.all(np.diff(deepest) > 0), deepest
    assert deepest[-1] >= _critical_depth(FIG5[0]), (deepest[-1], _critical_depth(FIG5[0]))


def test_every_claim_is_reported(quick):
    items = json.loads((quick / "reproduce.json").read_text())["claims"]
    text = (quick / "paper_claims.md").read_text()
    assert len(items) == 8 and all(item["numbers"] for item in items)
    assert "| 5 | <h> increases with time |" in text


def test_finite_depth_helper():
    z = np.arange(5) + 0.5
    w = np.array([1.0, 0.5, 0.1, 0.0, 0.0])
    assert tail_depths(w, z, 1.0, 0.3) == pytest.approx(1.5 + 0.5)   # between rows 1 and 2
    assert np.isnan(tail_depths(np.ones(5), z, 1.0, 0.5))
