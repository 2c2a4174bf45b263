"""Hostile PETSc and MPI cases of ``granular-flow run --backend petsc``:
option strings PETSc cannot read (exit 2 naming the option, nothing
written), PETSc's sequential LU asked of two ranks, and a signal to one rank
of ``mpiexec -n 2``: the run ends in a bounded time, non-zero, with
``run.json`` saying how and no lock left."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
RUN = ["-m", "problems.granular.cli", "run", "--angle", "28", "--grid", "8x40", "--t-end", "1",
       "--backend", "petsc", "--quiet", "--no-plots"]


def _env():
    return {**{k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "OMPI_", "MPI_"))},
            "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def _launch(ranks: int) -> list[str]:
    # mpiexec comes with MPICH, which the test set-up installs for PETSc: fail, never skip
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    return ["mpiexec", "-n", str(ranks)] if ranks > 1 else []


def _run(args, cwd, ranks=1):
    return subprocess.run([*_launch(ranks), sys.executable, *RUN, *args], cwd=cwd,
                          capture_output=True, text=True, timeout=180, env=_env())


@pytest.mark.parametrize("ranks", [1, 2])
@pytest.mark.parametrize("petsc,says", [
    ("-ts_type nonsense", "-ts_type nonsense: not a TS type"),
    ("-pc_type", "Unable to find requested PC type"),
    ("-snes_type newtonls -ksp_type", "Unable to find requested KSP type"),
])
def test_an_option_string_petsc_cannot_read_exits_2_and_writes_nothing(tmp_path, ranks, petsc,
                                                                      says):
    done = _run(["--petsc", petsc, "--out", "r"], tmp_path, ranks)
    assert done.returncode == 2, done.stderr
    assert "--petsc" in done.stderr and says in done.stderr, done.stderr
    assert done.stderr.count("error:") == 1 and "Traceback" not in done.stderr
    assert os.listdir(tmp_path) == []


def test_petscs_sequential_lu_on_two_ranks_is_refused_naming_what_runs_there(tmp_path):
    done = _run(["--petsc", "-pc_type lu", "--out", "r"], tmp_path, ranks=2)
    assert done.returncode == 2, done.stderr
    assert "-pc_type lu" in done.stderr and "2 ranks" in done.stderr, done.stderr
    assert "bjacobi" in done.stderr and "Traceback" not in done.stderr
    assert os.listdir(tmp_path) == []


def _rank_pids(out: Path) -> dict[int, int]:
    """rank -> process id of the ranks whose command line names ``out``."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
            environ = Path(f"/proc/{entry}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if os.fsencode(out) not in cmdline or b"problems.granular.cli" not in cmdline:
            continue
        rank = [e for e in environ if e.startswith(b"PMI_RANK=")]
        if rank:
            found[int(rank[0].split(b"=")[1])] = int(entry)
    return found


def _started(proc, out: Path) -> dict[int, int]:
    """Wait until the run writes its outputs on both ranks; their pids."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if (out / "timeseries.csv").exists() and len((out / "timeseries.csv").read_text()
                                                     .splitlines()) >= 2:
            pids = _rank_pids(out)
            if len(pids) == 2:
                return pids
        time.sleep(0.05)
    raise AssertionError(f"the run did not start: {proc.communicate()}")


@pytest.mark.parametrize("rank", [0, 1])
def test_sigterm_to_one_rank_stops_both_and_run_json_says_interrupted(tmp_path, rank):
    out = tmp_path / "r"
    args = [a if a != "1" else "400" for a in RUN]          # --t-end 400: caught while it runs
    proc = subprocess.Popen([*_launch(2), sys.executable, *args, "--out", str(out)],
                            cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        pids = _started(proc, out)
        os.kill(pids[rank], signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "interrupted", record["state"]
    assert "SIGTERM" in record["message"] and record["t_reached"] < 400
    assert ("to another rank" in record["message"]) == (rank == 1), record["message"]
    assert not (out / ".granular-flow.lock").exists()
    assert {"run.nc", "profiles.npz"} <= set(os.listdir(out))
    assert "None" not in err, err


@pytest.mark.parametrize("rank", [0, 1])
def test_sigkill_to_one_rank_ends_the_run_with_a_record_that_says_so_and_no_lock(tmp_path,
                                                                               rank):
    """MPICH's launcher kills every rank when one is killed outright: the
    watcher rank 0 started finishes run.json and removes the lock."""
    out = tmp_path / "r"
    args = [a if a != "1" else "400" for a in RUN]
    proc = subprocess.Popen([*_launch(2), sys.executable, *args, "--out", str(out)],
                            cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        pids = _started(proc, out)
        os.kill(pids[rank], signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode != 0
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and (out / ".granular-flow.lock").exists():
        time.sleep(0.1)
    assert not (out / ".granular-flow.lock").exists()
    record = json.loads((out / "run.json").read_text())
    assert record["state"] == "crashed" and "killed outright" in record["message"], record
    rows = (out / "timeseries.csv").read_text().splitlines()
    assert record["t_reached"] == float(rows[-1].split(",")[0])
    assert set(record["files"]) <= set(os.listdir(out))
    assert not [n for n in os.listdir(out) if n.endswith(".tmp")]
    # the folder is free again: a new run there with --overwrite is not refused as in use
    again = _run(["--out", "r", "--overwrite"], tmp_path)
    assert again.returncode == 0, again.stderr


def test_a_rank_signalled_as_the_command_starts_does_not_leave_the_other_waiting(tmp_path):
    """Rank 1 ends on SIGTERM before rank 0 enters PETSc's start, a collective
    call rank 1 never makes: without a bound rank 0 waits there for ever.
    Rank 1 waits for the others a bounded time, then aborts every rank.  If
    rank 0 meets rank 1's wait first (its input checkpoint is the same
    collective call), rank 0 hears of the failure there and stops instead:
    which of the two comes first depends on the machine's load."""
    driver = Path(__file__).with_name("mpi_signalled_rank.py")
    started = time.monotonic()
    done = subprocess.run([*_launch(2), sys.executable, str(driver), *RUN[2:], "--out", "r"],
                          cwd=tmp_path, env=_env(), capture_output=True, text=True,
                          timeout=120)
    assert done.returncode != 0, done.stderr
    aborted = "did not end within" in done.stderr and "aborting every rank" in done.stderr
    heard = "rank 1 of 2 failed: terminated (SIGTERM)" in done.stderr
    assert aborted or heard, done.stderr
    assert time.monotonic() - started < 100
    assert not (tmp_path / "r" / ".granular-flow.lock").exists()
