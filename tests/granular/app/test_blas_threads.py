"""The program runs on one BLAS thread unless its caller's environment
says otherwise (problems.granular.entry.BLAS_THREADS), and sets it before
numpy, which reads it once, is imported, on both ways of starting it; an
MPI pool's workers, which mpiexec starts with the launching shell's
environment, are given the program's setting."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]


def _env(**extra):
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**env, **extra}


def _report(env) -> str:
    done = subprocess.run([sys.executable, "-m", "tests.granular.app.blas_threads"], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_one_blas_thread_by_default_set_before_numpy_is_imported():
    assert _report(_env()) == "OPENBLAS_NUM_THREADS=1 numpy_before_entry=False"


def test_the_callers_own_setting_is_kept():
    assert _report(_env(OPENBLAS_NUM_THREADS="2")).startswith("OPENBLAS_NUM_THREADS=2 ")


def test_python_m_reaches_the_entry_point_before_numpy():
    """``python -m problems.granular.cli`` imports the command-line package
    first: it must not import numpy on its own."""
    done = subprocess.run([sys.executable, "-c", "import sys, problems.granular.cli; "
                           "print('numpy' in sys.modules)"], cwd=ROOT, env=_env(),
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.strip() == "False", done.stderr


def test_an_mpi_pools_workers_run_on_the_programs_setting():
    """Launched from an environment without the variable: the first rank's
    program sets it, and its two workers run under the same."""
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    done = subprocess.run([shutil.which("mpiexec"), "-n", "3", sys.executable, "-m",
                           "mpi4py.futures", "-m", "tests.granular.app.mpi_blas_threads"],
                          cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["OPENBLAS_NUM_THREADS=1"] * 2, done.stdout
