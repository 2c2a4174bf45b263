"""The channel distributed over two MPI ranks (PETSc DMDA, mpiexec -n 2)
against the same solve in one process: Vs(t), Q(t) and the profiles, the
Jacobian entry by entry, partitions that put the wall, the surface or the
symmetry plane beside a rank boundary, and a failure on one rank only."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
CASES = Path(__file__).with_name("mpi_channel_cases.py")


def _mpi(*args, timeout=240) -> dict:
    # mpiexec comes with MPICH, which the test set-up installs for PETSc: fail, never skip
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "OMPI_", "MPI_"))}
    env["PYTHONPATH"] = str(ROOT)
    out = subprocess.run(["mpiexec", "-n", "2", sys.executable, str(CASES), *args], cwd=ROOT,
                         capture_output=True, text=True, timeout=timeout, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    assert len(lines) == 1, out.stdout          # rank 0 alone speaks
    return json.loads(lines[0])


@pytest.mark.parametrize("ownership", [
    None,                       # PETSc's choice: split in z
    [[6, 6], [16]],             # split in y
    [[10, 2], [16]],            # the wall column and the one beside it on their own rank
    [[2, 10], [16]],            # the two columns at the symmetry plane on their own rank
    [[12], [2, 14]],            # the two rows under the free surface on their own rank
])
def test_two_ranks_equal_one_process(ownership):
    got = _mpi("agreement", json.dumps(ownership))
    assert got["success"]
    assert got["steps"][0] == got["steps"][1]
    if ownership is not None:
        assert [got["partition"]["cells_y"], got["partition"]["cells_z"]] == ownership
    for key in ("Vs", "Q", "V_wall", "V_centre", "z_front", "h"):
        assert got[key] < 1e-8, (key, got)


def test_distributed_jacobian_equals_the_serial_one_entry_by_entry():
    got = _mpi("jacobian")
    assert got["global_rows"] == 12 * 16
    assert got["missing"] == 0
    assert got["entries"] == got["serial_nnz"]
    assert got["worst"] < 1e-14


def test_a_failure_on_one_rank_ends_both_without_a_hang():
    said = _mpi("rank_failure", timeout=120)["said"]
    assert said[1] == "ArithmeticError: made to fail on rank 1"
    assert said[0].startswith("RankFailure: rank 1 of 2 failed: ArithmeticError")


def test_the_python_api_distributes_over_comm(tmp_path):
    got = _mpi("api")
    assert got["mpi_ranks"] == 2
    assert got["rel"] < 1e-8
    assert got["refused"].startswith("comm over several ranks keeps the run in memory")
    assert not (ROOT / "never_written").exists()
