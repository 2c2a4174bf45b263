"""Refused command lines: exit status 2, a one-line message (and one line
saying where the help is), nothing written."""
from __future__ import annotations

import os

import pytest

from problems.granular.cli import main


def _refused(args, capsys, tmp_path):
    """The stderr lines of a command line the real command refuses in
    ``tmp_path`` (checked: exit 2, nothing written there)."""
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(SystemExit) as info:
        main(args)
    assert info.value.code == 2
    assert sorted(os.listdir(tmp_path)) == before
    return capsys.readouterr().err.splitlines()


@pytest.mark.parametrize("args, says", [
    (["run", "--angle", "0"], "granular-flow run: error: --angle: angle = 0.0 is invalid"),
    (["run", "--angle", "28", "--bogus"],
     "granular-flow run: error: unrecognized arguments: --bogus"),
    (["run", "--angle", "28", "--grid", "3y"], "granular-flow run: error: argument --grid"),
    (["sweep", "--jobs", "x"], "granular-flow sweep: error: argument --jobs"),
    (["run", "--angle", "-inf"], "granular-flow run: error: --angle: angle = -inf is invalid"),
])
def test_an_argument_error_is_one_line_and_where_the_help_is(tmp_path, monkeypatch, capsys,
                                                            args, says):
    monkeypatch.chdir(tmp_path)
    err = _refused(args + ["--quiet"] if args[0] == "run" else args, capsys, tmp_path)
    assert len(err) == 2 and err[0].startswith(says), err
    assert err[1] == f"see granular-flow {args[0]} --help"
    assert not any(line.startswith("usage:") for line in err)


@pytest.mark.parametrize("args, says", [
    (["--backend", "euler", "--dt", "0.2", "--option", "dt=0.1"],
     "--dt 0.2 and --option dt=0.1 conflict"),
    (["--dt", "0.2", "--option", "dt=0.1"], "--dt 0.2 and --option dt=0.1 conflict"),
    (["--option", "max_order=3", "--option", "max_order=4"],
     "--option max_order=3 and --option max_order=4 conflict"),
    (["--grid", "3x5", "--error-estimate", "--t-end", "5"],
     "the grid (3x5) is too small to coarsen by 2: allowed a grid of at least 4 x 6 cells"),
    (["--grid", "4x5", "--error-estimate", "--t-end", "5"], "at least 4 x 6 cells"),
    (["--mu-s", "90"], "--mu-s: mu_s = 90.0 is invalid: allowed 0 < mu_s < mu_2 = 0.643468"),
])
def test_conflicting_or_out_of_range_inputs_are_refused_naming_them(tmp_path, monkeypatch,
                                                                    capsys, args, says):
    monkeypatch.chdir(tmp_path)
    err = _refused(["run", "--angle", "28", "--quiet"] + args, capsys, tmp_path)
    assert len(err) == 2 and err[0].startswith("granular-flow run: error: ") and says in err[0]
    assert "--mu-2" not in err[0] or "--mu-s" not in args


def test_an_error_estimate_takes_the_smallest_grid_its_message_names(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "--angle", "28", "--grid", "4x6", "--error-estimate", "--t-end", "2",
                 "--quiet", "--no-plots", "--out", str(out)]) == 0
    assert (out / "run.json").exists()


def test_a_file_named_like_a_shipped_scene_is_ambiguous(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper-28").write_text('name = "mine"\n[inclination]\nangle = 27.0\n')
    err = _refused(["run", "paper-28", "--quiet"], capsys, tmp_path)
    assert len(err) == 2 and "scene 'paper-28' is ambiguous" in err[0]
    assert "./paper-28 for the file" in err[0] and "paper-28.toml for the shipped scene" in err[0]
    # each is reached as the message says (refused later, by a --t-end out of range)
    for scene in ("./paper-28", err[0].split(" or ")[-1].split(" for the shipped")[0]):
        err = _refused(["run", scene, "--t-end", "0", "--quiet"], capsys, tmp_path)
        assert "--t-end = 0.0 is invalid" in err[0], err


def test_a_scene_that_is_a_folder_is_named_a_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "scenes").mkdir()
    err = _refused(["run", "scenes", "--quiet"], capsys, tmp_path)
    assert len(err) == 2
    assert err[0].startswith("granular-flow run: error: scene 'scenes' is a folder, not a scene file")
