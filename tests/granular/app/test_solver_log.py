"""The solver libraries' messages go to solver.log in the output folder,
never to stdout: a run and a sweep (its angles in processes of their own)
whose IDA prints a corrector failure keep stdout to their own lines; a
quiet run leaves no log; solver.log is one of the product's own files;
output asked of PETSc stays on stdout; ranks other than 0 write no log."""
from __future__ import annotations

import json
import os

import pytest

from problems.granular.app import ranks
from problems.granular.app.output_folder import LOG_NAME, run_files, sweep_files
from problems.granular.app.solver_log import SolverLog

from .test_safe_outputs import SMALL, cli

#: On the default grid IDA's corrector fails once near t = 87 with the
#: regularisation this small (and the run restarts and finishes).
NOISY = ["--angle", "28", "--delta", "1e-8", "--eps", "1e-8", "--t-end", "90", "--quiet",
         "--no-plots"]
LIBRARY_WORDS = ("[IDA", "[CVODE", "HandleFailure")


def _clean(stdout: str) -> None:
    for words in LIBRARY_WORDS:
        assert words not in stdout, stdout


def test_a_run_whose_solver_prints_keeps_stdout_to_its_own_lines(tmp_path):
    done = cli(["run", *NOISY, "--out", "noisy"], tmp_path)
    assert done.returncode == 0, done.stderr
    _clean(done.stdout)
    assert "theta = 28 deg" in done.stdout and "outputs in noisy" in done.stdout
    log = (tmp_path / "noisy" / LOG_NAME).read_text()
    assert "[IDAHandleFailure, Error: -4]" in log
    lines = sum(1 for line in log.splitlines() if line.strip())
    said = [ln for ln in done.stderr.splitlines() if "solver messages" in ln]
    assert said == [f"granular-flow: {lines} line{'s' * (lines != 1)} of solver messages in "
                    f"{os.path.join('noisy', LOG_NAME)}"]
    assert json.loads((tmp_path / "noisy" / "run.json").read_text())["success"]


def test_a_sweep_logs_each_angle_in_its_own_folder(tmp_path):
    """Two processes (--jobs 2); 20 deg is below the threshold and quiet."""
    done = cli(["sweep", "--angles", "20", *NOISY[1:], "--jobs", "2", "--out", "sw"], tmp_path)
    assert done.returncode == 0, done.stderr
    _clean(done.stdout)
    assert "[IDAHandleFailure" in (tmp_path / "sw" / "theta_28" / LOG_NAME).read_text()
    assert not (tmp_path / "sw" / "theta_20" / LOG_NAME).exists()
    assert not (tmp_path / "sw" / LOG_NAME).exists()
    assert os.path.join("sw", "theta_28", LOG_NAME) in done.stderr


def test_a_quiet_run_leaves_no_log(tmp_path):
    done = cli(["run", "--angle", "28", *SMALL, "--out", "calm"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert not (tmp_path / "calm" / LOG_NAME).exists()
    assert "solver messages" not in done.stderr


def test_the_log_is_one_of_the_products_own_files():
    assert LOG_NAME in run_files("png") and LOG_NAME in run_files("pdf")
    assert LOG_NAME in sweep_files("png")


def test_overwrite_replaces_an_earlier_log_and_appends_otherwise(tmp_path, capfd):
    (tmp_path / LOG_NAME).write_text("an earlier run's line\n")
    with SolverLog(tmp_path, replace=True):
        os.write(1, b"this run's line\n")
    assert (tmp_path / LOG_NAME).read_text() == "this run's line\n"
    assert capfd.readouterr().err.count("1 line of solver messages") == 1


def test_output_asked_of_petsc_stays_on_stdout(tmp_path, capfd):
    with SolverLog(tmp_path, petsc=["-ts_type bdf -log_view"]):
        os.write(1, b"the -log_view table\n")
    assert "the -log_view table" in capfd.readouterr().out
    assert not (tmp_path / LOG_NAME).exists()


def test_ranks_other_than_0_write_no_log(tmp_path, capfd, monkeypatch):
    monkeypatch.setenv("PMI_RANK", "1")
    monkeypatch.setenv("PMI_SIZE", "2")
    assert not ranks.is_writer()
    with SolverLog(tmp_path):
        os.write(1, b"a library line on rank 1\n")
    captured = capfd.readouterr()
    assert "rank 1" not in captured.out and captured.err == ""
    assert os.listdir(tmp_path) == []


def test_without_an_output_folder_a_temporary_log_is_named(capfd):
    with SolverLog(None) as log:
        os.write(1, b"a library line\n")
    try:
        err = capfd.readouterr().err
        assert f"1 line of solver messages in {log.path}" in err and "no output folder" in err
        assert log.path.read_text() == "a library line\n"
    finally:
        log.path.unlink()


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_the_log_is_closed_and_stdout_restored_when_the_run_ends_early(tmp_path, capfd, exc):
    with pytest.raises(exc):
        with SolverLog(tmp_path):
            os.write(1, b"before the end\n")
            raise exc()
    os.write(1, b"after\n")
    out = capfd.readouterr().out
    assert "after" in out and "before the end" not in out
    assert (tmp_path / LOG_NAME).read_text() == "before the end\n"
