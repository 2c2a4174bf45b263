"""``granular-flow ensemble`` interrupted once a member has finished:
Ctrl-C (SIGINT to the whole process group, as a terminal sends it) exits
130, SIGTERM (to the ensemble's process alone) 143; the finished members
are kept in ``ensemble.csv`` (and ``ensemble.json``), the members stopped
mid-run are ``interrupted`` and those never started ``not run``; the
sensitivities are over the finished members only; no lock or temporary
file and no process is left, and the message names what was kept."""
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

from .ensemble_folders import finished_members

ROOT = Path(__file__).resolve().parents[3]
#: Six members of some seconds each (a 30 x 150 grid to t = 3000 or the steady
#: state), two at a time.
ENSEMBLE = ["ensemble", "--vary", "mu_w=0.2:0.3", "--samples", "6", "--angle", "28",
            "--grid", "30x150", "--t-end", "3000", "--jobs", "2",
            "--out", "e"]


@pytest.mark.parametrize("signum, to_group, status, words", [
    (signal.SIGINT, True, 130, "interrupted (Ctrl-C)"),
    (signal.SIGTERM, False, 143, "interrupted (SIGTERM)")])
def test_an_interrupted_ensemble_keeps_its_finished_members(tmp_path, signum, to_group,
                                                            status, words):
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "problems.granular.cli", *ENSEMBLE],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0)
    out = tmp_path / "e"
    deadline = time.monotonic() + 300
    while not finished_members(out) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    seen = finished_members(out)
    assert seen, "no member finished"
    if to_group:
        os.killpg(proc.pid, signum)
    else:
        proc.send_signal(signum)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("the ensemble did not end after the signal") from None
    assert proc.returncode == status, stdout + stderr
    assert "Traceback" not in stderr

    with open(out / "ensemble.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    states = [r["status"] for r in rows]
    assert len(rows) == 6 and set(states) <= {"finished", "interrupted", "not run"}, states
    for name in seen:                                   # finished before the signal: kept
        row = rows[int(name.split("_")[1])]
        assert row["status"] == "finished" and float(row["t_reached"]) > 0
        assert float(row["Vs"]) > 0
    assert "not run" in states, states                  # handed out after it: not started
    for row in rows:
        if row["status"] == "not run":
            assert row["Vs"] == "" and not (out / row["folder"] / "run.json").exists()
        if row["status"] == "interrupted":              # stopped at an output time
            assert row["t_reached"] == "" or 0 <= float(row["t_reached"]) < 3000
    record = json.loads((out / "ensemble.json").read_text())
    assert [m["status"] for m in record["members"]] == states
    assert all(s["members"] == states.count("finished") for s in record["sensitivity"])

    finished = states.count("finished")
    assert f"{words}; kept in e: the {finished} finished member(s) of 6" in stderr, stderr
    counts = ", ".join(f"{states.count(s)} {s}" for s in dict.fromkeys(states))
    assert f"ensemble.csv with every member's status ({counts})" in stderr
    left = [p for p in out.rglob("*") if p.name.endswith((".lock", ".tmp"))]
    assert left == [], left
    # every process of the ensemble (its pool's too) has ended
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.2)
    else:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("a process of the ensemble was left running")
