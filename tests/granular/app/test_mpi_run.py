"""``granular-flow run --backend petsc`` under ``mpiexec -n 2``: one solve
over both ranks whose outputs rank 0 writes once and which equal the same
run in one process; bad input and failures end both ranks with the same
exit status and one message."""
from __future__ import annotations

import csv
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[3]
RUN = ["-m", "problems.granular.cli", "run", "--angle", "28", "--grid", "12x16", "--t-end",
       "5", "--backend", "petsc", "--quiet", "--no-plots"]


def _env():
    return {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "OMPI_", "MPI_"))}


def _run(args, ranks=2):
    # mpiexec comes with MPICH, which the test set-up installs for PETSc: fail, never skip
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    launch = ["mpiexec", "-n", str(ranks)] if ranks > 1 else []
    return subprocess.run([*launch, sys.executable, *RUN, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=180, env=_env())


def _series(folder: Path) -> dict:
    with open(folder / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("t", "Vs", "Q")}


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "r"
    done = _run(["--out", str(out)], ranks=1)
    assert done.returncode == 0, done.stderr
    return _series(out)


@pytest.mark.parametrize("petsc", [None, "-da_processors_x 2 -da_processors_y 1"])
def test_two_ranks_write_once_what_one_process_computes(tmp_path, serial, petsc):
    out = tmp_path / "r"
    done = _run(["--out", str(out)] + ([] if petsc is None else ["--petsc", petsc]))
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("theta = 28 deg: reached the final time") == 1
    record = json.loads((out / "run.json").read_text())
    assert record["mpi_ranks"] == 2 and record["state"] == "finished"
    part = record["partition"]
    assert part["processors_y"] * part["processors_z"] == 2
    assert sum(part["cells_y"]) == 12 and sum(part["cells_z"]) == 16
    if petsc is not None:
        assert part["processors_y"] == 2
    got = _series(out)
    assert np.array_equal(got["t"], serial["t"])        # each output once, in order
    for k in ("Vs", "Q"):
        rel = np.max(np.abs(got[k] - serial[k])[1:] / np.abs(serial[k][1:]))
        assert rel < 1e-8, (k, rel)


@pytest.mark.parametrize("args, said", [
    (["--rtol", "-1"], "--rtol = -1.0 is invalid"),
    (["--petsc", "-pc_type nonsense"], "Unable to find requested PC type nonsense"),
    (["--petsc", "-da_processors_x 3"], "--petsc"),
    (["--petsc", "-pc_type lu"], "PETSc's own LU runs on one process"),
])
def test_bad_input_on_two_ranks_exits_2_with_one_message(tmp_path, args, said):
    done = _run(["--out", str(tmp_path / "r"), *args])
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("error:") == 1 and said in done.stderr
    assert "Traceback" not in done.stderr
    assert not (tmp_path / "r").exists()


def test_a_folder_rank_0_refuses_ends_both_ranks(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "keep.txt").write_text("x")
    done = _run(["--out", str(mine)])
    assert done.returncode == 2
    assert done.stderr.count("exists and is not empty") == 1
    assert [p.name for p in mine.iterdir()] == ["keep.txt"]


def test_a_solver_failure_ends_both_ranks_with_exit_1(tmp_path):
    out = tmp_path / "r"
    done = _run(["--out", str(out), "--option", "max_steps=5"])
    assert done.returncode == 1, done.stderr
    assert done.stderr.count("integration failed") == 1
    assert "the step limit max_steps = 5 was reached" in done.stderr
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "failed" and record["mpi_ranks"] == 2


@pytest.mark.parametrize("ranks", [1, 2])
def test_the_steady_stop_ends_a_petsc_run_where_it_asks(tmp_path, ranks):
    out = tmp_path / "r"
    done = _run(["--out", str(out), "--stop-steady", "0.3", "--steady-window", "0.5"],
                ranks=ranks)
    assert done.returncode == 0, done.stderr
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "finished"
    assert record["message"].startswith("stopped at the steady state at t = ")
    assert record["t_reached"] < 5


def test_a_failure_on_rank_1_only_is_said_by_rank_0(tmp_path):
    script = Path(__file__).with_name("mpi_failing_writer.py")
    env = {**_env(), "PYTHONPATH": str(ROOT)}
    done = subprocess.run(["mpiexec", "-n", "2", sys.executable, str(script), *RUN[2:],
                           "--out", str(tmp_path / "r")], cwd=ROOT, capture_output=True,
                          text=True, timeout=180, env=env)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("rank 1 of 2 failed: No space left on device") == 1
    assert "Traceback" not in done.stderr


def test_a_restart_from_a_stored_state_runs_on_two_ranks(tmp_path):
    first = tmp_path / "a"
    done = _run(["--out", str(first), "--fields", "5"], ranks=1)
    assert done.returncode == 0, done.stderr
    later = ["--angle", "29", "--depth", "35", "--t-end", "8", "--initial", str(first)]
    finals = []
    for ranks in (1, 2):
        out = tmp_path / f"b{ranks}"
        done = _run(["--out", str(out), *later], ranks=ranks)
        assert done.returncode == 0, done.stderr
        finals.append(json.loads((out / "run.json").read_text())["final"])
    for k in ("Vs", "Q"):
        assert abs(finals[1][k] - finals[0][k]) < 1e-8 * abs(finals[0][k])


def test_fields_from_two_ranks_equal_those_of_one_process(tmp_path):
    import xarray as xr
    fields = []
    for ranks in (1, 2):
        out = tmp_path / f"f{ranks}"
        done = _run(["--out", str(out), "--fields", "2,5"], ranks=ranks)
        assert done.returncode == 0, done.stderr
        with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
            fields.append((ds["field_time"].values.copy(), ds["V"].values.copy()))
    (t1, v1), (t2, v2) = fields
    assert t1.tolist() == t2.tolist() == [2.0, 5.0]
    assert v1.shape == v2.shape == (2, 16, 12)
    assert np.max(np.abs(v2 - v1)) < 1e-8 * np.max(np.abs(v1))
