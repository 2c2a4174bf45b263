"""mol.library_output: what C code writes to file descriptor 1, and what a
library's wrapper prints while it runs, goes to the log; the program's own
print still reaches standard output; everything is put back afterwards."""
from __future__ import annotations

import ctypes
import os
import subprocess
import sys
import textwrap

import pytest

from mol.backends.petsc_options import asks_for_output
from mol.library_output import LibraryOutput, flush_c_stdio, library_call

LIBC = ctypes.CDLL(None)


def c_printf(text: str) -> None:
    LIBC.printf(text.encode())


def test_c_writes_go_to_the_log_and_python_prints_to_stdout(tmp_path, capfd):
    log = tmp_path / "solver.log"
    with LibraryOutput(log) as out:
        c_printf("from printf\n")
        os.write(1, b"from write(1)\n")
        print("the program's own line")
    flush_c_stdio()
    captured = capfd.readouterr()
    assert "the program's own line" in captured.out
    assert "printf" not in captured.out and "write(1)" not in captured.out
    text = log.read_text()
    assert "from printf" in text and "from write(1)" in text
    assert out.lines == 2 and out.written


def test_a_wrapper_print_inside_a_library_call_goes_to_the_log(tmp_path, capfd):
    log = tmp_path / "solver.log"
    with LibraryOutput(log) as out:
        with library_call():
            print("\n[IDAHandleFailure, Error: -4] the corrector failed\n")
        print("after the call")
    captured = capfd.readouterr()
    assert "HandleFailure" not in captured.out and "after the call" in captured.out
    assert "[IDAHandleFailure, Error: -4]" in log.read_text()
    assert out.lines == 1


def test_capsys_keeps_the_programs_prints(tmp_path, capsys):
    with LibraryOutput(tmp_path / "solver.log"):
        print("seen by capsys")
        with library_call():
            print("library text")
    out = capsys.readouterr().out
    assert "seen by capsys" in out and "library text" not in out


def test_everything_is_restored_after_an_exception(tmp_path, capfd):
    stdout = sys.stdout
    before = os.fstat(1)
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with LibraryOutput(tmp_path / "solver.log"):
                c_printf("buffered before the failure\n")    # still in C's buffer
                raise exc
        assert sys.stdout is stdout
        after = os.fstat(1)
        assert (after.st_ino, after.st_dev) == (before.st_ino, before.st_dev)
    c_printf("after the block\n")
    flush_c_stdio()
    captured = capfd.readouterr()
    assert "after the block" in captured.out
    assert "buffered before the failure" not in captured.out
    assert (tmp_path / "solver.log").read_text().count("buffered before the failure") == 2


def test_a_quiet_block_leaves_no_log_and_an_existing_log_is_appended_to(tmp_path, capfd):
    log = tmp_path / "solver.log"
    with LibraryOutput(log) as out:
        print("nothing from a library")
    assert not log.exists() and out.lines == 0 and not out.written
    log.write_text("earlier\n")
    with LibraryOutput(log) as out:
        pass
    assert log.read_text() == "earlier\n" and out.lines == 0     # not this block's: kept
    with LibraryOutput(log) as out:
        os.write(1, b"later\n")
    assert log.read_text() == "earlier\nlater\n" and out.lines == 1


def test_disabled_diverts_nothing(tmp_path, capfd):
    with LibraryOutput(tmp_path / "solver.log", enabled=False):
        os.write(1, b"asked for\n")
    assert "asked for" in capfd.readouterr().out
    assert not (tmp_path / "solver.log").exists()


def test_stderr_diverted_on_request(tmp_path, capfd):
    with LibraryOutput(tmp_path / "solver.log", stderr=True):
        os.write(2, b"C on fd 2\n")
        print("python on stderr", file=sys.stderr)
    err = capfd.readouterr().err
    assert "python on stderr" in err and "C on fd 2" not in err
    assert "C on fd 2" in (tmp_path / "solver.log").read_text()


SCRIPT = textwrap.dedent("""
    import ctypes, os, sys
    from mol.library_output import LibraryOutput
    with LibraryOutput(sys.argv[1]) as out:
        ctypes.CDLL(None).printf(b"C text\\n")
        print("own text")
    print("lines", out.lines)
""")


@pytest.mark.parametrize("stdout", ["pipe", "file", "closed"])
def test_stdout_a_pipe_a_file_or_closed(tmp_path, stdout):
    log = tmp_path / "solver.log"
    where = {"pipe": subprocess.PIPE, "file": open(tmp_path / "out.txt", "w"),
             "closed": subprocess.DEVNULL}[stdout]
    cmd = [sys.executable, "-c", SCRIPT, str(log)]
    if stdout == "closed":
        cmd = ["sh", "-c", '"$0" "$@" >&-', *cmd]
    done = subprocess.run(cmd, stdout=where, stderr=subprocess.PIPE, text=True, timeout=60,
                          cwd=os.path.dirname(os.path.dirname(os.path.dirname(__file__))))
    assert done.returncode == 0, done.stderr
    assert log.read_text() == "C text\n"
    if stdout != "closed":
        text = done.stdout if stdout == "pipe" else (tmp_path / "out.txt").read_text()
        assert text == "own text\nlines 1\n"


def test_petsc_options_that_print():
    assert asks_for_output("-log_view")
    assert asks_for_output("-ts_type rosw -ts_monitor")
    assert asks_for_output("-ksp_monitor_true_residual -ksp_view")
    assert not asks_for_output("-ts_type bdf -ts_bdf_order 4")
    assert not asks_for_output(None)
