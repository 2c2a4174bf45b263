"""The example of docs/fit.md, run as a reader would from the repository
root: the command in the block after ``<!-- fit-example -->`` exits 0 and
prints the numbers the document shows (values to their printed digits;
the standard error and chi2 within a few per cent, the iterations within
one: round-off may move the optimiser's last step)."""
from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
NUMBER = re.compile(r"[-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def documented_example():
    text = (ROOT / "docs" / "fit.md").read_text()
    block = text.split("<!-- fit-example -->", 1)[1].split("```", 2)[1]
    lines = [line for line in block.splitlines() if line.strip()]
    return lines[0], lines[1:]


def test_the_documented_example_prints_what_the_document_shows(tmp_path):
    command, printed = documented_example()
    words = shlex.split(command)
    assert words[:2] == ["granular-flow", "fit"]
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "-m", "problems.granular.cli", *words[1:], "--quiet"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr
    got = done.stdout.splitlines()
    assert (tmp_path / "fit_example" / "fit.json").is_file()
    value, std = map(float, NUMBER.findall(printed[0].split("=", 1)[1]))
    got_value, got_std = map(float, NUMBER.findall(got[0].split("=", 1)[1]))
    assert printed[0].split("=")[0] == got[0].split("=")[0]
    assert abs(got_value - value) <= 1e-5 and abs(got_std - std) <= 0.05 * std, got
    # "chi2 = X for N degrees of freedom; K iterations, R runs": the numbers after "="
    chi2, dof, iterations, runs = map(float, NUMBER.findall(printed[1].split("=", 1)[1]))
    g_chi2, g_dof, g_iterations, g_runs = map(float, NUMBER.findall(got[1].split("=", 1)[1]))
    assert g_dof == dof and abs(g_chi2 - chi2) <= 0.02 * chi2, got
    assert abs(g_iterations - iterations) <= 1 and abs(g_runs - runs) <= 14, got
