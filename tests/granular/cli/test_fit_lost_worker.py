"""``granular-flow fit`` whose worker is lost: its runs go through the
executor interface (:func:`~problems.granular.app.executor.run_all`), so a
run whose worker dies once is retried and the fit ends as if nothing
happened; a run whose worker dies on its retry too stops the fit with exit
1 and a message naming the run's angle, its parameters and the reason, the
iterations so far kept as on Ctrl-C, and ``--resume`` ends where the
uninterrupted fit ends."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ..studies.fit_synthetic import steady_q, write_steady

ROOT = Path(__file__).resolve().parents[3]
#: The fit of tests/granular/cli/test_fit.py: from mu_w = 0.3 to 0.25 in
#: five iterations; its runs at 28.85 deg go below mu_w = 0.254 from the
#: third iteration on (after two iterations).
ANGLES = (27.03, 28.85, 31.2)
LOSE = "28.85:0.254"


def fit_command(data, out, *extra, lose=False):
    module = "tests.granular.cli.fit_lost_worker" if lose else "problems.granular.cli"
    return [sys.executable, "-m", module, "fit", "--data", str(data), "--bounds",
            "mu_w=0.15:0.35", "--start", "mu_w=0.3", "--grid", "4x12", "--t-end", "60",
            "--out", str(out), *extra]


def program(command, **env):
    return subprocess.run(command, env={**os.environ, "PYTHONPATH": str(ROOT), **env},
                          capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The data and the fit that no lost worker disturbs (in this process)."""
    tmp = tmp_path_factory.mktemp("whole")
    q = steady_q(tmp, {"mu_w": 0.25}, angles=ANGLES, bounds={"mu_w": (0.15, 0.35)},
                 t_end=60.0)
    data = write_steady(tmp / "data.csv", ANGLES, q)
    done = program(fit_command(data, tmp / "whole"))
    assert done.returncode == 0, done.stderr
    return data, json.loads((tmp / "whole" / "fit.json").read_text())


def test_a_run_whose_worker_dies_once_is_retried_and_the_fit_is_unchanged(whole, tmp_path):
    data, expected = whole
    done = program(fit_command(data, tmp_path / "f", "--executor", "local:2", lose=True),
                   GRANULAR_TEST_FIT_LOSE=LOSE, GRANULAR_TEST_FIT_ONCE=str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "lost_once").exists()            # the worker did die
    got = json.loads((tmp_path / "f" / "fit.json").read_text())
    assert got["status"] == "done"
    assert got["parameters"] == expected["parameters"]
    assert got["iterations"] == expected["iterations"] and got["runs"] == expected["runs"]


def test_a_run_whose_worker_is_lost_for_good_stops_the_fit_which_resumes(whole, tmp_path):
    data, expected = whole
    cut = tmp_path / "cut"
    done = program(fit_command(data, cut, "--jobs", "2", lose=True),
                   GRANULAR_TEST_FIT_LOSE=LOSE)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    message = next(line for line in done.stderr.splitlines() if "fit stopped" in line)
    assert "the run at theta = 28.85 deg with mu_w = 0.25" in message, message
    assert "failed: the worker running it was lost 2 time(s)" in message
    assert "BrokenProcessPool" in message
    assert f"kept in {cut}" in message and "--resume continues" in message
    kept = json.loads((cut / "fit.json").read_text())
    assert kept["status"] == "failed" and "lost 2 time(s)" in kept["reason"]
    assert len(kept["history"]) == 2            # the iterations before the loss
    logged = (cut / "evaluations.jsonl").read_text().splitlines()
    assert len(logged) >= 18 and all(json.loads(r)["success"] for r in logged)
    assert not (cut / "residuals.csv").exists()
    assert not list(cut.glob(".*.lock")) and not list(cut.glob("*.tmp"))

    resumed = program(fit_command(data, cut, "--resume", "--jobs", "2"))
    assert resumed.returncode == 0, resumed.stderr
    final = json.loads((cut / "fit.json").read_text())
    assert final["status"] == "done" and final["runs_replayed"] == len(logged)
    assert final["parameters"] == expected["parameters"]
    assert final["iterations"] == expected["iterations"]


def test_fit_refuses_a_bad_executor_with_exit_2_writing_nothing(tmp_path):
    (tmp_path / "d.csv").write_text("theta,Q,sigma\n28,9.1,0.1\n")
    done = program(fit_command(tmp_path / "d.csv", tmp_path / "out", "--executor", "local:0"))
    assert done.returncode == 2, done.stderr
    assert "--executor 'local:0'" in done.stderr and "allowed local" in done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "out").exists()
