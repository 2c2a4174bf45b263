"""Inputs refused before anything is written: step controls that contradict
each other, magnitudes outside the model's meaningful range, values that
argparse would take for flags, and backends that are not installed."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

import problems.granular as granular
from problems.granular.cli import main

ROOT = Path(__file__).resolve().parents[3]
BASE = ["--angle", "28", "--t-end", "2", "--grid", "4x20", "--no-plots", "--quiet"]


def refused(tmp_path, monkeypatch, capsys, args) -> str:
    """Run the CLI in an empty folder; it must exit 2 with a one-line
    error, no traceback, and leave the folder empty.  Returns the error."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(args)
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert os.listdir(tmp_path) == []
    lines = err.strip().splitlines()
    # the message, then where the help is
    assert lines[-1] == f"see granular-flow {args[0]} --help", err
    return lines[-2]


@pytest.mark.parametrize("options, says", [
    (["min_step=1", "max_step=0.5"], "allowed min_step <= max_step"),
    (["min_step=2"], "allowed min_step < the time span (2)"),
    (["first_step=0.5", "max_step=0.1"], "allowed first_step in [min_step, max_step]"),
    (["first_step=0.01", "min_step=0.1"], "allowed first_step in [min_step, max_step]"),
])
@pytest.mark.parametrize("backend", ["cvode", "ida"])
def test_step_controls_that_contradict_each_other_are_refused(tmp_path, monkeypatch, capsys,
                                                              options, says, backend):
    args = ["run", *BASE, "--backend", backend]
    for option in options:
        args += ["--option", option]
    err = refused(tmp_path, monkeypatch, capsys, args)
    assert "--option" in err and says in err


def test_the_api_refuses_contradicting_step_controls(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(granular.InputError, match="allowed min_step <= max_step"):
        granular.run(angle=28, t_end=2, grid=[4, 20], options={"min_step": 1.0, "max_step": 0.5})
    with pytest.raises(granular.InputError, match="min_step < the time span"):
        granular.run(angle=28, t_end=2, grid=[4, 20], options={"min_step": 5.0})
    assert os.listdir(tmp_path) == []


def test_a_minimum_step_without_a_maximum_reaches_the_solver(tmp_path, capsys):
    # 0 means no upper bound: the run starts, and a minimum step the flow
    # cannot keep is the solver's failure, said as one
    code = main(["run", *BASE, "--backend", "ida", "--option", "min_step=1",
                 "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert code == 1 and "integration failed" in err and "min step" in err, err
    assert "internal error" not in err


@pytest.mark.parametrize("flag, value, says", [
    ("--mu-w", "1e-300", "allowed 0 (frictionless walls) or a finite number >= 1e-06"),
    ("--depth", "1e308", "allowed a depth in [0.001, 1e+12] d"),
    ("--depth", "1e-300", "allowed a depth in [0.001, 1e+12] d"),
    ("--width", "1e-300", "allowed a width >= 0.001 d"),
    ("--t-end", "1e-300", "allowed 1e-06 <= t-end <= 1e+09"),
    ("--atol", "1e-300", "allowed 1e-20 <= atol <= 1e-08"),
])
def test_magnitudes_outside_the_model_s_range_are_refused_on_a_uniform_grid(
        tmp_path, monkeypatch, capsys, flag, value, says):
    err = refused(tmp_path, monkeypatch, capsys, ["run", *BASE, flag, value])
    assert err.startswith(f"granular-flow run: error: {flag}") and says in err


@pytest.mark.parametrize("flag, value", [("--mu-w", "1e-6"), ("--depth", "1e12"),
                                         ("--width", "1e-3"), ("--t-end", "1e-6")])
def test_the_range_s_ends_run(tmp_path, flag, value):
    # the later --t-end replaces the set-up's
    assert main(["run", *BASE, flag, value, "--out", str(tmp_path / "r")]) == 0


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf", "1e400"])
def test_a_steady_window_out_of_range_is_refused_without_the_steady_stop(tmp_path, monkeypatch,
                                                                         capsys, value):
    err = refused(tmp_path, monkeypatch, capsys, ["run", *BASE, "--steady-window", value])
    assert "--steady-window" in err and "allowed a finite window > 0" in err


@pytest.mark.parametrize("flag, value, says", [
    ("--angle", "-inf", "allowed degrees in the open interval (0, 90)"),
    ("--angle", "-1e-3", "allowed degrees in the open interval (0, 90)"),
    ("--angle", "-nan", "allowed degrees in the open interval (0, 90)"),
    ("--stop-steady", "-inf", "allowed 0 < RATE < 1"),
    ("--stop-steady", "-1E-3", "allowed 0 < RATE < 1"),
    ("--mu-w", "-Infinity", "--mu-w"),
])
def test_a_negative_number_in_any_form_is_a_value_not_a_flag(tmp_path, monkeypatch, capsys,
                                                             flag, value, says):
    err = refused(tmp_path, monkeypatch, capsys, ["run", *BASE, flag, value])
    assert err.startswith(f"granular-flow run: error: {flag}") and says in err
    assert "expected one argument" not in err and "unrecognized" not in err


def _hidden(stubs, *modules) -> dict:
    """The environment of a command that cannot import ``modules``: stand-in
    packages that raise ImportError come first on PYTHONPATH; no MPI
    launcher's variables."""
    for module in modules:
        (stubs / module).mkdir(parents=True)
        (stubs / module / "__init__.py").write_text(
            f"raise ImportError('{module} is not installed')\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "OMPI_", "MPI_"))}
    path = [str(stubs), str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**env, "PYTHONPATH": os.pathsep.join(path), "MPLBACKEND": "Agg"}


def _cli(args, cwd, env):
    done = subprocess.run([sys.executable, "-m", "problems.granular.cli", *args], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=300)
    assert "Traceback" not in done.stderr and "internal error" not in done.stderr, done.stderr
    return done


@pytest.mark.parametrize("args, flag", [
    (["reproduce", "--backend", "petsc", "--quick"], "--backend petsc"),
    (["study", "--angle", "28", "--grid", "4x20", "--t-end", "5", "--methods", "ida", "petsc",
      "--cache", "cache"], "--methods petsc"),
])
def test_a_backend_named_without_its_library_is_refused_at_once(tmp_path, args, flag):
    work = tmp_path / "work"
    work.mkdir()
    done = _cli(args, work, _hidden(tmp_path / "stubs", "petsc4py", "mpi4py"))
    assert done.returncode == 2, done.stderr
    assert f"error: {flag}: petsc4py is not installed" in done.stderr
    assert "scripts/setup-venv petsc" in done.stderr
    assert os.listdir(work) == []


def test_several_ranks_without_mpi4py_are_refused_with_the_install_hint(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    # what mpiexec -n 2 gives rank 0
    env = {**_hidden(tmp_path / "stubs", "mpi4py"), "PMI_SIZE": "2", "PMI_RANK": "0"}
    done = _cli(["run", *BASE, "--backend", "petsc"], work, env)
    assert done.returncode == 2, done.stderr
    *_, last, hint = done.stderr.strip().splitlines()
    assert hint == "see granular-flow run --help"
    assert last.startswith("granular-flow run: error: --backend petsc on 2 MPI ranks needs "
                           "mpi4py") and "scripts/setup-venv petsc" in last
    assert os.listdir(work) == []


@pytest.mark.parametrize("damage", ["junk npz", "junk json", "pickled npz"])
def test_a_damaged_reference_cache_entry_is_computed_again(tmp_path, capsys, damage):
    import numpy as np

    args = ["reference", "--angle", "28", "--grid", "4x20", "--t-end", "5", "--kind", "time",
            "--cache", str(tmp_path / "cache")]
    assert main(args) == 0
    (npz,) = (tmp_path / "cache").glob("*.npz")
    (record,) = (tmp_path / "cache").glob("*.json")
    if damage == "junk npz":
        npz.write_bytes(b"junk")
    elif damage == "junk json":
        record.write_text("{junk")
    else:
        # an object array is stored pickled: loading it could run code
        with open(npz, "wb") as f:
            np.savez(f, times=np.array([{"a": 1}], dtype=object))
    capsys.readouterr()
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "time reference" in out and "cached" not in out
    with np.load(npz, allow_pickle=False) as data:
        assert set(data) == {"times", "Vs", "Q"}
    assert main(args) == 0 and "cached" in capsys.readouterr().out
