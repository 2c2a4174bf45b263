"""Under ``mpiexec -n N`` (N > 1) only ``run --backend petsc`` runs (one
solve over the ranks); every other command or setting is refused with one
message and exit 2 on every rank, nothing written."""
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


def _mpiexec(args, tmp_path):
    # mpiexec comes with MPICH, which the test set-up installs for PETSc: fail, never skip
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    return subprocess.run(["mpiexec", "-n", "2", sys.executable, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, env=_clean_env())


def test_one_rank_runs(tmp_path):
    out = subprocess.run([sys.executable, *RUN, "--out", str(tmp_path / "r")], cwd=ROOT,
                         capture_output=True, text=True, timeout=120,
                         env=_clean_env(PMI_SIZE="1", PMI_RANK="0"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "r" / "run.json").exists()


@pytest.mark.parametrize("extra, said", [
    ([], "--backend ida runs in one process; allowed on several ranks: --backend petsc"),
    (["--backend", "petsc", "--form", "dae"], "--form dae runs in one process"),
    (["--backend", "petsc", "--angle-step", "2:29"], "an angle schedule"),
])
def test_what_runs_in_one_process_is_refused_on_two_ranks(tmp_path, extra, said):
    out = _mpiexec([*RUN, *extra, "--out", str(tmp_path / "r")], tmp_path)
    assert out.returncode == 2, out.stderr
    assert out.stderr.count("error: started on 2 MPI ranks (mpiexec -n 2)") == 1
    assert said in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "r").exists()


def test_other_commands_are_refused_on_two_ranks(tmp_path):
    out = _mpiexec(["-m", "problems.granular.cli", "budget", "--angle", "28"], tmp_path)
    assert out.returncode == 2
    assert out.stderr.count("granular-flow budget runs in one process") == 1
