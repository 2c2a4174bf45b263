"""A run that kills its dask worker process (``os._exit``), on a
``distributed.LocalCluster`` of two worker processes under nannies.

What dask does (distributed 2026.11, measured by these tests): the nanny
restarts a worker whose process ended, within a few seconds; the
scheduler gives the killed run to a worker again by itself, and only when
``distributed.scheduler.allowed-failures`` + 1 workers (3 + 1 by default)
died holding it does its future raise ``KilledWorker``.  So a run that
kills its worker once answers on dask's own retry (``run_all`` sees one
attempt), and a run that always kills it costs up to 4 deaths, then
:func:`~problems.granular.app.executor.run_all` tries it once more alone
(4 more) and reports it failed; every other run finishes."""
from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from problems.granular.app.executor import open_executor, run_all

from . import executor_tasks

ROOT = Path(__file__).resolve().parents[3]


def two_workers():
    """A cluster of two worker processes of one thread each, under nannies."""
    import distributed

    return distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                    dashboard_address=None)


@pytest.fixture
def cluster():
    with two_workers() as local:
        yield local


@pytest.fixture
def losing_28(monkeypatch):
    """:func:`two_workers` whose processes (restarted ones too) kill
    themselves in a run of the folder ``theta_28``
    (:func:`.executor_tasks.loses_its_worker_in`), under a scheduler that
    reschedules a killed run once (``allowed-failures`` 1)."""
    import dask

    monkeypatch.setenv(executor_tasks.LOSE_IN, "theta_28")
    # one rescheduling by dask per submission, not 3 (the test above holds the
    # default), so that the 4 deaths of the sweep's run take seconds
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}), two_workers() as local:
        yield local


def workers_back(address: str, count: int, within_s: float = 20.0) -> int:
    """The workers the scheduler at ``address`` has, once it has ``count``
    (or after ``within_s`` seconds)."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        deadline = time.monotonic() + within_s
        while len(client.nthreads()) < count and time.monotonic() < deadline:
            time.sleep(0.2)
        return len(client.nthreads())


def test_a_run_that_kills_its_dask_worker_is_retried_and_the_others_finish(cluster, tmp_path):
    import dask

    allowed = dask.config.get("distributed.scheduler.allowed-failures")
    items = [(0, "ok", tmp_path), (1, "die", tmp_path), (2, "ok", tmp_path),
             (3, "die once", tmp_path), (4, "ok", tmp_path), (5, "ok", tmp_path)]
    reported = []
    with open_executor(f"dask:{cluster.scheduler_address}") as executor:
        assert executor.workers == 2
        outcomes = run_all(executor, executor_tasks.ends_as_told, items, retries=1,
                           progress=lambda o: reported.append((o.index, o.status)))
    assert [o.status for o in outcomes] == ["done", "failed", "done", "done", "done", "done"]
    assert [o.value for o in outcomes if o.ok] == [0, 20, 30, 40, 50]
    assert sorted(reported) == [(i, o.status) for i, o in enumerate(outcomes)]
    killer = outcomes[1]
    assert killer.lost and killer.attempts == 2
    assert "the worker running it was lost 2 time(s)" in killer.reason
    assert "KilledWorker" in killer.reason
    # dask's own rescheduling: KilledWorker once allowed-failures + 1 workers died
    # while it held the run; on run_all's retry (alone) each was the run's own
    # death; on the first submission one may have been another run's (a worker
    # that died holding it queued)
    deaths = (tmp_path / "died_1").read_text().splitlines()
    assert allowed + 1 + 1 <= len(deaths) <= 2 * (allowed + 1)
    # the run that died once answered: on the scheduler's own retry (one
    # submission), or, when deaths of the killer's worker counted against it
    # too while it was queued there (KilledWorker), on run_all's retry
    once = outcomes[3]
    assert once.status == "done" and once.attempts in (1, 2) and not once.lost
    assert len((tmp_path / "died_3").read_text().splitlines()) == 1
    # and the nannies restarted the workers that died
    assert workers_back(cluster.scheduler_address, 2) == 2


def test_a_sweep_angle_that_kills_its_dask_worker_is_failed_in_the_summary(losing_28, tmp_path):
    """The same through ``granular-flow sweep --executor dask:...``: the
    angle whose run kills its worker every time is ``failed`` with dask's
    reason, the others finish, exit 1; the estimate counts the cluster's
    two workers."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    address = f"dask:{losing_28.scheduler_address}"
    done = subprocess.run([sys.executable, "-m", "tests.granular.app.lost_worker_command",
                           "sweep", "--angles", "27", "28", "29", "--grid", "3x10", "--t-end",
                           "5", "--no-plots", "--quiet", "--executor", address, "--out", "s"],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    assert f"2 workers of {address} at a time" in done.stderr
    with open(tmp_path / "s" / "summary.csv", newline="") as f:
        rows = {float(r["angle_deg"]): r for r in csv.DictReader(f)}
    assert [rows[a]["state"] for a in (27.0, 28.0, 29.0)] == ["finished", "failed", "finished"]
    assert "lost 2 time(s)" in rows[28.0]["reason"] and "KilledWorker" in rows[28.0]["reason"]
