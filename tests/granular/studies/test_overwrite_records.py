"""``--overwrite`` of ``study``, ``budget``, ``reproduce`` and ``stress``
replaces only the files that command's own record (its JSON, whose
``"files"`` lists them) says it wrote: a user's file of one of the
command's names is refused (exit 2, naming it, nothing touched); an earlier
run's files are replaced, those it listed and the new run does not write
again go, every other file stays.  A write failure while the outputs are
staged names the file and leaves no staging folder."""
from __future__ import annotations

import errno
import json
import os

import pytest

from problems.granular.app.output_folder import OutputFolder, record_of

from ..app.test_safe_outputs import cli, snapshot

SCENE = ["--angle", "28", "--grid", "4x20", "--t-end", "10", "--quiet"]
#: (command line, the record, a file of the command's that a user may also have)
COMMANDS = [
    (["study", *SCENE, "--grids", "x1", "--methods", "ida", "--fixed", "bdf2"],
     "work_precision.json", "work_precision.md"),
    (["budget", *SCENE], "error_budget.json", "error_budget.md"),
    (["reproduce", "--quick"], "reproduce.json", "paper_claims.md"),
    (["stress", "--quick"], "stress.json", "stress.md"),
]


@pytest.mark.parametrize("args,record,name", COMMANDS, ids=[c[0][0] for c in COMMANDS])
def test_a_users_file_of_a_product_name_survives_overwrite(tmp_path, args, record, name):
    work = tmp_path / "work"
    (work / "d").mkdir(parents=True)
    (work / "d" / name).write_text("the user's notes\n")
    (work / "d" / "keep.txt").write_text("the user's other file\n")
    before = snapshot(tmp_path)
    done = cli([*args, "--out", "d", "--overwrite"], work)
    assert done.returncode == 2, done.stderr
    assert f"d/{name} is not a file that granular-flow wrote" in done.stderr, done.stderr
    assert f"no {record} written by granular-flow lists it" in done.stderr
    assert "Traceback" not in done.stderr
    assert snapshot(tmp_path) == before
    # a record of the command's that does not list the file: still the user's
    (work / "d" / record).write_text(json.dumps(record_of(["granular-flow", args[0]],
                                                          [record])))
    before = snapshot(tmp_path)
    done = cli([*args, "--out", "d", "--overwrite"], work)
    assert done.returncode == 2 and f"d/{name} is not a file" in done.stderr, done.stderr
    assert f"{record} there does not list it" in done.stderr
    assert snapshot(tmp_path) == before


def test_overwrite_replaces_the_listed_files_and_removes_those_not_written_again(tmp_path):
    names = ("out.json", "a.md", "b.png", "solver.log")
    folder = tmp_path / "d"
    folder.mkdir()
    (folder / "out.json").write_text(json.dumps(record_of(["granular-flow", "x"], names)))
    for n in ("a.md", "b.png"):
        (folder / n).write_text("an earlier run's\n")
    (folder / "keep.txt").write_text("the user's\n")
    with OutputFolder(folder, overwrite=True, names=names, record="out.json").claim() as held:
        with held.staged() as tmp:
            (tmp / "out.json").write_text(json.dumps(record_of(["granular-flow", "x"],
                                                               ["out.json", "a.md"])))
            (tmp / "a.md").write_text("this run's\n")
    assert sorted(os.listdir(folder)) == ["a.md", "keep.txt", "out.json"]
    assert (folder / "a.md").read_text() == "this run's\n"
    assert (folder / "keep.txt").read_text() == "the user's\n"


def test_a_full_disk_while_the_outputs_are_staged_names_the_file_and_leaves_nothing(tmp_path):
    folder = tmp_path / "d"
    with OutputFolder(folder, names=("a.md", "b.md")).claim() as held:
        with pytest.raises(OSError) as raised:
            with held.staged() as tmp:
                (tmp / "a.md").write_text("whole\n")
                with open(tmp / "b.md", "w") as fh:
                    fh.write("half")
                    fh.flush()
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        assert raised.value.errno == errno.ENOSPC
        assert raised.value.filename == str(folder / "b.md")
        assert "b.md could not be written: No space left on device" in str(raised.value)
        assert os.listdir(folder) == [".granular-flow.lock"]
    assert not folder.exists()          # the folder this claim made, left empty, is gone
