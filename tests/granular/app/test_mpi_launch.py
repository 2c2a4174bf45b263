"""Under ``mpiexec -n N`` (N > 1) every command is refused with one message
and exit 2 on every rank, nothing written: the runs are serial, and each rank
would repeat the whole run into the same folder."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
RUN = ["-m", "problems.granular.cli", "run", "--angle", "28", "--grid", "4x20", "--t-end",
       "5", "--quiet"]


def _clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "OMPI_", "MPI_"))}
    return {**env, **extra}


@pytest.mark.parametrize("rank", ["0", "1"])
def test_a_rank_of_several_is_refused(tmp_path, rank):
    out = subprocess.run([sys.executable, *RUN, "--out", str(tmp_path / "r")], cwd=ROOT,
                         capture_output=True, text=True, timeout=60,
                         env=_clean_env(PMI_SIZE="2", PMI_RANK=rank))
    assert out.returncode == 2
    said = out.stderr.strip()
    assert (said.startswith("granular-flow: error: started on 2 MPI ranks") if rank == "0"
            else said == "")
    assert not (tmp_path / "r").exists()


def test_one_rank_runs(tmp_path):
    out = subprocess.run([sys.executable, *RUN, "--out", str(tmp_path / "r")], cwd=ROOT,
                         capture_output=True, text=True, timeout=120,
                         env=_clean_env(PMI_SIZE="1", PMI_RANK="0"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "r" / "run.json").exists()


def test_under_mpiexec_two_ranks_give_one_message_and_exit_2(tmp_path):
    # mpiexec comes with MPICH, which the test set-up installs for PETSc: fail, never skip
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    out = subprocess.run(["mpiexec", "-n", "2", sys.executable, *RUN, "--out",
                          str(tmp_path / "r")], cwd=ROOT, capture_output=True, text=True,
                         timeout=120, env=_clean_env())
    assert out.returncode == 2
    assert out.stderr.count("started on 2 MPI ranks") == 1
    assert not (tmp_path / "r").exists()
