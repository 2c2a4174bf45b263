"""Sweeps and ensembles whose worker is lost for good, and the sweep's
duration estimate from the executor's own workers: the lost run is
``failed`` with the executor's reason in ``summary.csv``, ``sweep.nc`` and
``ensemble.csv`` (not the ``running`` its ``run.json`` still says), the
other runs finish, exit 1; ``--executor local:N`` is N processes at a
time whatever ``--jobs`` says."""
from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
TINY = ["--grid", "3x10", "--t-end", "5", "--no-plots"]


def program(args, cwd, module="problems.granular.cli", env=None):
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg", **(env or {})}
    return subprocess.run([sys.executable, "-m", module, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_the_sweep_estimate_counts_the_executors_processes_not_jobs(tmp_path):
    done = program(["sweep", "--angles", "27", "28", "29", *TINY, "--quiet",
                    "--executor", "local:3", "--jobs", "1", "--out", "s"], tmp_path)
    assert done.returncode == 0, done.stderr
    line = next(t for t in done.stderr.splitlines() if "estimated duration" in t)
    assert "(3 runs," in line and "3 processes at a time" in line, line


def test_an_executor_of_unknown_workers_is_said_so_in_the_estimate():
    from problems.granular.app.api import configure
    from problems.granular.app.progress import sweep_estimate
    from problems.granular.app.validate import check_run

    checked = check_run(configure(None, angle=28, grid=(3, 10), t_end=5))
    params = [checked.params[0]] * 4
    known, rows_known = sweep_estimate(checked.config, params, 2, "dask:tcp://h:8786")
    unknown, rows_unknown = sweep_estimate(checked.config, params, None, "dask:tcp://h:8786")
    assert rows_known == rows_unknown and len(rows_known) == 4
    assert known.seconds == sum(rows_known) / 2 and unknown.seconds == sum(rows_known)
    assert "2 workers of dask:tcp://h:8786 at a time" in known.line("sweep")
    assert "the number of workers of dask:tcp://h:8786 is unknown" in unknown.line("sweep")


def test_a_sweep_angle_whose_worker_is_lost_for_good_is_failed_with_the_reason(tmp_path):
    done = program(["sweep", "--angles", "27", "28", "29", *TINY, "--executor", "local:2",
                    "--out", "s"], tmp_path, module="tests.granular.app.lost_worker_command",
                   env={"GRANULAR_TEST_LOSE_WORKER_IN": "theta_28"})
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    # its run had begun: the run's own record still says so
    import json

    assert json.loads((tmp_path / "s" / "theta_28" / "run.json").read_text())["state"] \
        == "running"
    summary = {float(r["angle_deg"]): r for r in rows(tmp_path / "s" / "summary.csv")}
    assert [summary[a]["state"] for a in (27.0, 28.0, 29.0)] == ["finished", "failed",
                                                                 "finished"]
    reason = summary[28.0]["reason"]
    assert "the worker running it was lost 2 time(s)" in reason and "BrokenProcessPool" in reason
    assert summary[27.0]["reason"] == summary[29.0]["reason"] == ""
    assert float(summary[27.0]["Vs"]) > 0 and float(summary[29.0]["Vs"]) > 0
    import xarray as xr

    with xr.open_dataset(tmp_path / "s" / "sweep.nc") as ds:
        states = [s.decode() if isinstance(s, bytes) else str(s) for s in ds["state"].values]
    assert states == ["finished", "failed", "finished"]
    assert "theta = 28 deg: failed: the worker running it was lost 2 time(s)" in done.stdout
    assert "the run failed at 28 deg (summary.csv says why)" in done.stderr
    assert not list((tmp_path / "s").rglob(".granular-flow.lock"))


def test_an_ensemble_member_whose_worker_is_lost_for_good_is_failed_with_the_reason(
        tmp_path):
    done = program(["ensemble", "--vary", "mu_w=0.2:0.3", "--samples", "3", "--angle", "28",
                    *TINY[:4], "--executor", "local:2", "--out", "e", "--quiet"], tmp_path,
                   module="tests.granular.app.lost_worker_command",
                   env={"GRANULAR_TEST_LOSE_WORKER_IN": "member_0001"})
    assert done.returncode == 1, done.stdout + done.stderr
    table = rows(tmp_path / "e" / "ensemble.csv")
    assert [r["status"] for r in table] == ["finished", "failed", "finished"]
    assert "the worker running it was lost 2 time(s)" in table[1]["reason"]
    assert "1 member(s) failed (ensemble.csv says why)" in done.stderr


def test_a_run_record_left_running_is_failed_in_the_summary(tmp_path):
    """Without a word from the executor, a ``run.json`` that still says
    ``running`` once the sweep has ended is a run whose process ended first:
    failed, saying so; the executor's reason wins where there is one."""
    import json

    from problems.granular.app.sweep_outputs import UNFINISHED, write_sweep_outputs

    for name in ("theta_27", "theta_28", "theta_29"):
        (tmp_path / name).mkdir()
    (tmp_path / "theta_27" / "run.json").write_text(json.dumps({"state": "running"}))
    (tmp_path / "theta_28" / "run.json").write_text(json.dumps({"state": "running"}))
    write_sweep_outputs(tmp_path, [(27, tmp_path / "theta_27"), (28, tmp_path / "theta_28"),
                                   (29, tmp_path / "theta_29")], ["granular-flow", "sweep"],
                        lost={28.0: "the worker running it was lost 2 time(s) (X)"})
    summary = rows(tmp_path / "summary.csv")
    assert [(r["state"], r["reason"]) for r in summary] == [
        ("failed", UNFINISHED), ("failed", "the worker running it was lost 2 time(s) (X)"),
        ("not run", "")]
    assert "run.json says running" in UNFINISHED
