"""The long commands state what they will cost before they start, report
each finished row, and, ended by a signal, keep every finished row with its
tables and exit 130 / 143."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mol.accuracy import ReferenceCache
from problems.granular import ChannelParams
from problems.granular.app import cost_model
from problems.granular.app.long_run import Progress
from problems.granular.studies import durations, study

ROOT = Path(__file__).resolve().parents[3]
#: A study of a few seconds per run on an 80-unknown grid: the fixed-step
#: rows at the small steps keep it busy long after its first row.
STUDY = ["study", "--angle", "28", "--grid", "4x20", "--t-end", "10", "--grids", "x1",
         "--methods", "ida", "--tolerances", "1e-4", "1e-6", "--fixed", "bdf2", "trbdf2",
         "--dts", "0.01", "0.005", "0.0025", "--repeats", "1"]


def _cli(args, cwd):
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen([sys.executable, "-m", "problems.granular.cli", *args], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("signum,status,words", [(signal.SIGTERM, 143, "SIGTERM"),
                                                 (signal.SIGINT, 130, "Ctrl-C")])
def test_a_signal_after_the_first_row_keeps_it_and_its_tables(tmp_path, signum, status, words):
    proc = _cli(STUDY + ["--out", "study", "--cache", str(tmp_path / "cache")], tmp_path)
    lines = []
    deadline = time.monotonic() + 600
    try:
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            lines.append(line)
            if "run 1/" in line:
                break
        assert any("run 1/" in line for line in lines), "".join(lines)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = "".join(lines) + err
    assert proc.returncode == status, err
    # the estimate came before any work
    estimate = next(j for j, line in enumerate(lines) if "estimated duration" in line)
    assert estimate < next(j for j, line in enumerate(lines) if "run 1/" in line)
    folder = tmp_path / "study"
    assert f"interrupted ({words})" in err and str(folder.name) in err and "Traceback" not in err
    rows = list(csv.DictReader(open(folder / "work_precision.csv")))
    assert 1 <= len(rows) < 2 + 2 * 3
    assert rows[0]["method"] == "ida" and rows[0]["setting"] == "rtol=1e-04"
    record = json.loads((folder / "work_precision.json").read_text())
    assert record["state"] == "interrupted" and record["signal"] == words
    assert record["runs_finished"] == len(rows) and record["runs_planned"] == 8
    assert "**Interrupted**" in (folder / "work_precision.md").read_text()
    # nothing half-written or held is left behind
    assert not [p for p in folder.iterdir() if p.name.startswith(".")]


def test_a_signal_before_any_row_leaves_nothing_behind(tmp_path):
    proc = _cli(STUDY + ["--out", "study", "--cache", str(tmp_path / "cache")], tmp_path)
    try:
        line = ""
        while "estimated duration" not in line:
            line = proc.stderr.readline()
            assert line, "no estimate line"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    # the folder was this invocation's own, and empty: it is gone
    assert "nothing was kept" in err and not (tmp_path / "study").exists()


def test_the_estimate_grows_with_the_runs_and_the_unknowns(tmp_path):
    params = ChannelParams(28).with_(ny=4, nz=20)
    times = study.study_times(10)
    cache = ReferenceCache(tmp_path)

    def estimate(specs, tolerances, dts=(0.1,)):
        est, rows, before = durations.study(
            params, specs, times, cache, adaptive=["ida"], fixed=["bdf2"],
            tolerances=tolerances, dts=dts, repeats=1, ref_rtol=1e-11)
        assert len(rows) == est.runs == len(specs) * (len(tolerances) + len(dts))
        assert est.seconds == pytest.approx(cost_model.process_seconds() + before + sum(rows))
        return est

    one = estimate(["x1"], [1e-4])
    assert estimate(["x1"], [1e-4, 1e-6]).seconds > one.seconds
    finer = estimate(["x2"], [1e-4])
    assert finer.unknowns == 4 * one.unknowns and finer.seconds > one.seconds
    assert estimate(["x1", "x2"], [1e-4]).seconds > finer.seconds
    # a fixed-step method costs t_end / dt steps
    assert estimate(["x1"], [1e-4], dts=(0.05,)).seconds > one.seconds
    assert cost_model.steps("bdf2", 10, dt=0.05) == 200
    line = one.line("study")
    assert "estimated duration" in line and "2 runs" in line and "estimate" in line


def test_progress_scales_what_is_left_by_the_finished_rows(capsys):
    progress = Progress([1.0, 1.0, 2.0])
    assert progress.remaining(0.0) == pytest.approx(4.0)
    progress.done = 1
    # the first row took twice its estimate: the rest is expected to as well
    assert progress.remaining(2.0) == pytest.approx(6.0)
    progress.done = 0
    progress.step("ida rtol=1e-04")
    err = capsys.readouterr().err
    assert "row 1/3 ida rtol=1e-04: elapsed" in err and "left" in err
    Progress([1.0], quiet=True).step("x")
    assert capsys.readouterr().err == ""


def test_every_long_command_has_an_estimate_of_its_rows():
    from problems.granular.studies import reproduce, stress

    est, rows = durations.reproduce(reproduce.QUICK_SPACING_D, "ida")
    assert est.runs == len(rows) == len(reproduce.ANGLES) and est.t_end == reproduce.T_END
    assert durations.reproduce(None, "ida")[0].seconds > est.seconds     # the finer grid
    quick = stress.cases(quick=True)
    est, rows, refs = durations.stress(quick, None, jobs=1)
    assert len(rows) == sum(len(c.methods) for c in quick) and refs > 0
    # two at a time take about half as long
    assert durations.stress(quick, None, jobs=2)[0].seconds < est.seconds
    assert durations.stress(quick, ["ida"], jobs=1)[0].seconds < est.seconds
