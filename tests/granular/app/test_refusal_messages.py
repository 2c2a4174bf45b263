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
