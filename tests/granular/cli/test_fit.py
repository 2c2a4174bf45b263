"""``granular-flow fit`` on the command line: bad data exits 2 naming the
file's line and column with nothing written; an interrupted fit keeps its
iterations and ``--resume`` ends where an uninterrupted fit ends."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from problems.granular.cli import main

from ..studies.fit_synthetic import write_steady

ROOT = Path(__file__).resolve().parents[3]
TINY = ["--grid", "4x12", "--t-end", "60"]
GOOD = "theta,Q,sigma\n28,9.1,0.1\n29.5,18,0.2\n"


@pytest.mark.parametrize("text, line, column", [
    ("theta,Q,sigma\n28,9.1,0.1\n29.5,nan,0.2\n", 3, "Q"),
    ("theta,Q,sigma\n28,9.1,-0.1\n", 2, "sigma"),
    ("theta,Q,sigma\n28,9.1,0.1\n29,12,0\n", 3, "sigma"),
    ("theta,Q,sigma\n28,9.1,0.1\n# a comment\n20,0.5,0.1\n", 4, "theta"),
    ("theta,sigma\n28,0.1\n", 1, "Q"),
    ("theta,Q,sigma,colour\n28,9.1,0.1,red\n", 1, "colour"),
    ("theta,t,Vs,Q\n28,5,,\n", 2, "Vs"),
    ("theta,Q\n28,9.1,3\n", 2, ""),
])
def test_bad_data_exits_2_naming_the_line_and_column(tmp_path, capsys, text, line, column):
    data = tmp_path / "data.csv"
    data.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--data", str(data), "--out", str(out), *TINY])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert f"line {line}" in err and column in err and "Traceback" not in err, err
    assert not out.exists()


def test_the_threshold_names_the_angle_and_the_allowed_range(tmp_path, capsys):
    data = tmp_path / "data.csv"
    data.write_text("theta,Q,sigma\n20.5,0.5,0.1\n")
    with pytest.raises(SystemExit):
        main(["fit", "--data", str(data), "--out", str(tmp_path / "out"), *TINY])
    err = capsys.readouterr().err
    assert "below the flow threshold" in err and "above 20.9 deg" in err


@pytest.mark.parametrize("args, words", [
    (["--params", "mu_x"], "--params 'mu_x'"),
    (["--bounds", "mu_w=0.5:0.1"], "LOW < HIGH"),
    (["--bounds", "mu_w=0.1:0.5", "--start", "mu_w=0.9"], "outside --bounds"),
    (["--bounds", "mu_s=0.3:0.4"], "not fitted"),
    (["--units", "cgs"], "invalid choice"),
    (["--jacobian", "adjoint"], "--jacobian 'adjoint' is invalid: allowed differences, "
                                "sensitivities"),
    (["--jacobian", "sensitivities"], "--jacobian sensitivities needs the PETSc TS backend's "
                                      "forward sensitivities: allowed with --backend petsc "
                                      "(got --backend ida)"),
    (["--jacobian", "sensitivities", "--backend", "cvode"], "(got --backend cvode)"),
])
def test_bad_options_exit_2(tmp_path, capsys, args, words):
    data = tmp_path / "data.csv"
    data.write_text(GOOD)
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--data", str(data), "--out", str(tmp_path / "out"), *TINY, *args])
    assert exc.value.code == 2 and words in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_si_units_give_the_fit_of_the_same_data_in_model_units(tmp_path):
    from problems.granular.model.params import GRAIN_DIAMETER_M, VELOCITY_UNIT_M_S
    from problems.granular.studies.fit_data import read_data

    scale = VELOCITY_UNIT_M_S * GRAIN_DIAMETER_M
    (tmp_path / "si.csv").write_text(f"theta,Q,sigma\n28,{9.1 * scale!r},{0.1 * scale!r}\n")
    (tmp_path / "model.csv").write_text("theta,Q,sigma\n28,9.1,0.1\n")
    si, model = read_data(tmp_path / "si.csv", "si"), read_data(tmp_path / "model.csv")
    assert si.values == pytest.approx(model.values, rel=1e-12)
    assert si.sigmas == pytest.approx(model.sigmas, rel=1e-12)


def _command(data, out, *extra):
    return [sys.executable, "-m", "problems.granular.cli", "fit", "--data", str(data),
            "--bounds", "mu_w=0.15:0.35", "--start", "mu_w=0.3", *TINY, "--out", str(out),
            *extra]


def test_interrupted_fit_resumes_to_the_uninterrupted_result(tmp_path):
    from ..studies.fit_synthetic import steady_q

    angles = (27.03, 28.85, 31.2)
    q = steady_q(tmp_path, {"mu_w": 0.25}, angles=angles, bounds={"mu_w": (0.15, 0.35)},
                 t_end=60.0)
    data = write_steady(tmp_path / "data.csv", angles, q)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    whole = subprocess.run(_command(data, tmp_path / "whole"), env=env, capture_output=True,
                           text=True, timeout=600)
    assert whole.returncode == 0, whole.stderr
    expected = json.loads((tmp_path / "whole" / "fit.json").read_text())

    # The signal goes as "iteration 1:" is read (the fit has most of its
    # work left then: at "iteration 2:" about a second was left, which a
    # loaded machine let it finish before the signal landed); should it
    # finish anyway (exit 0, fit.json "done"), the cut is tried again in a
    # new folder, up to three times.  A Ctrl-C that were lost would finish
    # every attempt.
    for attempt in range(3):
        cut = tmp_path / f"cut{attempt}"
        proc = subprocess.Popen(_command(data, cut), env=env, stderr=subprocess.PIPE, text=True)
        seen = []
        for line in proc.stderr:
            seen.append(line)
            if "iteration 1:" in line:
                proc.send_signal(signal.SIGINT)
                break
        rest = proc.stderr.read()
        status = proc.wait(timeout=120)
        if status == 0 and json.loads((cut / "fit.json").read_text())["status"] == "done":
            continue
        break
    assert status == 130, "".join(seen) + rest
    assert "--resume continues" in rest and "Traceback" not in rest, rest
    kept = json.loads((cut / "fit.json").read_text())
    assert kept["status"] == "interrupted" and len(kept["history"]) >= 1
    assert (cut / "evaluations.jsonl").stat().st_size > 0
    assert not (cut / "residuals.csv").exists()

    resumed = subprocess.run(_command(data, cut, "--resume"), env=env, capture_output=True,
                             text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    final = json.loads((cut / "fit.json").read_text())
    assert final["status"] == "done" and final["runs_replayed"] > 0
    assert final["parameters"] == expected["parameters"]
    assert final["iterations"] == expected["iterations"]
    assert final["command"] == expected["command"][:-1] + [str(cut)]
    assert "--resume" in final["resumed_by"]
    assert (cut / "residuals.csv").read_text() == (tmp_path / "whole" / "residuals.csv").read_text()

    # a finished fit is not resumed, and other data are refused: exit 2
    again = subprocess.run(_command(data, cut, "--resume"), env=env, capture_output=True,
                           text=True, timeout=600)
    assert again.returncode == 2 and "is finished" in again.stderr


def test_resume_refuses_other_data(tmp_path):
    data = tmp_path / "data.csv"
    data.write_text(GOOD)
    out = tmp_path / "out"
    out.mkdir()
    (out / "fit.json").write_text(json.dumps({"command": ["granular-flow"], "files": ["fit.json"],
                                              "status": "interrupted",
                                              "inputs": {"data": {"sha256": "0"}}}))
    with pytest.raises(SystemExit) as exc:
        main(["fit", "--data", str(data), "--out", str(out), "--resume", *TINY])
    assert exc.value.code == 2
    assert sorted(os.listdir(out)) == ["fit.json"]
