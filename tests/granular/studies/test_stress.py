"""The fast stress cases: no flow below the threshold, acceleration without a
steady state above mu_2, the Bagnold limit when the walls vanish, the stop
after a step down of the inclination, and the suite's report."""
from __future__ import annotations

import csv

import numpy as np
import pytest

from problems.granular.studies import stress
from problems.granular.cli import main
from problems.granular.model.inclination import segments

QUICK = {c.name: c for c in stress.cases(quick=True)}


@pytest.mark.parametrize("name", ["20.5 deg", "20.9 deg"])
def test_no_flow_below_the_threshold(name):
    row = stress.run_case(QUICK[name], "ida")
    assert row["status"] == "finished" and row["check_ok"] is True, row["check"]


@pytest.mark.parametrize("name", ["36 deg", "rest -> 40 deg at t = 10"])
def test_acceleration_without_steady_state_above_mu_2(name):
    case = QUICK[name]
    run = stress.integrate(case, "ida", rtol=1e-6, atol=1e-10)
    ok, finding = stress.check_accelerating(case, run)
    assert run["success"] and ok, finding
    # Vs grows over the whole run: no output is a maximum before the end.
    assert np.argmax(run["Vs"]) == run["Vs"].size - 1


def test_bagnold_limit_when_the_walls_vanish():
    for name in ("mu_w = 0, H = 20 d", "W = 1000 d, H = 20 d"):
        row = stress.run_case(QUICK[name], "ida")
        assert row["check_ok"] is True, row["check"]
    # At W = 100 d the walls still reach the centre (z_c > H): far from Bagnold.
    row = stress.run_case(QUICK["W = 100 d, H = 20 d"], "ida")
    assert row["check_ok"] is None and "differs from Bagnold's by 1" in row["check"]


def test_flow_stops_after_a_step_down_below_the_threshold():
    case = QUICK["28 -> 20 deg at t = 200"]
    run = stress.integrate(case, "ida", rtol=1e-6, atol=1e-10)
    ok, finding = stress.check_stops(case, run)
    assert ok, finding
    t_stop = float(finding.split("at t = ")[1].split(",")[0])
    assert 200 < t_stop < 400
    # ... and a step down above the threshold only slows it.
    case = QUICK["28 -> 22 deg at t = 200"]
    run = stress.integrate(case, "ida", rtol=1e-6, atol=1e-10)
    assert stress.check_decelerates(case, run)[0]


def test_schedule_segments_restart_at_the_jumps():
    case = QUICK["28 -> 20 deg at t = 200"]
    segs, stops = segments(case.params, lambda p, theta: theta, case.t_end, steps=case.schedule)
    assert segs == [(28.0, 200.0), (20.0, 400.0)] and stops == [200.0, 400.0]


def test_stress_command_writes_the_report(tmp_path):
    out = tmp_path / "s"
    assert main(["stress", "--quick", "--quiet", "--cases", "20.5", "euler", "--backends", "ida",
                 "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "stress.csv")))
    assert [r["backend"] for r in rows] == ["ida", "euler"]
    assert rows[0]["check_ok"] == "True" and float(rows[0]["peak_mb"]) > 10
    assert rows[1]["status"].startswith("failed: euler is unstable") and rows[1]["check_ok"] == "True"
    assert "| near the threshold | 20.5 deg | ida | 0.0001, 1e-08 | finished |" in (out / "stress.md").read_text()


def test_a_crashing_run_is_a_row_not_the_end_of_the_suite():
    import subprocess
    import sys
    from concurrent.futures.process import BrokenProcessPool

    from problems.granular.studies.stress_report import _crash_row

    # A library that kills its process: in a fresh interpreter of its own, as
    # the stress command's main process is (it never loads PETSc).  Not in
    # this one: once the PETSc tests have initialised PETSc here, the broken
    # pool's shutdown ended the whole test run with exit status 15, the code
    # PETSc's signal handler exits with on SIGTERM (measured).
    code = ("import os\n"
            "from concurrent.futures.process import BrokenProcessPool\n"
            "from problems.granular.studies.stress_report import _isolated\n"
            "try:\n    _isolated(os._exit, 3)\nexcept BrokenProcessPool:\n    print('broken')\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          start_new_session=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "broken", (done.returncode, done.stderr)
    row = _crash_row(QUICK["20.5 deg"], "cvode", BrokenProcessPool("gone"))
    assert row["status"].startswith("failed: the process crashed") and row["check_ok"] is False


def test_the_default_grid_holds_the_slow_layer_in_its_surface_rows():
    """At 21 deg the largest row (the bed's, about 1 d) is 20 times the one at
    the surface (0.05 d); the flowing layer z_c = 0.16 d lies in the top rows."""
    p = stress.ChannelParams(21.0)
    g = stress.GranularChannel(p).grid
    with pytest.raises(ValueError, match="graded in z"):
        g.dz
    assert g.dz_cells[0] == pytest.approx(p.surface_spacing, rel=0.01)
    assert g.dz_max > 0.9
    rows = g.row_heights(0.0, p.flowing_depth_estimate)
    assert rows.size == 3 and rows.max() < 0.1


def test_slow_flow_check_judges_by_the_rows_of_the_flowing_layer():
    full = {c.name: c for c in stress.cases()}["21 deg"]
    creep = stress.GranularChannel(full.params).flow_threshold
    t = np.linspace(0.0, 5000.0, 11)
    below, above = ({"t": t, "Vs": np.full(t.size, v)} for v in (0.02 * creep, 10 * creep))
    ok, text = stress.check_slow_flow(full, below)
    assert ok is False and "over 3 rows of 0.05 to 0.072 d" in text   # resolved: a failure
    assert stress.check_slow_flow(full, above)[0] is True
    # the quick case's uniform 1 d rows hold the 0.16 d layer in one row: unresolved
    ok, text = stress.check_slow_flow(QUICK["21 deg"], below)
    assert ok is None and "within one row" in text


def test_at_21_deg_the_default_grid_flows_below_the_creep_level():
    """Measured: the 21 deg case settles at Vs = 1.6e-4, under the creep level
    2.1e-4 the check asks for, so the check fails instead of passing as
    unresolved (docs/stress/stress.md)."""
    case = {c.name: c for c in stress.cases()}["21 deg"]
    run = stress.integrate(case, "ida", rtol=1e-6, atol=1e-10)
    ok, text = stress.check_slow_flow(case, run)
    creep = stress.GranularChannel(case.params).flow_threshold
    assert run["success"] and ok is False, text
    assert 0.5 * creep < run["Vs"][-1] < creep
