"""The study's comparison at equal error, on synthetic rows with known power
laws: the time ratio, the step ratio and the cost per step, and "n/a" for a
counter a backend does not report."""
from __future__ import annotations

import json
from types import SimpleNamespace

import pytest

from mol.accuracy import WorkPoint
from problems.granular.studies import equal_error as eq
from problems.granular.studies.study import COUNTERS, GridEntry, StudyRow
from problems.granular.studies.study_report import markdown_table, summarise

GRID = GridEntry(spec="x1", params=SimpleNamespace(cells_y=4, cells_z=20), unknowns=80,
                 reference=None, space={"Vs": 1e-5, "Q": 1e-5})


def row(method, setting, steps, error, ms_per_step, status="ok", counters=None):
    """A run with total error ``error`` in Vs and Q and solve time
    ``steps * ms_per_step``."""
    point = WorkPoint(method=method, setting=setting,
                      errors={k: {"max_rel": error, "rms_rel": error} for k in ("Vs", "Q")},
                      seconds=steps * ms_per_step * 1e-3, setup_seconds=0.0, repeats=1,
                      steps=steps, rhs_evals=2 * steps, jac_evals=steps // 10, status=status,
                      info={"counters": counters or {}})
    return StudyRow(grid=GRID, point=point, total={"Vs": error, "Q": error})


def synthetic():
    """IDA: error 1e-2 (n / 100)^-2 at 1 ms a step; a worse adaptive curve
    (CVODE, twice the steps for the same error); BDF2: error
    4e-2 (n / 500)^-2 at 5 ms a step; and a failed BDF2 run, left out."""
    rows = []
    for k, n in enumerate((100, 200, 400, 800)):
        rows.append(row("ida", f"rtol=1e-0{3 + k}", n, 1e-2 * (n / 100) ** -2, 1.0))
        rows.append(row("cvode", f"rtol=1e-0{3 + k}", 2 * n, 1e-2 * (n / 100) ** -2, 1.0))
    for dt, n in zip((0.4, 0.2, 0.1, 0.05), (500, 1000, 2000, 4000)):
        rows.append(row("bdf2", f"dt={dt:g}", n, 4e-2 * (n / 500) ** -2, 5.0))
    rows.append(row("bdf2", "dt=0.8", 10, 1e-9, 5.0, status="failed at t = 0"))
    return rows


def test_ratios_at_equal_error_follow_the_power_laws():
    res = eq.equal_error(synthetic(), 1e-3, "Vs")
    # IDA reaches 1e-3 at n = 100 sqrt(10) steps, BDF2 at 500 sqrt(40)
    ida, bdf2 = 100 * 10 ** 0.5, 500 * 40 ** 0.5
    assert res["steps"]["adaptive"].cost == pytest.approx(ida, rel=1e-12)
    assert res["steps"]["fixed-step"].cost == pytest.approx(bdf2, rel=1e-12)
    assert res["steps"]["adaptive"].method == "ida"           # CVODE takes twice the steps
    assert res["seconds"]["fixed-step"].method == "bdf2"
    assert res["seconds"]["adaptive"].cost == pytest.approx(ida * 1e-3, rel=1e-12)
    assert res["steps"]["ratio"] == {"value": pytest.approx(10.0, rel=1e-12), "how": "about"}
    # time ratio = step ratio (10) x cost per step (5 ms / 1 ms)
    assert res["seconds"]["ratio"]["value"] == pytest.approx(50.0, rel=1e-12)
    assert res["per_step"]["ratio"] == pytest.approx(5.0, rel=1e-12)
    assert res["per_step"]["adaptive"] == pytest.approx(1e-3, rel=1e-12)


def test_a_loosest_run_within_the_target_bounds_the_ratio():
    res = eq.equal_error(synthetic(), 2e-2, "Q")
    # IDA's loosest run (1e-2) is already within 2e-2: 100 steps at most, so
    # the ratio over it is a lower bound; BDF2 crosses at 500 sqrt(2)
    assert res["steps"]["adaptive"].bound and res["steps"]["adaptive"].cost == 100
    assert res["steps"]["ratio"]["how"] == "at least"
    assert res["steps"]["ratio"]["value"] == pytest.approx(5 * 2 ** 0.5, rel=1e-12)
    assert eq.ratio_text(res["steps"]["ratio"]) == ">= 7.07"
    # below BDF2's errors only IDA reaches it; below every error nobody does
    only_ida = eq.equal_error(synthetic(), 3e-4, "Vs")
    assert eq.verdict(only_ida, "x") == "At equal x: no fixed-step run reaches it."
    nobody = eq.equal_error(synthetic(), 1e-6, "Vs")
    assert nobody["seconds"]["fixed-step"] is None and nobody["steps"]["adaptive"] is None
    assert eq.verdict(nobody, "x") == "At equal x: no run reaches it."


def test_the_summary_says_both_ratios():
    summary = summarise(synthetic(), {"Vs": 1e-6, "Q": 1e-6})
    record = summary["targets"]["0.001/Vs"]["equal_error"]
    assert record["steps"]["ratio_fixed_over_adaptive"]["value"] == pytest.approx(10.0)
    assert record["seconds"]["ratio_fixed_over_adaptive"]["value"] == pytest.approx(50.0)
    assert record["seconds_per_step_on_fastest"]["ratio"] == pytest.approx(5.0)
    line = next(x for x in summary["lines"] if x.startswith("| 0.001 | Vs | 0.316 s"))
    assert "| 50 |" in line and "| 10 |" in line and "1 / 5 ms (5)" in line
    assert summary["headline"]["equal_error"]["steps"]["ratio_fixed_over_adaptive"][
        "value"] == pytest.approx(10.0)
    assert ("fixed-step takes 50 times the time (bdf2 on x1, 15.8 s, against ida on x1, "
            "0.316 s) and 10 times the steps (bdf2 on x1, 3162 steps, against ida on x1, 316 "
            "steps); a step costs 5 ms on the fastest fixed-step curve and 1 ms on the fastest "
            "adaptive one (ratio 5)") in summary["headline_line"]


def test_a_counter_the_backend_does_not_report_is_na():
    counted = {name: 7 for name in COUNTERS}
    rows = [row("cvode", "rtol=1e-05", 200, 1e-4, 0.5,
                counters={**counted, "n_lin_setups": None, "n_nonlin_iters": None}),
            row("bdf2", "dt=0.1", 100, 1e-3, 4.0, counters=counted),
            StudyRow(grid=GRID, point=WorkPoint("cvode", "rtol=1e-06", {}, float("nan"),
                                                float("nan"), 0, None, 0, 0, "skipped"),
                     total={"Vs": float("nan"), "Q": float("nan")})]
    lines = markdown_table(rows).splitlines()
    cells = [[c.strip() for c in line.split("|")[1:-1]] for line in lines]
    head = cells[0]
    cvode, bdf2, skipped = (dict(zip(head, c)) for c in cells[2:])
    assert (cvode["lin set-ups"], cvode["Newton iters"], cvode["RHS"]) == ("n/a", "n/a", "7")
    assert (cvode["steps"], cvode["ms/step"]) == ("200", "0.5")
    assert (bdf2["lin set-ups"], bdf2["Newton iters"], bdf2["ms/step"]) == ("7", "7", "4")
    assert [skipped[h] for h in ("solve [s]", "steps", "ms/step", "RHS", "Jac", "lin set-ups",
                                 "Newton iters")] == ["n/a"] * 7
    assert all(c for line in cells for c in line)        # never an empty cell


def test_a_real_study_reports_the_step_ratio_of_time_integration_alone(tmp_path):
    """On one tiny grid, BDF2 at dt 0.1 and 0.05 brackets a time error of
    1e-3 in Vs (order 2: 1.6e-3 and about 4e-4), IDA at rtol 1e-5 is within it
    at its only run: the step ratio is at least fixed-step's interpolated steps
    over IDA's, and each family's cost per step is its runs' seconds / steps."""
    from problems.granular.cli import main

    out = tmp_path / "study"
    assert main(["study", "--angle", "28", "--out", str(out), "--cache", str(tmp_path / "c"),
                 "--methods", "ida", "--tolerances", "1e-5", "--fixed", "bdf2",
                 "--dts", "0.1", "0.05", "--repeats", "1", "--grids", "x1", "--quiet",
                 "--grid", "4x20", "--t-end", "10"]) == 0
    record = json.loads((out / "work_precision.json").read_text())
    points = {p["method"] + " " + p["setting"]: p for p in record["points"]}
    ida, coarse, fine = (points[k] for k in ("ida rtol=1e-05", "bdf2 dt=0.1", "bdf2 dt=0.05"))
    assert (coarse["steps"], fine["steps"]) == (100, 200)
    assert fine["errors"]["Vs"]["max_rel"] < 1e-3 < coarse["errors"]["Vs"]["max_rel"]
    same = record["summary"]["time_alone"]["0.001"]["equal_error"]
    steps = same["steps"]
    assert steps["adaptive"] == {"cost": ida["steps"], "method": "ida", "grid": "x1",
                                 "upper_bound": True}
    assert 100 < steps["fixed-step"]["cost"] < 200 and not steps["fixed-step"]["upper_bound"]
    assert steps["ratio_fixed_over_adaptive"]["how"] == "at least"
    assert steps["ratio_fixed_over_adaptive"]["value"] == pytest.approx(
        steps["fixed-step"]["cost"] / ida["steps"])
    per = same["seconds_per_step_on_fastest"]
    assert per["adaptive"] == pytest.approx(ida["seconds"] / ida["steps"])
    lo, hi = sorted(p["seconds"] / p["steps"] for p in (coarse, fine))
    assert lo <= per["fixed-step"] <= hi
    assert per["ratio"] == pytest.approx(per["fixed-step"] / per["adaptive"])
    text = (out / "work_precision.md").read_text()
    assert "At equal time error 0.001 in Vs, fixed-step takes" in text
    assert f"and >= {steps['ratio_fixed_over_adaptive']['value']:.3g} times the steps" in text


def test_the_committed_studies_give_the_documented_split():
    """docs/studies.md: "the fixed-step methods need 6 to 27 times the steps"
    and "a fixed-step step costs 0.6 to 1.4 times an adaptive one on the
    same grid", from the committed 28 and 31.2 deg studies' CSVs."""
    import re
    from pathlib import Path

    from problems.granular.studies.study_report import TARGETS

    root = Path(__file__).resolve().parents[3]
    steps, per_step = [], []
    for folder in ("study_28deg", "study_31.2deg"):
        rows = eq.rows_of_csv(root / "docs" / "accuracy" / folder / "work_precision.csv")
        for target in TARGETS:
            for key in ("Vs", "Q"):
                res = eq.equal_error(rows, target, key)
                if res["steps"]["ratio"]:
                    steps.append(res["steps"]["ratio"]["value"])
                t = res["seconds"]
                if res["per_step"]["ratio"] and t["adaptive"].grid == t["fixed-step"].grid:
                    per_step.append(res["per_step"]["ratio"])
    doc = " ".join((root / "docs" / "studies.md").read_text().split())
    shown = re.search(r"fixed-step methods need (\d+) to (\d+) times the steps", doc)
    cost = re.search(r"a fixed-step step costs ([\d.]+) to ([\d.]+) times an adaptive one on "
                     r"the same grid", doc)
    assert shown and cost
    assert (round(min(steps)), round(max(steps))) == tuple(int(v) for v in shown.groups())
    assert (round(min(per_step), 1), round(max(per_step), 1)) == (float(cost.group(1)),
                                                                  float(cost.group(2)))
