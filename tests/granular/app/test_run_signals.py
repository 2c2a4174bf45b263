"""Signals that end ``granular-flow run``, sent to the real command in a
subprocess: during the end files (after the solve), a hang-up or another
signal that would kill the process, a Ctrl-C as the run starts, and the
figures of a short or interrupted run.  Every case leaves a ``run.json``
that says how the run ended, no lock file and no temporary file."""
from __future__ import annotations

import json
import signal
import time
from pathlib import Path

import pytest

from .test_safe_outputs import LONG, _started, cli

SMALL_PLOTTED = ["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
                 "--plots", "all"]


def _leftovers(out: Path) -> list[str]:
    """Lock files, temporaries and staging folders left in ``out``."""
    return [p.name for p in out.iterdir()
            if p.name.startswith(".") or p.name.endswith(".tmp") or "partial" in p.name]


def _state(out: Path) -> str | None:
    try:
        return json.loads((out / "run.json").read_text())["state"]
    except (OSError, ValueError, KeyError):
        return None


def _in_end_files(proc, out: Path) -> None:
    """Wait until the solve has ended (``run.json`` is no longer "running":
    the figures are being drawn), then stop the process so that the
    signals sent next are all taken there."""
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and proc.poll() is None:
        if _state(out) not in (None, "running"):
            proc.send_signal(signal.SIGSTOP)
            return
        time.sleep(0.01)
    raise AssertionError(f"the run ended before its end files could be caught: "
                         f"{proc.communicate()}")


@pytest.mark.parametrize("signum,status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_the_end_files_ends_the_run_interrupted_with_a_complete_solution(
        signum, status, tmp_path):
    run = cli(SMALL_PLOTTED + ["--out", "r"], tmp_path, wait=False)
    out = tmp_path / "r"
    _in_end_files(run, out)
    run.send_signal(signum)
    run.send_signal(signal.SIGCONT)
    _, err = run.communicate(timeout=120)
    assert run.returncode == status, err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted" and record["interrupted_during"] == "end files"
    assert "the solution is complete" in record["message"] and record["t_reached"] == 3.0
    assert {"run.nc", "profiles.npz"} <= set(record["end_files_written"])
    assert set(record["end_files_written"]) | set(record["end_files_not_written"]) >= {
        "summary.png", "wall_profiles.png"}
    for name in record["end_files_written"]:
        assert (out / name).exists(), name
    for name in record["end_files_not_written"]:
        assert not (out / name).exists(), name
    assert _leftovers(out) == [] and "Traceback" not in err


def test_a_second_signal_during_the_end_files_abandons_them_at_once(tmp_path):
    run = cli(SMALL_PLOTTED + ["--out", "r"], tmp_path, wait=False)
    out = tmp_path / "r"
    _in_end_files(run, out)
    run.send_signal(signal.SIGINT)      # both pending: taken one after the other
    run.send_signal(signal.SIGTERM)
    run.send_signal(signal.SIGCONT)
    _, err = run.communicate(timeout=120)
    assert run.returncode in (130, 143), err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted" and "the solution is complete" in record["message"]
    assert "abandoned" in record["message"] and "run.nc" in record["end_files_written"]
    assert _leftovers(out) == [] and "Traceback" not in err


@pytest.mark.parametrize("name,status", [("SIGHUP", 129), ("SIGUSR1", 138)])
def test_a_hang_up_or_another_killing_signal_ends_the_run_with_its_end_files(name, status,
                                                                            tmp_path):
    run = cli(LONG + ["--out", "r"], tmp_path, wait=False)
    out = tmp_path / "r"
    _started(run, out)
    run.send_signal(getattr(signal, name))
    _, err = run.communicate(timeout=120)
    assert run.returncode == status, err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted" and name in record["message"]
    assert (out / "run.nc").exists() and (out / "profiles.npz").exists()
    assert _leftovers(out) == []


@pytest.mark.parametrize("delay", [0.0, 1.0])
def test_a_ctrl_c_as_the_run_starts_names_only_what_exists(delay, tmp_path):
    run = cli(SMALL_PLOTTED + ["--out", "r"], tmp_path, wait=False)
    # From the moment the folder is claimed (the program is past its imports,
    # whose duration depends on the machine's load), then ``delay`` later:
    # wherever the run is then, the message must be true.
    deadline = time.monotonic() + 120
    while not (tmp_path / "r").exists() and run.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(delay)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=120)
    out = tmp_path / "r"
    assert run.returncode in (0, 130), err
    if "kept in" in err:
        assert out.is_dir() and any(out.iterdir()), err
    if out.exists():
        assert _leftovers(out) == []
        assert _state(out) != "running"
    assert "Traceback" not in err


@pytest.mark.parametrize("times", ["0.4", "0,0.2"])
def test_the_figures_of_a_short_run_draw_without_warnings(times, tmp_path):
    scene = tmp_path / "short.toml"
    scene.write_text(f"[inclination]\nangle = 28.0\n[output]\ntimes = [{times}]\n"
                     if "," in times else "[inclination]\nangle = 28.0\n")
    extra = ["--t-end", times] if "," not in times else []
    res = cli(["run", str(scene), "--grid", "4x20", "--quiet", "--plots", "all", "--out", "r",
               *extra], tmp_path)
    assert res.returncode == 0, res.stderr
    assert "Warning" not in res.stderr and "Traceback" not in res.stderr
    out = tmp_path / "r"
    drawn = {p.name for p in out.glob("*.png")}
    if times == "0.4":
        assert {"summary.png", "wall_profiles.png"} <= drawn
    assert _leftovers(out) == []


def test_a_ctrl_c_after_a_few_outputs_draws_its_figures_without_warnings(tmp_path):
    run = cli(LONG[:-1] + ["--out", "r"], tmp_path, wait=False)     # plots on
    out = tmp_path / "r"
    _started(run, out, rows=1)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=180)
    assert run.returncode == 130, err
    assert "Warning" not in err and "Traceback" not in err
    assert _state(out) == "interrupted" and _leftovers(out) == []


def test_a_ctrl_c_inside_exec_ends_with_the_programs_status_not_the_signal(tmp_path):
    """Ctrl-C while an import builds a dataclass (code run by ``exec``):
    caught, the program answers 130; under ``python -m`` the interpreter
    must not then end by SIGINT instead (returncode -2)."""
    import os
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[3]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "tests.granular.app.interrupt_in_exec"], cwd=root,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 130, (done.returncode, done.stderr)
    assert "interrupted" in done.stderr and "Traceback" not in done.stderr
