"""Every command of docs/ensembles.md, run as shown: a dask scheduler, two
workers and an ensemble on them; the same ensemble under ``mpiexec -n 3
python -m mpi4py.futures``.  Each ensemble's table must be the one
docs/cli.md shows for the same ensemble on the local pool (checked by
:func:`tests.test_documented_commands.ensemble_as_shown`), and the same
ensemble's on ``local:2``: every cell's text but the wall time, and every
member's profiles.npz bit for bit."""
from __future__ import annotations

import csv
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.granular.app.test_cluster_runs import assert_same_profiles
from tests.test_documented_commands import Done, ensemble_as_shown

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "ensembles.md"
SCHEDULER = "dask scheduler --port 8786 --no-dashboard"
WORKERS = "dask worker tcp://127.0.0.1:8786 --nworkers 2 --nthreads 1 --no-dashboard"
ON_DASK = ("granular-flow ensemble --vary mu_w=0.2:0.3 --vary I0=0.25:0.3 --samples 4 "
           "--angle 28 --grid 4x20 --t-end 10 --executor dask:tcp://127.0.0.1:8786 --out e")
ON_MPI = ("mpiexec -n 3 python -m mpi4py.futures -m problems.granular.cli ensemble --vary "
          "mu_w=0.2:0.3 --vary I0=0.25:0.3 --samples 4 --angle 28 --grid 4x20 --t-end 10 "
          "--executor mpi --out e")
#: The same ensemble on the local pool of two processes.
ON_LOCAL = ON_DASK.replace("--executor dask:tcp://127.0.0.1:8786", "--executor local:2")


def shown_shell_lines() -> list[str]:
    """The lines of the document's shell blocks (fences without a language)."""
    lines, inside = [], None
    for raw in DOC.read_text().splitlines():
        text = raw.strip()
        if text.startswith("```"):
            inside = None if inside is not None else text[3:].strip()
            continue
        if inside == "" and text:
            lines.append(" ".join(text.split()))
    return lines


def env() -> dict:
    return {**os.environ, "MPLBACKEND": "Agg",
            "PATH": os.pathsep.join([str(Path(sys.executable).parent), os.environ["PATH"]]),
            "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get(
                "PYTHONPATH")])])}


def program(text: str) -> list[str]:
    """A shown command's words, with this environment's programs."""
    words = shlex.split(text)
    if words[0] == "granular-flow":
        return [sys.executable, "-m", "problems.granular.cli", *words[1:]]
    if words[0] == "dask":
        return [str(Path(sys.executable).with_name("dask")), *words[1:]]
    if words[0] == "mpiexec":
        return [shutil.which("mpiexec"), *[sys.executable if w == "python" else w
                                           for w in words[1:]]]
    raise AssertionError(text)


def run(text: str, folder: Path) -> Done:
    done = subprocess.run(program(text), cwd=folder, env=env(), capture_output=True,
                          text=True, timeout=1500)
    result = Done(text, done.returncode, done.stdout, done.stderr, folder)
    assert done.returncode == 0 and "Traceback" not in done.stderr, str(result)
    return result


def cells(folder: Path) -> list[dict]:
    """The rows of ``folder/e/ensemble.csv`` as text, without the wall times."""
    with open(folder / "e" / "ensemble.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_time_s"}
                for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def on_the_local_pool(tmp_path_factory) -> Path:
    """The shown ensemble on ``local:2`` (its folder): what a cluster's must equal."""
    folder = tmp_path_factory.mktemp("local")
    ensemble_as_shown(run(ON_LOCAL, folder))
    return folder


def assert_the_local_pools(folder: Path, local: Path) -> None:
    assert cells(folder) == cells(local)
    assert_same_profiles(folder / "e", local / "e")


def test_the_document_shows_these_commands_and_no_other():
    assert shown_shell_lines() == [SCHEDULER, WORKERS, ON_DASK, ON_MPI]


def test_an_ensemble_on_a_dask_cluster_as_shown(on_the_local_pool, tmp_path):
    import distributed
    started = []
    try:
        for text in (SCHEDULER, WORKERS):
            started.append(subprocess.Popen(program(text), cwd=tmp_path, env=env(),
                                            stdout=subprocess.DEVNULL,
                                            stderr=subprocess.DEVNULL))
        with distributed.Client("tcp://127.0.0.1:8786", timeout=300) as client:
            client.wait_for_workers(2, timeout=600)
        ensemble_as_shown(run(ON_DASK, tmp_path))
        assert_the_local_pools(tmp_path, on_the_local_pool)
    finally:
        for process in reversed(started):       # the workers first, then the scheduler
            process.terminate()
            try:
                process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def test_an_ensemble_under_mpiexec_as_shown(on_the_local_pool, tmp_path):
    # mpi4py and MPICH come with the petsc extra's set-up: fail, never skip, without them
    assert shutil.which("mpiexec"), "mpiexec is missing: scripts/install-petsc installs mpich"
    ensemble_as_shown(run(ON_MPI, tmp_path))
    assert_the_local_pools(tmp_path, on_the_local_pool)
