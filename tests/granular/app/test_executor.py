"""The executor interface of sweep, ensemble and fit
(:mod:`problems.granular.app.executor`): the ``--executor`` forms, a bad
one refused (exit 2, nothing written), and :func:`run_all` on a local pool:
answers in input order, a worker that dies retried once and then reported
while the other runs finish, a run's own exception reported unretried."""
from __future__ import annotations

import concurrent.futures as cf
import subprocess
import sys
from pathlib import Path

import pytest

from problems.granular.app.executor import (ExecutorSpec, LocalPool, open_executor,
                                            parse_executor, run_all)
from problems.granular.errors import InputError

from . import executor_tasks

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("spec, expected", [
    (None, ExecutorSpec("local", workers=3)), ("local", ExecutorSpec("local", workers=3)),
    ("local:4", ExecutorSpec("local", workers=4)),
    ("dask:tcp://10.0.0.5:8786", ExecutorSpec("dask", address="tcp://10.0.0.5:8786")),
    ("dask:scheduler.example.org:8786", ExecutorSpec("dask",
                                                     address="scheduler.example.org:8786")),
    ("mpi", ExecutorSpec("mpi"))])
def test_the_forms_of_executor(spec, expected):
    assert parse_executor(spec, jobs=3) == expected


@pytest.mark.parametrize("spec", ["local:0", "local:-2", "local:two", "dask", "dask:",
                                  "dask:tcp://host with space", "mpi:4", "slurm", ""])
def test_a_bad_executor_is_refused_naming_the_flag_and_the_forms(spec):
    with pytest.raises(InputError) as err:
        parse_executor(spec)
    assert "--executor" in str(err.value)
    assert "local:N" in str(err.value) and "dask:ADDRESS" in str(err.value) \
        and "mpi" in str(err.value)


def _cli(args, cwd):
    env = {"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin", "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, "-m", "problems.granular.cli", *args], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("command", [
    ["sweep", "--angles", "28", "--executor", "local:0"],
    ["sweep", "--angles", "28", "--executor", "cluster"],
    ["ensemble", "--vary", "mu_w=0.2:0.3", "--angle", "28", "--executor", "dask:"],
    ["ensemble", "--vary", "mu_w=0.2:0.3", "--angle", "28", "--executor", "mpi:2"]])
def test_the_commands_refuse_a_bad_executor_with_exit_2_writing_nothing(command, tmp_path):
    done = _cli(command + ["--t-end", "5", "--grid", "3x10"], tmp_path)
    assert done.returncode == 2, done.stderr
    assert "--executor" in done.stderr and "allowed local" in done.stderr
    assert "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_dask_scheduler_that_does_not_answer_is_refused_before_anything_is_written(tmp_path):
    # port 9 (discard) has no scheduler; the client gives up after its timeout
    done = _cli(["sweep", "--angles", "28", "--t-end", "5", "--grid", "3x10",
                 "--executor", "dask:tcp://127.0.0.1:9"], tmp_path)
    assert done.returncode == 2, done.stderr
    assert "--executor dask:tcp://127.0.0.1:9" in done.stderr and "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []


def test_run_all_answers_in_input_order():
    with open_executor("local:2") as pool:
        outcomes = run_all(pool, executor_tasks.square, [3, 1, 4, 1, 5, 9, 2, 6])
    assert [o.value for o in outcomes] == [9, 1, 16, 1, 25, 81, 4, 36]
    assert all(o.ok and o.attempts == 1 for o in outcomes)
    assert [o.index for o in outcomes] == list(range(8))


def test_a_lost_worker_is_retried_once_then_reported_while_the_others_finish(tmp_path):
    """Two workers: the run that always kills its worker fails after two
    attempts; a run that shared the pool when it broke is retried and
    answers.  A run that raises gives its exception as its answer (whether
    it was also out when the pool broke depends on the timing, so its
    attempts are 1 or 2; that it is not retried for its own exception is
    the next test's)."""
    items = [(0, "ok", tmp_path), (1, "die", tmp_path), (2, "ok", tmp_path),
             (3, "ok", tmp_path), (4, "raise", tmp_path), (5, "ok", tmp_path)]
    seen = []
    with open_executor("local:2") as pool:
        outcomes = run_all(pool, executor_tasks.ends_as_told, items, retries=1,
                           progress=lambda o: seen.append(o.index))
    status = [o.status for o in outcomes]
    assert status == ["done", "failed", "done", "done", "failed", "done"]
    assert [o.value for o in outcomes if o.ok] == [0, 20, 30, 50]
    died = outcomes[1]
    assert died.attempts == 2 and "lost 2 time(s)" in died.reason \
        and "BrokenProcessPool" in died.reason
    assert outcomes[4].attempts in (1, 2) and outcomes[4].reason == "ValueError: no answer for 4"
    assert sorted(seen) == list(range(6))                # every item reported once


def test_a_run_that_raises_is_answered_by_its_exception_and_not_retried(tmp_path):
    """One worker and no death, so that nothing but its own exception can
    end the run: one attempt, whatever ``retries`` allows."""
    with open_executor("local:1") as pool:
        outcomes = run_all(pool, executor_tasks.ends_as_told,
                           [(0, "raise", tmp_path), (1, "ok", tmp_path)], retries=3)
    assert [o.status for o in outcomes] == ["failed", "done"]
    assert outcomes[0].attempts == 1 and outcomes[0].reason == "ValueError: no answer for 0"
    assert outcomes[1].value == 10


def test_a_run_whose_worker_dies_once_answers_on_its_retry(tmp_path):
    """One worker, so that the run is lost only by its own death (with two,
    another run's death can take its one retry first)."""
    with open_executor("local:1") as pool:
        outcomes = run_all(pool, executor_tasks.ends_as_told,
                           [(0, "die once", tmp_path), (1, "ok", tmp_path)], retries=1)
    assert [o.status for o in outcomes] == ["done", "done"]
    assert outcomes[0].attempts == 2 and [o.value for o in outcomes] == [0, 10]


def test_without_retries_a_lost_worker_is_failed_at_once(tmp_path):
    with LocalPool(1) as pool:
        outcomes = run_all(pool, executor_tasks.ends_as_told,
                           [(0, "die once", tmp_path), (1, "ok", tmp_path)], retries=0)
    assert [o.status for o in outcomes] == ["failed", "done"]
    assert outcomes[0].attempts == 1 and outcomes[1].value == 10


def test_a_plain_process_pool_that_breaks_reports_the_rest_as_failed(tmp_path):
    """The standard pool (no renewal): the runs after the break are failed
    with the executor's reason, none is lost without a word."""
    import multiprocessing

    with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        outcomes = run_all(pool, executor_tasks.ends_as_told,
                           [(0, "ok", tmp_path), (1, "die", tmp_path), (2, "ok", tmp_path)])
    assert [o.status for o in outcomes] == ["done", "failed", "failed"]
    assert all(o.reason for o in outcomes[1:])


def test_stop_hands_out_nothing_more():
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > 1

    with open_executor("local:1") as pool:
        outcomes = run_all(pool, executor_tasks.square, [1, 2, 3, 4], stop=stop)
    assert outcomes[0].status == "done" and outcomes[-1].status == "not run"
    assert outcomes[-1].attempts == 0
