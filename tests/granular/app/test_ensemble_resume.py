"""``granular-flow ensemble --resume`` and ``problems.granular.ensemble(...,
resume=True)``: an ensemble stopped by Ctrl-C once a member has finished,
then resumed, gives the table of the same ensemble run without a stop, to
the last digit, and leaves the members it kept byte for byte as they were;
a member is kept when its run ended with an answer (or failed by itself,
unless ``--rerun-failed``), every other one runs again; a folder that is
not the same ensemble's is refused with exit 2 and left as it was."""
from __future__ import annotations

import csv
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .ensemble_folders import finished_members

ROOT = Path(__file__).resolve().parents[3]
#: Four members of a second or two each (20 x 100 cells to t = 3000), one at a time.
SLOW = ["--vary", "mu_w=0.2:0.3", "--samples", "4", "--angle", "28", "--grid", "20x100",
        "--t-end", "3000", "--jobs", "1"]
#: Five members of a fraction of a second each.
FAST = ["--vary", "mu_w=0.2:0.3", "--samples", "5", "--angle", "28", "--grid", "3x10",
        "--t-end", "5", "--quiet"]
ENV = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}


def cli(args, cwd):
    return subprocess.run([sys.executable, "-m", "problems.granular.cli", "ensemble", *args],
                          cwd=cwd, env=ENV, capture_output=True, text=True, timeout=900)


def table(out: Path) -> list[dict]:
    """``ensemble.csv`` without the wall times (the one column a rerun changes)."""
    with open(out / "ensemble.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_time_s"}
                for row in csv.DictReader(f)]


def contents(folder: Path) -> dict:
    """Every file below ``folder``, by its relative path, with its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def set_state(run_json: Path, state: str, message: str = "") -> None:
    record = json.loads(run_json.read_text())
    record.update(state=state, message=message)
    run_json.write_text(json.dumps(record))


def test_an_interrupted_ensemble_resumed_equals_the_uninterrupted_one(tmp_path):
    proc = subprocess.Popen([sys.executable, "-m", "problems.granular.cli", "ensemble", *SLOW,
                             "--out", "e"], cwd=tmp_path, env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, process_group=0)
    out = tmp_path / "e"
    deadline = time.monotonic() + 300
    while not finished_members(out) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    assert finished_members(out), "no member finished"
    os.killpg(proc.pid, signal.SIGINT)                  # Ctrl-C, as a terminal sends it
    try:
        stdout, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError("the ensemble did not end after the signal") from None
    assert proc.returncode == 130, stdout + stderr
    states = [r["status"] for r in table(out)]
    assert "finished" in states and set(states) - {"finished"}, states
    assert set(states) <= {"finished", "interrupted", "not run"}, states
    kept = {name: contents(out / name) for name in finished_members(out)}

    resumed = cli([*SLOW, "--out", "e", "--resume"], tmp_path)
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "Traceback" not in resumed.stderr
    assert (f"resuming e: {len(kept)} member(s) kept, {4 - len(kept)} to run"
            in resumed.stdout), resumed.stdout
    for name, files in kept.items():                    # finished before: untouched
        assert contents(out / name) == files, name

    whole = cli([*SLOW, "--out", "whole"], tmp_path)
    assert whole.returncode == 0, whole.stderr
    assert table(out) == table(tmp_path / "whole")      # every value, every digit
    assert [r["status"] for r in table(out)] == ["finished"] * 4
    assert ((out / "sensitivity.csv").read_text()
            == (tmp_path / "whole" / "sensitivity.csv").read_text())
    record = json.loads((out / "ensemble.json").read_text())
    assert [m["status"] for m in record["members"]] == ["finished"] * 4
    assert record["resumed"][0]["run_again"] == [n for n in (f"member_{i:04d}" for i in range(4))
                                                if n not in kept]
    left = [p for p in out.rglob("*") if p.name.endswith((".lock", ".tmp"))]
    assert left == [], left


def test_resume_keeps_the_answers_and_reruns_the_rest(tmp_path):
    """Member 0 finished, 1 interrupted, 2 never started, 3 lost with its
    worker (run.json still says running), 4 failed by itself: a resume runs
    1, 2 and 3 again and keeps 4 failed (exit 1); --rerun-failed runs 4."""
    first = cli([*FAST, "--out", "e"], tmp_path)
    assert first.returncode == 0, first.stderr
    out = tmp_path / "e"
    original = table(out)
    set_state(out / "member_0001" / "run.json", "interrupted")
    shutil.rmtree(out / "member_0002")
    set_state(out / "member_0003" / "run.json", "running")
    set_state(out / "member_0004" / "run.json", "failed", "failed at t = 2: the solver gave up")
    (out / "notes.txt").write_text("mine")
    before = {name: contents(out / name) for name in ("member_0000", "member_0004")}

    done = cli([*FAST, "--out", "e", "--resume"], tmp_path)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "1 member(s) failed" in done.stderr and "Traceback" not in done.stderr
    rows = table(out)
    assert rows[:4] == original[:4]
    assert rows[4]["status"] == "failed" and "the solver gave up" in rows[4]["reason"]
    for name, files in before.items():
        assert contents(out / name) == files, name
    assert (out / "notes.txt").read_text() == "mine"
    record = json.loads((out / "ensemble.json").read_text())
    assert record["resumed"][0]["run_again"] == ["member_0001", "member_0002", "member_0003"]
    assert [m["status"] for m in record["members"]] == ["finished"] * 4 + ["failed"]

    again = cli([*FAST, "--out", "e", "--resume", "--rerun-failed"], tmp_path)
    assert again.returncode == 0, again.stdout + again.stderr
    assert table(out) == original
    assert contents(out / "member_0000") == before["member_0000"]
    assert json.loads((out / "ensemble.json").read_text())["resumed"][1]["run_again"] == [
        "member_0004"]


@pytest.fixture(scope="module")
def finished_ensemble(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("made")
    done = cli([*FAST, "--out", "e"], folder)
    assert done.returncode == 0, done.stderr
    set_state(folder / "e" / "member_0002" / "run.json", "interrupted")
    return folder / "e"


def _foreign_run(out: Path) -> None:
    record = json.loads((out / "member_0002" / "run.json").read_text())
    record["command"] = ["granular-flow", "run", "--angle", "28"]
    (out / "member_0002" / "run.json").write_text(json.dumps(record))


def _foreign_file(out: Path) -> None:
    record = json.loads((out / "member_0002" / "run.json").read_text())
    record["files"].remove("profiles.csv")
    (out / "member_0002" / "run.json").write_text(json.dumps(record))


def _old_record(out: Path) -> None:
    record = json.loads((out / "ensemble.json").read_text())
    del record["settings"]
    (out / "ensemble.json").write_text(json.dumps(record))


@pytest.mark.parametrize("args, change, words", [
    (["--out", "e", "--resume", "--t-end", "6"], None,
     "--resume: the setting output.t_end differs from the ensemble's in e (5.0 there, 6.0 "
     "now): allowed the same design and settings"),
    (["--out", "e", "--resume", "--grid", "4x10"], None, "the setting numerics.grid differs"),
    (["--out", "e", "--resume", "--samples", "6"], None,
     "--resume: --samples differs from the ensemble's in e (5 there, 6 now)"),
    (["--out", "e", "--resume", "--seed", "1"], None, "--resume: --seed differs"),
    (["--out", "e", "--resume", "--overwrite"], None,
     "--resume and --overwrite: allowed one of them"),
    (["--resume"], None, "--resume continues the ensemble in --out DIR: allowed with --out"),
    (["--out", "e", "--rerun-failed"], None, "--rerun-failed goes with --resume"),
    (["--out", "e/member_0000", "--resume"], None,
     "member_0000/ensemble.json is not an ensemble's record: allowed --out the folder of an "
     "ensemble"),
    (["--out", "nowhere", "--resume"], None, "--out nowhere is not a folder of an ensemble"),
    (["--out", "e", "--resume"], _foreign_run,
     "member_0002/run.json was not written by the ensemble in e (its command differs)"),
    (["--out", "e", "--resume"], _foreign_file,
     ("member_0002 with --resume: ", "member_0002/profiles.csv is not a file that "
                                     "granular-flow wrote")),
    (["--out", "e", "--resume"], _old_record, "records no settings"),
])
def test_resume_refuses_another_ensemble_or_folder_and_touches_nothing(
        finished_ensemble, tmp_path, args, change, words):
    shutil.copytree(finished_ensemble, tmp_path / "e")
    if change is not None:
        change(tmp_path / "e")
    before = contents(tmp_path)
    done = cli(_merged(args), tmp_path)
    assert done.returncode == 2, done.stdout + done.stderr
    for text in (words,) if isinstance(words, str) else words:
        assert text in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert contents(tmp_path) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]


def _merged(args):
    """FAST (without --quiet) with the flags of ``args`` given instead of its own."""
    base = FAST[:-1]
    for flag in ("--samples", "--t-end", "--grid"):
        if flag in args:
            i = base.index(flag)
            base = base[:i] + base[i + 2:]
    return [*base, *args]


def test_the_resumed_python_call_of_the_document(tmp_path, monkeypatch):
    """The block of docs/ensembles.md that resumes with granular.ensemble,
    run after the first block: every member kept, the same table."""
    text = (ROOT / "docs" / "ensembles.md").read_text()
    blocks = [b for b in re.findall(r"```python\n(.*?)```", text, re.S)
              if "granular.ensemble(" in b]
    first = next(b for b in blocks if "resume=True" not in b)
    again = next(b for b in blocks if "resume=True" in b)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(first, "docs/ensembles.md", "exec"), scope)
    made = scope["result"]
    member = tmp_path / "e" / "member_0001"
    kept = contents(member)
    set_state(tmp_path / "e" / "member_0002" / "run.json", "interrupted")
    exec(compile(again, "docs/ensembles.md", "exec"), scope)
    result = scope["result"]
    assert result["status"] == 0 and result["out"].name == "e"
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"}  # noqa: E731
                          for r in rows]
    assert strip(result["members"]) == strip(made["members"])
    assert contents(member) == kept
    record = json.loads((tmp_path / "e" / "ensemble.json").read_text())
    assert record["resumed"][0]["run_again"] == ["member_0002"]
