"""``granular-flow ensemble`` and ``problems.granular.ensemble``: the
designs (seeded, stratified, complete), bad input refused with exit 2 and
nothing written, the folder rules of run and sweep, and the Python call of
docs/ensembles.md."""
from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from problems.granular.app.ensemble_design import make_design, parse_vary
from problems.granular.errors import InputError

ROOT = Path(__file__).resolve().parents[3]
SMALL = ["--angle", "28", "--grid", "3x10", "--t-end", "5", "--quiet"]


def cli(args, cwd):
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "problems.granular.cli", "ensemble", *args],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


def test_a_latin_hypercube_is_seeded_and_has_one_member_per_stratum():
    design = make_design(["mu_w=0.1:0.3", "I0=0.2:0.4"], "lhs", samples=8, seed=3)
    points = design.points()
    assert points.shape == (8, 2)
    assert np.array_equal(points, make_design(["mu_w=0.1:0.3", "I0=0.2:0.4"], "lhs",
                                              samples=8, seed=3).points())
    assert not np.array_equal(points, make_design(["mu_w=0.1:0.3", "I0=0.2:0.4"], "lhs",
                                                  samples=8, seed=4).points())
    for j, (low, high) in enumerate([(0.1, 0.3), (0.2, 0.4)]):
        strata = np.floor((points[:, j] - low) / (high - low) * 8).astype(int)
        assert sorted(strata) == list(range(8))


def test_a_grid_holds_every_combination_of_the_levels():
    points = make_design({"mu_w": (0.1, 0.3), "angle": (27, 29)}, "grid", levels=3).points()
    assert points.shape == (9, 2)
    assert sorted(set(points[:, 0].round(12))) == [0.1, 0.2, 0.3]
    assert sorted(set(points[:, 1].round(12))) == [27, 28, 29]


@pytest.mark.parametrize("vary, words", [
    ("mu_w=0.3:0.2", "reversed or equal: allowed finite LOW < HIGH"),
    ("mu_w=0.2:0.2", "reversed or equal"), ("phi=0.5:0.6", "allowed mu_w, mu_s, mu_2, I0, angle"),
    ("mu_w=0.2", "expected NAME=LOW:HIGH"), ("mu_w=a:b", "must be numbers")])
def test_a_bad_vary_is_refused_naming_the_flag(vary, words):
    with pytest.raises(InputError) as err:
        parse_vary(vary)
    assert str(err.value).startswith(f"--vary {vary!r}") and words in str(err.value)


@pytest.mark.parametrize("args, words", [
    (["--vary", "mu_w=0.4:0.1"], "--vary 'mu_w=0.4:0.1': the bounds of mu_w are reversed"),
    (["--vary", "depth=1:2"], "'depth' is not a parameter an ensemble varies: allowed mu_w"),
    (["--vary", "mu_w=-0.5:0.2"], "--vary mu_w=-0.5:0.2: --mu-w: mu_w = -0.5 is invalid: "
                                  "allowed 0 (frictionless walls) or"),
    (["--vary", "mu_s=0.3:0.9"], "--mu-s: mu_s = 0.9 is invalid: allowed 0 < mu_s < mu_2"),
    (["--vary", "angle=20:95"], "angle = 95.0 is invalid: allowed degrees in the open "
                                "interval (0, 90)"),
    (["--vary", "mu_w=0.2:0.3", "--samples", "0"], "--samples = 0 is invalid: allowed an "
                                                   "integer >= 1"),
    (["--vary", "mu_w=0.2:0.3", "--design", "grid", "--levels", "0"], "--levels = 0"),
    (["--vary", "mu_w=0.2:0.3", "--mu-w", "0.25"], "--vary mu_w=... and --mu-w: allowed one")])
def test_bad_input_exits_2_naming_the_flag_and_writes_nothing(args, words, tmp_path):
    fixed = SMALL[2:] if args[1].startswith("angle=") else SMALL     # the angle varies
    done = cli(args + fixed, tmp_path)
    assert done.returncode == 2, done.stderr
    assert words in done.stderr and "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_folder_that_holds_files_is_refused_and_overwrite_keeps_what_it_did_not_write(
        tmp_path):
    out = tmp_path / "e"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["--vary", "mu_w=0.2:0.3", "--samples", "2", *SMALL, "--out", "e"]
    refused = cli(args, tmp_path)
    assert refused.returncode == 2 and "exists and is not empty" in refused.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    done = cli(args + ["--overwrite"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert (out / "notes.txt").read_text() == "mine"
    first = (out / "ensemble.csv").read_text()
    again = cli(args + ["--overwrite"], tmp_path)     # its own files replaced, the same rows
    assert again.returncode == 0, again.stderr
    strip = lambda text: [row[:-2] for row in csv.reader(text.splitlines())]  # noqa: E731
    assert strip((out / "ensemble.csv").read_text()) == strip(first)
    (out / "sensitivity.csv").unlink()
    (out / "sensitivity.csv").write_text("someone else's")
    record = json.loads((out / "ensemble.json").read_text())
    record["files"].remove("sensitivity.csv")
    (out / "ensemble.json").write_text(json.dumps(record))
    foreign = cli(args + ["--overwrite"], tmp_path)
    assert foreign.returncode == 2 and "sensitivity.csv is not a file that granular-flow " \
                                       "wrote" in foreign.stderr
    assert (out / "sensitivity.csv").read_text() == "someone else's"


def test_the_python_call_of_the_document(tmp_path, monkeypatch):
    """The block of docs/ensembles.md that calls granular.ensemble, run as
    shown: the members of docs/cli.md's example table."""
    from tests.test_documented_commands import shown_ensemble_table

    text = (ROOT / "docs" / "ensembles.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, re.S)
                 if "granular.ensemble(" in b)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(block, "docs/ensembles.md", "exec"), scope)
    result = scope["result"]
    assert result["status"] == 0 and result["out"].name == "e"
    shown = shown_ensemble_table()
    assert [m["status"] for m in result["members"]] == ["finished"] * 4
    for cells, member in zip(shown, result["members"]):
        assert float(member["Vs"]) == pytest.approx(float(cells[4]), rel=1e-3)
        assert float(member["Q"]) == pytest.approx(float(cells[5]), rel=1e-3)
    vs_mu_w = next(s for s in result["sensitivity"]
                   if (s["response"], s["parameter"]) == ("Vs", "mu_w"))
    assert vs_mu_w["pearson"] < -0.9 and vs_mu_w["members"] == 4


def test_the_python_call_refuses_bad_input_naming_the_keyword(tmp_path, monkeypatch):
    import problems.granular as granular

    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match=r"^samples = 0 is invalid: allowed an integer >= 1"):
        granular.ensemble({"mu_w": (0.2, 0.3)}, samples=0, angle=28)
    with pytest.raises(InputError, match=r"vary 'mu_w=0.3:0.2'"):
        granular.ensemble({"mu_w": (0.3, 0.2)}, angle=28)
    with pytest.raises(InputError, match=r"^executor 'x'"):
        granular.ensemble({"mu_w": (0.2, 0.3)}, angle=28, executor="x")
    assert list(tmp_path.iterdir()) == []
