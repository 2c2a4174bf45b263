"""Inputs refused before anything is written: step controls that contradict
each other, magnitudes outside the model's meaningful range, values that
argparse would take for flags, and backends that are not installed."""
from __future__ import annotations

import os

import pytest

import problems.granular as granular
from problems.granular.cli import main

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
    return err.strip().splitlines()[-1]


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
