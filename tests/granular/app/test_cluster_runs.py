"""Sweeps and ensembles on a cluster give the local pool's numbers: a
``dask.distributed`` cluster of two worker processes (``LocalCluster``, the
same scheduler and workers as on many hosts) and an MPI pool under
``mpiexec -n 3 python -m mpi4py.futures``.  (The retry of a lost worker is
tested on the local pool, tests/granular/app/test_executor.py and
test_lost_runs.py, and on dask, test_dask_lost_worker.py.)

Tiny grids and t_end = 5 so that each command takes seconds; every cell
of the tables is compared as text, the wall times excepted, and every
run's profiles.npz bit for bit."""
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
ENSEMBLE = ["ensemble", "--vary", "mu_w=0.2:0.3", "--vary", "I0=0.25:0.3", "--samples", "3",
            "--angle", "28", "--grid", "3x10", "--t-end", "5", "--seed", "7", "--quiet"]
SWEEP = ["sweep", "--angles", "27", "29", "--grid", "3x10", "--t-end", "5", "--no-plots",
         "--quiet"]
#: Columns that differ from one run to the next whatever the executor.
TIMED = {"wall_time_s"}


def cli(args, cwd, launch=()):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run([*launch, sys.executable, *(["-m", "mpi4py.futures"] if launch
                                                      else []),
                           "-m", "problems.granular.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    return done


def table(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def assert_same_numbers(a: list[dict], b: list[dict]) -> None:
    """Every cell equal: the CSV text of every cell but the wall times is
    the same (the digits the table writes)."""
    assert len(a) == len(b) > 0
    for row_a, row_b in zip(a, b):
        assert row_a.keys() == row_b.keys()
        for key in row_a.keys() - TIMED:
            assert row_a[key] == row_b[key], (key, row_a[key], row_b[key])


def assert_same_profiles(a: Path, b: Path) -> None:
    """Every run's ``profiles.npz`` under ``a`` and ``b``: the same arrays,
    bit for bit (the doubles' bytes)."""
    names = sorted(p.relative_to(a) for p in a.glob("*/profiles.npz"))
    assert names and names == sorted(p.relative_to(b) for p in b.glob("*/profiles.npz"))
    for name in names:
        with np.load(a / name) as x, np.load(b / name) as y:
            assert sorted(x.files) == sorted(y.files), name
            for key in x.files:
                assert x[key].dtype == y[key].dtype and x[key].shape == y[key].shape
                assert x[key].tobytes() == y[key].tobytes(), (str(name), key)


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    """The ensemble and the sweep on the local pool of two processes."""
    folder = tmp_path_factory.mktemp("local")
    cli(ENSEMBLE + ["--jobs", "2", "--out", "e"], folder)
    cli(SWEEP + ["--jobs", "2", "--out", "s"], folder)
    ensemble, sweep = table(folder / "e" / "ensemble.csv"), table(folder / "s" / "summary.csv")
    assert [r["status"] for r in ensemble] == ["finished"] * 3
    vs = [float(r["Vs"]) for r in sweep]
    assert [r["state"] for r in sweep] == ["finished"] * 2 and 0 < vs[0] < vs[1]
    return ensemble, sweep, folder


def test_dask_gives_the_local_pool_numbers(local, dask_cluster, tmp_path):
    address = f"dask:{dask_cluster.scheduler_address}"
    cli(ENSEMBLE + ["--executor", address, "--out", "e"], tmp_path)
    cli(SWEEP + ["--executor", address, "--out", "s"], tmp_path)
    assert_same_numbers(table(tmp_path / "e" / "ensemble.csv"), local[0])
    assert_same_numbers(table(tmp_path / "s" / "summary.csv"), local[1])
    for out in ("e", "s"):
        assert_same_profiles(tmp_path / out, local[2] / out)
    record = json.loads((tmp_path / "e" / "ensemble.json").read_text())
    assert record["executor"] == address and "distributed" in record["versions"]
    assert [m["status"] for m in record["members"]] == ["finished"] * 3


def test_mpi_pool_gives_the_local_pool_numbers(local, tmp_path):
    # mpi4py and MPICH come with the petsc extra's set-up: fail, never skip, without them
    import mpi4py  # noqa: F401
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    launch = ["mpiexec", "-n", "3"]
    cli(ENSEMBLE + ["--executor", "mpi", "--out", "e"], tmp_path, launch)
    cli(SWEEP + ["--executor", "mpi", "--out", "s"], tmp_path, launch)
    assert_same_numbers(table(tmp_path / "e" / "ensemble.csv"), local[0])
    assert_same_numbers(table(tmp_path / "s" / "summary.csv"), local[1])
    for out in ("e", "s"):
        assert_same_profiles(tmp_path / out, local[2] / out)
    record = json.loads((tmp_path / "e" / "ensemble.json").read_text())
    assert record["executor"] == "mpi" and "mpi4py" in record["versions"]
    run = json.loads((tmp_path / "e" / "member_0000" / "run.json").read_text())
    assert run.get("mpi_ranks", 1) == 1           # each member alone on its rank
    assert np.isfinite(float(table(tmp_path / "e" / "ensemble.csv")[0]["Q"]))
