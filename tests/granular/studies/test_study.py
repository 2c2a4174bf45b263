"""References (made once, cached, with their own error) and the
work-precision study, end to end on a tiny grid."""
from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from mol.accuracy import ReferenceCache, relative_errors
from problems.granular import ChannelParams
from problems.granular.cli import main
from problems.granular.studies.study import get_refinement_reference, get_time_reference, study_times

TINY = ["--grid", "4x20", "--t-end", "10"]


def test_error_norms():
    errors = relative_errors([0.0, 1.1, 2.0, 2.7], [0.0, 1.0, 2.0, 3.0])
    assert errors["max_rel"] == pytest.approx(0.1)
    assert errors["rms_rel"] == pytest.approx(np.sqrt((0.01 + 0 + 0.01) / 3))


def test_time_reference_is_cached_and_estimates_its_own_error(tmp_path):
    params = ChannelParams(28).with_(ny=4, nz=20)
    times = study_times(10)
    cache = ReferenceCache(tmp_path)
    ref, cached = get_time_reference(params, times, cache)
    assert not cached and ref.how["rtol"] == pytest.approx(1e-11) and ref.how["check_rtol"] == pytest.approx(1e-10)
    # The estimate is the difference of two tight runs: tiny, but not zero.
    assert 0 < ref.estimated_error["Vs"] < 1e-8 and 0 < ref.estimated_error["Q"] < 1e-8
    again, cached = get_time_reference(params, times, cache)
    assert cached and np.array_equal(again["Vs"], ref["Vs"])
    # Another scene is another reference.
    _, cached = get_time_reference(params.with_(delta=1e-6), times, cache)
    assert not cached
    assert len(list(tmp_path.glob("*.npz"))) == 2


def test_refinement_reference_measures_the_grid_error(tmp_path):
    params = ChannelParams(28).with_(ny=4, nz=20)
    ref, _ = get_refinement_reference(params, study_times(10), ReferenceCache(tmp_path))
    assert ref.how["grid"] == "8x40" and ref.how["delta"] == pytest.approx(1e-8)
    # A 4.75 d x 1.75 d grid is coarse: its error is percent-sized, far above
    # the time reference's, and is what the estimate reports.
    assert 1e-3 < ref.estimated_error["Vs"] < 0.3


def test_study_writes_every_output_and_keeps_failures(tmp_path, capsys):
    out = tmp_path / "study"
    code = main(["study", "--angle", "28", "--out", str(out), "--cache", str(tmp_path / "c"),
                 "--methods", "cvode", "ida", "--tolerances", "1e-5", "1e-7",
                 "--fixed", "bdf2", "euler", "--dts", "0.2", "0.1", "--repeats", "1",
                 "--grids", "x1", "x2", "--quiet"] + TINY)
    assert code == 0
    assert {p.name for p in out.iterdir()} == {"work_precision.csv", "work_precision.png",
                                               "work_precision_time.png", "work_precision.md",
                                               "work_precision.json"}
    rows = list(csv.DictReader(open(out / "work_precision.csv")))
    assert list(rows[0]) == ["method", "setting", "error_Vs", "error_Q", "seconds", "steps",
                             "rhs_evals", "jac_evals", "status", "grid", "unknowns",
                             "error_total_Vs", "error_total_Q", "error_space_Vs",
                             "error_space_Q", "seconds_per_step", "lin_setups",
                             "nonlin_iters"]
    by = {(r["grid"], r["method"], r["setting"]): r for r in rows}
    assert len(rows) == 2 * (2 * 2 + 2 * 2)
    assert {r["unknowns"] for r in rows} == {str(4 * 20), str(8 * 40)}
    for grid in ("x1", "x2"):
        # Adaptive time error falls with the tolerance; BDF2's with the step, at order ~2.
        for m in ("cvode", "ida"):
            assert (float(by[grid, m, "rtol=1e-07"]["error_Vs"])
                    < float(by[grid, m, "rtol=1e-05"]["error_Vs"]))
        ratio = (float(by[grid, "bdf2", "dt=0.2"]["error_Vs"])
                 / float(by[grid, "bdf2", "dt=0.1"]["error_Vs"]))
        assert 2.8 < ratio < 5.5
        # The unstable explicit runs are rows with their status, and no error;
        # on the finer grid they are not run again.
        for dt in ("0.2", "0.1"):
            row = by[grid, "euler", f"dt={dt}"]
            if grid == "x1":
                assert row["status"].startswith("failed") and "unstable" in row["status"]
            else:
                assert row["status"] == "skipped: failed on the coarser grid x1 (4x20)"
            assert row["error_Vs"] == "" and row["error_total_Vs"] == ""
    record = json.loads((out / "work_precision.json").read_text())
    space_of = {g["spec"]: g["error_space"] for g in record["grids"]}
    for row, point in zip(record["rows"], record["points"]):
        if point["status"] != "ok":
            continue
        for k in ("Vs", "Q"):
            # total = space + time: the triangle inequality of the max norms
            # (the time error is taken over a superset of the times, relative
            # to the time reference r, not to the converged c: |r / c| <= 1 + space)
            total, space = row["error_total"][k], space_of[row["grid"]][k]
            time = point["errors"][k]["max_rel"]
            assert abs(total - space) <= time * (1 + space) * (1 + 1e-9) + 1e-15
    # On a 4.75 d x 1.75 d grid the space error is percent-sized and Vs's
    # halves with the grid (first order), far above the time errors.
    space = {g: float(by[g, "ida", "rtol=1e-07"]["error_space_Vs"]) for g in ("x1", "x2")}
    assert 1e-2 < space["x1"] < 0.3 and 1.5 < space["x1"] / space["x2"] < 3
    assert set(record["norms"]) == {"max_rel", "rms_rel"}
    assert record["converged"]["source"].startswith("the package's table")
    assert record["summary"]["time_alone"]["0.001"]["adaptive"]["error_time_Vs"] <= 1e-3
    # No run on these grids reaches 1 % in Vs against the PDE: the summary says so.
    assert record["summary"]["targets"]["0.01/Vs"]["adaptive"] is None
    # The counters beside the errors: CVODE counts its factorisations of
    # I - gamma J (at every Newton iterate, at least one a step) but not its
    # Newton iterations through mol (n/a), BDF2 both; a run not made has none.
    for r in rows:
        if r["status"] == "ok":
            assert float(r["seconds_per_step"]) == pytest.approx(
                float(r["seconds"]) / int(r["steps"]), rel=1e-3)
    cvode_row = by["x1", "cvode", "rtol=1e-05"]
    assert int(cvode_row["lin_setups"]) >= int(cvode_row["steps"]) > 0
    assert cvode_row["nonlin_iters"] == ""
    bdf2 = by["x1", "bdf2", "dt=0.1"]
    assert int(bdf2["nonlin_iters"]) >= int(bdf2["steps"]) == 100
    text = (out / "work_precision.md").read_text()
    cells = [[c.strip() for c in line.split("|")[1:-1]] for line in text.splitlines()
             if line.startswith("| x")]
    table = {tuple(c[:4]): c for c in cells}
    head = [c.strip() for c in text.split("## Every run")[1].splitlines()[2].split("|")[1:-1]]
    assert head[10:17] == ["solve [s]", "steps", "ms/step", "RHS", "Jac", "lin set-ups",
                           "Newton iters"]
    cvode = dict(zip(head, table["x1", "80", "cvode", "rtol=1e-05"]))
    assert cvode["Newton iters"] == "n/a" and int(cvode["lin set-ups"]) > 0 < int(cvode["RHS"])
    bdf2 = dict(zip(head, table["x1", "80", "bdf2", "dt=0.1"]))
    assert bdf2["steps"] == "100" and int(bdf2["Newton iters"]) >= 100
    skipped = table["x2", "320", "euler", "dt=0.1"]
    assert skipped[10:17] == ["n/a"] * 7 and "" not in skipped
    assert "time integration alone on x1 (4x20), target 0.0001 in Vs: fastest adaptive" in text
    assert "| 0.01 | Vs | none reaches it | none reaches it | — |" in text
    # the table says when, by which version, on what machine and by which command
    import re
    from problems import __version__
    stamp = re.search(r"Generated (\d{4}-\d\d-\d\d) \(UTC\) by granular-mol (\S+) on a "
                      r"\d+-core \S+ \S+ machine: `([^`]*study[^`]*)`", text)
    assert stamp and stamp.group(2) == __version__, text[:400]


def test_bad_study_input_exits_2_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for args, name in ((["--methods", "euler"], "methods"), (["--fixed", "cvode"], "fixed"),
                       (["--tolerances", "2"], "tolerances"), (["--dts", "-1"], "dts"),
                       (["--delta", "0"], "delta"), (["--grids", "x0"], "--grids"),
                       (["--grids", "coarse"], "--grids"), (["--grids", "uniform:0"], "--grids"),
                       (["--grids", "x1", "x1"], "--grids"),
                       (["--grids", "x8", "--max-unknowns", "1000"], "--grids x8")):
        with pytest.raises(SystemExit) as info:
            main(["study", "--angle", "28", "--cache", str(tmp_path / "c")] + args + TINY)
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert name in err and "allowed" in err
    assert os.listdir(tmp_path) == []


def test_reference_command_reports_both_estimates(tmp_path, capsys):
    assert main(["reference", "--angle", "28", "--cache", str(tmp_path)] + TINY) == 0
    out = capsys.readouterr().out
    assert "time reference" in out and "refinement reference" in out and "8x40" in out


def test_error_budget_measures_each_source(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["budget", "--angle", "28", "--out", str(out), "--cache", str(tmp_path / "c")]
                + TINY) == 0
    record = json.loads((out / "error_budget.json").read_text())["budget"]
    # The regularisation error is linear in delta: dividing delta by 10
    # divides the change by about 10.
    for k in ("Vs", "Q"):
        assert 5 < record["regularisation"]["linear_ratio"][k] < 20
    # On this coarse grid space dominates time integration at rtol 1e-6 by far.
    assert record["time"]["scene_error"]["Vs"] < 1e-4
    assert record["space"]["scene_error"]["Vs"] > 100 * record["time"]["scene_error"]["Vs"]
    # The time errors fall with rtol where the runs finish.
    ladder = [r["error"]["Vs"] for r in record["time"]["ladder"] if r["success"]]
    assert ladder[-1] < ladder[0]
    text = (out / "error_budget.md").read_text()
    for source in ("time", "space", "regularisation", "depth", "total"):
        assert f"| {source} |" in text
    # against the PDE every source counts: the total is at least the space part's
    # Richardson estimate would suggest on this coarse grid (percent-sized)
    total = record["total"]["scene_error"]
    assert total["Vs"] > 100 * record["time"]["scene_error"]["Vs"] and 1e-3 < total["Q"] < 0.3


def test_grid_specs_of_the_study():
    from problems.granular.studies.study import grid_of

    base = ChannelParams(28)
    assert (grid_of(base, "uniform:0.5").cells_y, grid_of(base, "uniform:0.5").cells_z) == (19, 70)
    assert grid_of(base, "x1") == base
    fine = grid_of(base, "x2")
    assert fine.spacing == base.spacing / 2 and fine.cells_y * fine.cells_z == 12160
    assert (grid_of(base, "10x40").ny, grid_of(base, "10x40").nz) == (10, 40)
    # on a uniform scene xR multiplies the cells
    assert grid_of(base.with_(ny=4, nz=20), "x2").nz == 40


def test_a_method_with_backend_options_is_its_own_curve(tmp_path):
    """``cvode:max_order=2`` runs CVODE at BDF order 2: its own rows, with
    more steps than the default order 3 at the same tolerance."""
    out = tmp_path / "study"
    assert main(["study", "--angle", "28", "--out", str(out), "--cache", str(tmp_path / "c"),
                 "--methods", "cvode", "cvode:max_order=2", "--tolerances", "1e-6",
                 "--fixed", "--grids", "x1", "--repeats", "1", "--quiet"] + TINY) == 0
    rows = {r["method"]: r for r in csv.DictReader(open(out / "work_precision.csv"))}
    assert set(rows) == {"cvode", "cvode:max_order=2"}
    assert int(rows["cvode:max_order=2"]["steps"]) > int(rows["cvode"]["steps"])


@pytest.mark.parametrize("spec, says", [("cvode:max_order=9", "max_order"),
                                        ("cvode:colour=1", "unknown option"),
                                        ("ida:max_order", "KEY=VALUE")])
def test_bad_backend_options_of_a_study_method_exit_2(tmp_path, monkeypatch, capsys, spec, says):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["study", "--angle", "28", "--cache", str(tmp_path / "c"), "--methods", spec] + TINY)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--methods" in err and says in err
    assert os.listdir(tmp_path) == []


def test_study_caps_atol_at_the_command_lines_bound(tmp_path):
    """At rtol 1e-3 the study's atol is 1e-8 (min(1e-4 rtol, 1e-8), the bound
    ``run`` allows, below the creep scale), not 1e-7: its row takes the steps
    of a direct solve at atol 1e-8, which differ from those at 1e-7."""
    import mol
    from problems.granular.app.solver_tuning import tuned
    from problems.granular.model.channel import GranularChannel

    out = tmp_path / "study"
    assert main(["study", "--angle", "28", "--out", str(out), "--cache", str(tmp_path / "c"),
                 "--methods", "cvode", "--tolerances", "1e-3", "--fixed", "--grids", "x1",
                 "--repeats", "1", "--quiet"] + TINY) == 0
    (row,) = csv.DictReader(open(out / "work_precision.csv"))
    params = ChannelParams(angle_deg=28.0, ny=4, nz=20)
    steps = {atol: mol.solve(GranularChannel(params), study_times(10.0), method="cvode",
                             rtol=1e-3, atol=atol, max_steps=20_000,
                             **tuned("cvode")).stats.n_steps for atol in (1e-8, 1e-7)}
    assert steps[1e-8] != steps[1e-7]
    assert int(row["steps"]) == steps[1e-8]
