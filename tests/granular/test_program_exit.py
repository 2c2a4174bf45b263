"""The command ends without the interpreter's teardown of its modules
(problems.granular.entry.program), and loses nothing by it: its exit status,
what it printed (buffered, not yet flushed), what the exit handlers write;
with another thread still working it waits for it as the interpreter would;
a run's files are all there and whole."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

DRIVER = """
import atexit, sys, threading, time
from pathlib import Path
import problems.granular.entry as entry_module
out = Path(sys.argv[1])
def command():
    sys.stdout.write("said, not flushed")      # a pipe: block-buffered
    atexit.register(lambda: (out / "at_exit").write_text("ran"))
    if sys.argv[2] == "thread":
        def late():
            time.sleep(0.5)
            (out / "thread").write_text("finished")
        threading.Thread(target=late).start()
    return 0 if sys.argv[2] == "zero" else 3
entry_module.entry = command
entry_module.program()
"""


def _drive(tmp_path, mode):
    return subprocess.run([sys.executable, "-c", DRIVER, str(tmp_path), mode], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_the_status_the_output_and_the_exit_handlers_survive_the_quick_end(tmp_path):
    done = _drive(tmp_path, "alone")
    assert done.returncode == 3, done.stderr
    assert done.stdout == "said, not flushed"
    assert (tmp_path / "at_exit").read_text() == "ran"


def test_a_thread_still_working_is_waited_for(tmp_path):
    done = _drive(tmp_path, "thread")
    assert done.returncode == 3, done.stderr
    assert (tmp_path / "thread").read_text() == "finished"
    assert (tmp_path / "at_exit").read_text() == "ran"


def test_a_run_ended_this_way_has_every_file_whole(tmp_path):
    out = tmp_path / "run"
    done = subprocess.run([sys.executable, "-m", "problems.granular.cli", "run", "--angle",
                           "28", "--t-end", "2", "--quiet", "--out", str(out)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                               "MPLBACKEND": "Agg", "GRANULAR_FLOW_FIGURE_PROCESS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "finished"
    for name in ("run.json", "scene.toml", "timeseries.csv", "profiles.csv", "profiles.npz",
                 "units.csv", "summary.png", "run.nc"):
        assert name in record["files"] and (out / name).stat().st_size > 0, name
    import numpy as np
    import netCDF4

    with np.load(out / "profiles.npz") as npz:
        t = npz["t"]
    assert t[-1] == 2.0
    with netCDF4.Dataset(out / "run.nc") as ds:          # time in seconds there
        assert ds["time"].size == t.size
    assert (out / "summary.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert float(rows[-1].split(",")[0]) == 2.0


FULL = "/dev/full"         # every write to it fails with ENOSPC


def test_output_that_cannot_be_written_is_an_error_not_a_success(tmp_path):
    assert os.path.exists(FULL), "no full device (/dev/full) to write to"
    with open(FULL, "w") as full:
        done = subprocess.run([sys.executable, "-c", DRIVER, str(tmp_path), "zero"], cwd=ROOT,
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=120,
                              env={**os.environ, "PYTHONUNBUFFERED": ""})
    assert done.returncode == 2, done.stderr
    assert "granular-flow: " in done.stderr and "standard output" in done.stderr
    assert "Traceback" not in done.stderr


DAEMON = """
import sys, threading, time
import problems.granular.entry as entry_module
entry_module.entry = lambda: 0
threading.Thread(target=time.sleep, args=(3600,), daemon=True).start()  # as tqdm's monitor
try:
    entry_module.program()
except SystemExit:
    print("ended by the interpreter")
"""


def test_a_daemon_thread_does_not_keep_the_quick_end_away():
    done = subprocess.run([sys.executable, "-c", DAEMON], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout == ""


@pytest.mark.parametrize("unbuffered", ["", "1"])
def test_a_version_that_cannot_be_written_is_said_without_a_traceback(unbuffered):
    with open(FULL, "w") as full:
        done = subprocess.run([sys.executable, "-m", "problems.granular.cli", "--version"],
                              cwd=ROOT, stdout=full, stderr=subprocess.PIPE, text=True,
                              timeout=120, env={**os.environ, "PYTHONUNBUFFERED": unbuffered})
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == "granular-flow: No space left on device (standard output)"


LATE_SIGNAL = """
import atexit, os, signal, sys, time
import problems.granular.entry as entry_module
def command():
    signal.signal(signal.SIGINT, signal.default_int_handler)      # as a run leaves it
    atexit.register(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(0.2)))
    return 3
entry_module.entry = command
entry_module.program()
"""


def test_a_signal_once_the_command_has_ended_changes_nothing():
    """A Ctrl-C in the last moments (here: while the exit handlers run) is
    neither a traceback nor another status: the command has ended."""
    done = subprocess.run([sys.executable, "-c", LATE_SIGNAL], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    assert "Traceback" not in done.stderr and "KeyboardInterrupt" not in done.stderr


def _closed_pipe():
    read, write = os.pipe()
    os.close(read)
    return write


def test_a_command_whose_reader_has_gone_ends_silently_as_sigpipe_would_end_it():
    # `granular-flow scenes | true`: the listing (more than a pipe's buffer)
    # cannot be delivered, the command is cut short while it prints; no
    # message, the status of a program ended by SIGPIPE (128 + 13)
    write = _closed_pipe()
    try:
        done = subprocess.run([sys.executable, "-m", "problems.granular.cli", "scenes"],
                              cwd=ROOT, stdout=write, stderr=subprocess.PIPE, text=True,
                              timeout=120)
    finally:
        os.close(write)
    assert done.returncode == 141 and done.stderr == ""


def test_a_command_whose_work_was_done_keeps_its_status_when_its_reader_has_gone():
    # what is left in the buffer at the end cannot be written: silent, and
    # the status is the command's own (here --help's 0)
    write = _closed_pipe()
    try:
        done = subprocess.run([sys.executable, "-m", "problems.granular.cli", "run", "--help"],
                              cwd=ROOT, stdout=write, stderr=subprocess.PIPE, text=True,
                              timeout=120)
    finally:
        os.close(write)
    assert done.returncode == 0 and done.stderr == ""


BROKEN_INSIDE = """
import sys
import problems.granular.entry as entry_module
import problems.granular.cli as cli
def main(argv):
    raise BrokenPipeError(32, "Broken pipe")     # a pipe of the command's own, not stdout
cli.main = main
sys.exit(entry_module._entry(["scenes"]))
"""


def test_a_broken_pipe_other_than_the_readers_is_said_with_status_2():
    done = subprocess.run([sys.executable, "-c", BROKEN_INSIDE], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("granular-flow: Broken pipe")
