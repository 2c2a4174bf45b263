"""The figure process of ``granular-flow run`` (``figure_process.py``),
through the real command in subprocesses: the same figures, record and
messages as a run that draws them itself; a figure process killed during
the run is said and its figure is not listed; signals to the run leave no
process behind and no temporary file; a figure process that cannot start
or cannot draw leaves the drawing to the run."""
from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .test_run_signals import SMALL_PLOTTED, _leftovers
from .test_safe_outputs import LONG, ROOT, _started

DRIVER = Path(__file__).with_name("figure_process_driver.py")
#: run.json's entries that differ between any two runs.
VARYING = ("started", "finished", "stats", "command", "provenance", "host", "pid")


def _launch(args, cwd: Path, figure_process: bool = True, driver: str | None = None,
            wait: bool = True):
    """``granular-flow ARGS`` in a subprocess leading a process group of its
    own (the group, as a terminal's, gets a Ctrl-C with :func:`os.killpg`)."""
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path,
           "GRANULAR_FLOW_FIGURE_PROCESS": "1" if figure_process else "0"}
    cmd = [sys.executable, "-m", "problems.granular.cli", *args]
    if driver is not None:
        env["FIGURE_PROCESS"] = driver
        cmd = [sys.executable, str(DRIVER), *args]
    proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0)
    if wait:
        out, err = proc.communicate(timeout=300)
        return proc.returncode, out, err
    return proc


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry))
    return found


def _figure_process_of(proc) -> int:
    """The pid of the run's figure process, once it is there."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        kids = _children(proc.pid)
        if kids:
            return kids[0]
        time.sleep(0.005)
    raise AssertionError(f"no figure process was seen: {proc.communicate()}")


def _ignoring_ctrl_c(pid: int) -> None:
    """Wait until the process ``pid`` ignores SIGINT (the figure process,
    once past its first lines)."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            status = Path(f"/proc/{pid}/status").read_text()
        except OSError:
            break
        ignored = int(next(line.split()[1] for line in status.splitlines()
                           if line.startswith("SigIgn:")), 16)
        if ignored >> (signal.SIGINT - 1) & 1:
            return
        time.sleep(0.002)
    raise AssertionError(f"the process {pid} did not come to ignore Ctrl-C")


def _alive(pid: int) -> bool:
    """Whether ``pid`` is a process still running (not ended, not a zombie)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _record(out: Path) -> dict:
    record = json.loads((out / "run.json").read_text())
    for key in VARYING:
        record.pop(key, None)
    record.pop("wall_time_s", None)
    return record


def _figures(out: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in out.glob("*.png")}


def _said(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.startswith("granular-flow:")]


@pytest.mark.parametrize("extra", [["--plots", "all"], ["--t-end", "0.4", "--plots", "all"],
                                   ["--t-end", "0.01"]],
                         ids=["all-figures", "profiles-at-rest", "one-output-time"])
def test_the_figure_process_draws_what_the_run_drew_itself(extra, tmp_path):
    args = ["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet", *extra]
    runs = {}
    for aside in (True, False):
        out = tmp_path / f"r{int(aside)}"
        runs[aside] = (_launch(args + ["--out", out.name], tmp_path, aside), out)
    (status1, stdout1, err1), out1 = runs[True]
    (status0, stdout0, err0), out0 = runs[False]
    assert status1 == status0 == 0, (err1, err0)
    assert _said(err1) == _said(err0) and "Traceback" not in err1
    assert _figures(out1) == _figures(out0)         # the same names and the same bytes
    assert sorted(os.listdir(out1)) == sorted(os.listdir(out0))
    rec1, rec0 = _record(out1), _record(out0)
    assert rec1 == rec0
    assert _leftovers(out1) == []


def test_a_figure_process_killed_during_the_run_is_said_and_its_figure_not_listed(tmp_path):
    run = _launch(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
                   "--out", "r"], tmp_path, wait=False)
    child = _figure_process_of(run)
    os.kill(child, signal.SIGKILL)
    _, err = run.communicate(timeout=300)
    out = tmp_path / "r"
    # the data files are whole: the run's status is the solve's
    assert run.returncode == 0, err
    assert "the figure process ended (killed by SIGKILL) before it had drawn every figure; " \
           "not drawn: summary.png" in err, err
    assert "Traceback" not in err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "finished"
    assert "summary.png" not in record["files"] and not (out / "summary.png").exists()
    assert {"run.nc", "profiles.npz", "timeseries.csv"} <= set(record["files"])
    assert all((out / name).exists() for name in record["files"] if name != "solver.log")
    assert _leftovers(out) == [] and not _alive(child)


def test_a_sigterm_to_the_run_alone_during_the_solve_still_draws_and_leaves_no_process(
        tmp_path):
    run = _launch(LONG[:-1] + ["--out", "r"], tmp_path, wait=False)     # plots on
    out = tmp_path / "r"
    child = _figure_process_of(run)
    _started(run, out, rows=1)
    run.send_signal(signal.SIGTERM)
    _, err = run.communicate(timeout=180)
    assert run.returncode == 143, err
    assert not _alive(child)
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted"
    assert (out / "summary.png").exists() and "summary.png" in record["files"]
    assert _leftovers(out) == [] and "Traceback" not in err


def test_a_ctrl_c_to_the_terminal_during_the_end_files_leaves_no_process_and_no_temporary(
        tmp_path):
    run = _launch(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
                   "--plots", "all", "--out", "r"], tmp_path, wait=False)
    out = tmp_path / "r"
    child = _figure_process_of(run)
    _ignoring_ctrl_c(child)
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and run.poll() is None:
        if (out / "summary.png").exists():
            break           # the first figure is drawn, the next ones are being drawn
        time.sleep(0.002)
    os.killpg(run.pid, signal.SIGINT)       # both processes, as a terminal does
    _, err = run.communicate(timeout=180)
    assert run.returncode == 130, err
    assert not _alive(child)
    assert _leftovers(out) == [] and "Traceback" not in err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted" and record["interrupted_during"] == "end files"
    assert "wall_profiles.png" in record["end_files_not_written"]       # no further figure
    for name in ("summary.png", "Vs.png", "Q.png", "h.png", "wall_profiles.png"):
        assert (out / name).exists() == (name in record["files"]), (name, record["files"])


def test_a_ctrl_c_as_the_run_imports_its_solver_leaves_no_figure_process(tmp_path):
    run = _launch(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
                   "--out", "r"], tmp_path, wait=False)
    child = _figure_process_of(run)         # started before the solver's imports
    _ignoring_ctrl_c(child)                 # it leaves the signal to the run
    os.killpg(run.pid, signal.SIGINT)       # both processes, as a terminal does
    _, err = run.communicate(timeout=180)
    # (the status of a Ctrl-C that lands in an import is test_run_signals' matter)
    assert run.returncode in (130, -signal.SIGINT), err
    assert not _alive(child), "the figure process outlived the run"
    assert "Traceback" not in err
    if (tmp_path / "r").exists():
        assert _leftovers(tmp_path / "r") == []


@pytest.mark.parametrize("how", ["missing", "without-matplotlib"])
def test_a_figure_process_that_cannot_draw_leaves_the_figures_to_the_run(how, tmp_path):
    args = ["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
            "--plots", "all"]
    status, _, err = _launch(args + ["--out", "r"], tmp_path, driver=how)
    assert status == 0, err
    assert _said(err) == [] and "Traceback" not in err
    out = tmp_path / "r"
    _launch(args + ["--out", "itself"], tmp_path, figure_process=False)
    assert _figures(out) == _figures(tmp_path / "itself")
    assert _record(out) == _record(tmp_path / "itself")


def test_a_run_killed_outright_leaves_its_figure_process_to_end_by_itself(tmp_path):
    run = _launch(LONG[:-1] + ["--out", "r"], tmp_path, wait=False)     # plots on
    child = _figure_process_of(run)
    _ignoring_ctrl_c(child)
    _started(run, tmp_path / "r", rows=1)
    run.kill()                              # SIGKILL: the run can stop nothing
    run.communicate(timeout=60)
    deadline = time.monotonic() + 120       # the end of its input: it ends
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(child), "the figure process outlived the run killed outright"


def test_by_default_the_figure_process_is_started_only_with_a_core_free(monkeypatch):
    from problems.granular.app import figure_process as fp

    monkeypatch.delenv(fp.ENVIRONMENT, raising=False)
    assert fp.enabled(cores=2, load=0.4) and fp.enabled(cores=8, load=6.9)
    assert not fp.enabled(cores=2, load=1.2) and not fp.enabled(cores=1, load=0.0)
    monkeypatch.setenv(fp.ENVIRONMENT, "1")
    assert fp.enabled(cores=2, load=5.0)
    monkeypatch.setenv(fp.ENVIRONMENT, "0")
    assert not fp.enabled(cores=8, load=0.0)
