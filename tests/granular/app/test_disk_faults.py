"""A disk that fills up while ``granular-flow run`` writes one of its files,
injected at every write site in turn (``faulty_disk.py`` in a subprocess):
exit 2 with a message naming the file and the cause, ``run.json`` saying
``failed`` and why with a ``"files"`` list of what is there, the files
written before kept, and nothing temporary and no lock left."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
DRIVER = Path(__file__).with_name("faulty_disk.py")
RUN = ["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet", "--plots", "all"]
#: Every file of such a run, as it writes them (the figures last).
PRODUCT = ("run.json", "scene.toml", "timeseries.csv", "profiles.csv", "units.csv",
           "profiles.npz", "run.nc", "solver.log", "summary.png", "Vs.png", "Q.png", "h.png",
           "wall_profiles.png")


def faulty(args, cwd: Path, name: str, at_open: int = 1, at_write: int = 1):
    """``granular-flow ARGS`` whose ``at_write``-th write into ``name``
    (the ``at_open``-th time it is opened) finds the disk full."""
    env = {**os.environ, "FAULT_FILE": name, "FAULT_OPEN": str(at_open),
           "FAULT_WRITE": str(at_write),
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(DRIVER), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def leftovers(folder: Path) -> list[str]:
    """Lock files, temporaries and staging folders left in ``folder``."""
    return sorted(p.name for p in folder.rglob("*")
                  if p.name.startswith(".") or p.name.endswith(".tmp") or "partial" in p.name)


def says_no_space(done, path: Path) -> None:
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert f"{path.name} could not be written: No space left on device" in done.stderr, \
        done.stderr
    assert str(path) in done.stderr
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr


#: (file, which opening, which write, files that must be there afterwards)
SITES = [
    ("scene.toml", 1, 1, {"run.json"}),
    ("units.csv", 1, 1, {"run.json", "scene.toml", "timeseries.csv", "profiles.csv"}),
    ("timeseries.csv", 1, 3, {"run.json", "scene.toml", "units.csv", "profiles.npz", "run.nc"}),
    ("profiles.csv", 1, 3, {"run.json", "scene.toml", "timeseries.csv", "run.nc"}),
    ("profiles.npz", 1, 1, {"run.json", "timeseries.csv", "profiles.csv", "units.csv"}),
    ("run.nc", 1, 1, {"run.json", "timeseries.csv", "profiles.npz"}),
    ("run.json", 2, 1, {"timeseries.csv", "profiles.npz", "run.nc"}),      # the final record
    ("summary.png", 1, 1, {"run.json", "run.nc", "profiles.npz"}),
    ("Vs.png", 1, 1, {"summary.png", "run.nc"}),
    ("Q.png", 1, 1, {"summary.png", "Vs.png"}),
    ("h.png", 1, 1, {"summary.png", "Vs.png", "Q.png"}),
    ("wall_profiles.png", 1, 1, {"summary.png", "Vs.png", "Q.png", "h.png", "run.nc"}),
]


@pytest.mark.parametrize("name,at_open,at_write,kept", SITES, ids=[s[0] for s in SITES])
def test_a_full_disk_at_any_file_of_a_run_is_said_recorded_and_leaves_no_temporary(
        tmp_path, name, at_open, at_write, kept):
    out = tmp_path / "r"
    done = faulty(RUN + ["--out", "r"], tmp_path, name, at_open, at_write)
    says_no_space(done, out / name)
    there = set(os.listdir(out))
    assert leftovers(out) == [], there
    assert kept <= there, there
    if name != "run.json":
        assert name not in there or name.endswith(".csv"), there
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "failed" and record["success"] is False, record
    assert f"{name} could not be written: No space left on device" in record["message"]
    assert str(out / name) in record["message"]
    # the record lists what is there: every product file present, and no
    # other (solver.log is made only when a library prints)
    listed = set(record["files"])
    assert {n for n in there if n in PRODUCT} <= listed, (there, listed)
    assert listed - {"solver.log"} <= there, (there, listed)


@pytest.mark.parametrize("name", ["timeseries.csv", "profiles.csv"])
def test_a_csv_file_cut_by_a_full_disk_ends_with_its_last_whole_row(tmp_path, name):
    done = faulty(RUN + ["--no-plots", "--out", "r"], tmp_path, name, 1, 3)
    says_no_space(done, tmp_path / "r" / name)
    text = (tmp_path / "r" / name).read_text()
    assert text.endswith("\n")
    rows = [line.split(",") for line in text.splitlines()]
    assert len({len(r) for r in rows}) == 1, rows


def test_a_run_json_that_cannot_be_written_at_the_start_leaves_nothing(tmp_path):
    done = faulty(RUN + ["--out", "r"], tmp_path, "run.json", 1, 1)
    says_no_space(done, tmp_path / "r" / "run.json")
    assert os.listdir(tmp_path) == []          # the folder it created is gone again


@pytest.mark.parametrize("name", ["summary.csv", "sweep.nc", "sweep_Q.png"])
def test_a_full_disk_at_a_sweeps_own_files_is_said_and_keeps_its_runs(tmp_path, name):
    done = faulty(["sweep", "--angles", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
                   "--out", "s"], tmp_path, name)
    out = tmp_path / "s"
    says_no_space(done, out / name)
    assert name not in os.listdir(out) and leftovers(out) == []
    record = json.loads((out / "theta_28" / "run.json").read_text())
    assert record["state"] == "finished"
    assert (out / "sweep.json").exists()


def test_a_full_disk_while_a_study_writes_its_tables_names_the_file_and_stages_nothing(
        tmp_path):
    done = faulty(["study", "--angle", "28", "--grid", "4x20", "--t-end", "10", "--quiet",
                   "--grids", "x1", "--methods", "ida", "--fixed", "bdf2", "--tolerances",
                   "1e-4", "--dts", "0.5", "--repeats", "1", "--cache", "cache", "--out", "st"],
                  tmp_path, "work_precision.md")
    out = tmp_path / "st"
    says_no_space(done, out / "work_precision.md")
    # nothing of the study is published (its tables are moved in only when all
    # are whole): the folder it made is empty but for its log, or gone
    assert not out.exists() or set(os.listdir(out)) <= {"solver.log"}, os.listdir(out)


def test_a_full_disk_while_a_reference_is_cached_names_the_cache(tmp_path):
    done = faulty(["reference", "--angle", "28", "--grid", "4x20", "--t-end", "10",
                   "--kind", "time", "--cache", "cache"], tmp_path, "*.tmp.json")
    assert done.returncode == 2, done.stderr
    assert (f"the reference cache could not be written: No space left on device "
            f"({tmp_path / 'cache'})") in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert not list((tmp_path / "cache").glob("*[!p].json"))   # no entry without its data
    assert not list((tmp_path / "cache").glob("*.tmp.*"))       # and no temporary left
