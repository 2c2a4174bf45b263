"""A sweep interrupted while one of its processes waits for its next angle:
it ends (no process left waiting on the pool's queue), starts no new angle,
and writes its own files with the angles it did not run marked so."""
from __future__ import annotations

import csv
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
#: Twelve angles of about half a second each: a signal that lands a few
#: seconds after the first angle's line (a loaded machine) still finds
#: angles not handed out.
ANGLES = tuple(f"{26 + 0.5 * k:g}" for k in range(12))


def test_sigterm_with_an_idle_run_process_ends_the_sweep_and_keeps_its_files(tmp_path):
    env = {**os.environ,
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    err_path = tmp_path / "err.txt"
    with open(err_path, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "problems.granular.cli", "sweep",
                                 "--angles", *ANGLES, "--grid",
                                 "8x40", "--t-end", "2000", "--jobs", "2", "--no-plots",
                                 "--out", "s"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                stderr=err, text=True)
        # wait for the first angle to finish: its process is then between angles
        deadline = time.monotonic() + 600
        while f"angle 1/{len(ANGLES)}" not in err_path.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, err_path.read_text()
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        try:
            out, _ = proc.communicate(timeout=300)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise AssertionError("the sweep did not end after SIGTERM") from None
    assert proc.returncode == 143, err_path.read_text()
    rows = list(csv.DictReader(open(tmp_path / "s" / "summary.csv")))
    states = [r["state"] for r in rows]
    # the angle reported first as done is whichever finished first (not
    # necessarily the first listed): that one is finished in the summary
    first = re.search(rf"angle 1/{len(ANGLES)} ([0-9.]+) deg: (\w+)", err_path.read_text())
    assert first and first.group(2) == "finished", err_path.read_text()
    by_angle = {float(r["angle_deg"]): r["state"] for r in rows}
    assert len(rows) == len(ANGLES) and by_angle[float(first.group(1))] == "finished", states
    # the angles handed out after the signal were not run
    assert "not run" in states, states
    assert set(states) <= {"finished", "interrupted", "not run"}, states
    assert not list((tmp_path / "s").rglob(".granular-flow.lock"))
    assert (tmp_path / "s" / "sweep.nc").is_file()
