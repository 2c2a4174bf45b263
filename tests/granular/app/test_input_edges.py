"""Inputs at the edges of the newer options: a start inside the output
folder, figures of another format, a study method's own step limit, the
error estimate where it cannot be made, a scene's automatic grid with a
target error, and SIGTERM outside a run."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from problems.granular.cli import main

ROOT = Path(__file__).resolve().parents[3]
SMALL = ["--grid", "4x20", "--quiet", "--no-plots"]


def test_a_start_inside_the_output_folder_is_refused_and_touches_nothing(tmp_path, capsys):
    base = tmp_path / "base"
    assert main(["run", "--angle", "28", "--t-end", "10", "--fields", "all", "--out",
                 str(base)] + SMALL) == 0
    before = sorted(p.name for p in base.iterdir())
    for initial in (base, base / "run.nc"):
        with pytest.raises(SystemExit) as info:
            main(["run", "--angle", "28", "--t-end", "20", "--initial", str(initial),
                  "--out", str(base), "--overwrite"] + SMALL)
        assert info.value.code == 2
        assert "the run would replace the file it starts from" in capsys.readouterr().err
        assert sorted(p.name for p in base.iterdir()) == before


def test_overwrite_keeps_a_figure_of_another_format(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    (out / "Vs.pdf").write_text("a draft")
    assert main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "5", "--quiet",
                 "--plots", "all", "--out", str(out), "--overwrite"]) == 0
    assert (out / "Vs.pdf").read_text() == "a draft" and (out / "Vs.png").exists()


def test_a_study_method_may_set_its_own_step_limit(tmp_path):
    out = tmp_path / "s"
    assert main(["study", "--angle", "28", "--t-end", "5", "--cache", str(tmp_path / "c"),
                 "--repeats", "1", "--tolerances", "1e-4", "--fixed", "--grids", "x1",
                 "--methods", "cvode:max_steps=1e6", "--out", str(out)] + SMALL[:2] + ["--quiet"]) == 0


@pytest.mark.parametrize("args, says", [
    (["--grid", "2x3", "--t-end", "5"], "too small to coarsen"),
    (["--grid", "4x20", "--t-end", "0.5"], "--t-end > 1"),
    (["--grid", "4x20", "--t-end", "5", "--backend", "bdf2", "--dt", "0.5"],
     "allowed an adaptive backend"),
])
def test_an_error_estimate_that_cannot_be_made_is_refused(tmp_path, monkeypatch, capsys, args,
                                                          says):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--error-estimate", "--quiet"] + args)
    assert info.value.code == 2 and says in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_a_target_error_takes_a_scene_whose_grid_is_automatic(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[inclination]\nangle = 28.0\n[numerics]\ngrid = "auto"\n'
                     '[output]\nt_end = 5.0\n')
    assert main(["run", str(scene), "--target-error", "0.05", "--quiet", "--no-plots",
                 "--out", str(tmp_path / "r")]) == 0


def test_sigterm_ends_a_study_and_leaves_no_lock(tmp_path):
    out = tmp_path / "study"
    proc = subprocess.Popen(
        [sys.executable, "-m", "problems.granular.cli", "study", "--angle", "28", "--grid",
         "4x20", "--t-end", "20", "--grids", "x1", "x2", "--methods", "ida", "cvode",
         "--fixed", "bdf2", "--out", str(out), "--cache", str(tmp_path / "c"), "--quiet"],
        cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / ".granular-flow.lock").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert not (out / ".granular-flow.lock").exists()


def test_the_api_names_a_scene_of_the_wrong_type():
    import problems.granular as granular

    with pytest.raises(granular.InputError, match="run\\(angle=28\\)"):
        granular.run(42)
