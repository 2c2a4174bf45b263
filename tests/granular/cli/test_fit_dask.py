"""``granular-flow fit --executor dask:ADDRESS`` on a ``distributed.LocalCluster``
of two worker processes: the fit's runs go to the cluster's workers, and the
fitted values, their errors, chi2 and every iteration equal those of the
local pool of two processes bit for bit (each run is the same computation
wherever it runs); ``fit.json`` records where the runs went."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]
#: Three of the seven angles of examples/fit_steady_q.csv (docs/fit.md's example), on
#: its 4 x 12 grid to t = 100: a run is a tenth of a second.
ANGLES = ("27.03", "28.85", "31.2")


def fit(data: Path, out: Path, *executor: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "problems.granular.cli", "fit", "--data", str(data),
         "--grid", "4x12", "--t-end", "100", "--bounds", "mu_w=0.15:0.35", "--quiet",
         "--out", str(out), *executor],
        env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"},
        capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    lines = (ROOT / "examples" / "fit_steady_q.csv").read_text().splitlines()
    kept = [l for l in lines if l.startswith(("#", "theta")) or l.split(",")[0] in ANGLES]
    path = tmp_path_factory.mktemp("data") / "three_angles.csv"
    path.write_text("\n".join(kept) + "\n")
    return path


def test_a_fit_on_a_dask_cluster_equals_the_local_pools_bit_for_bit(data, dask_cluster,
                                                                    tmp_path):
    local = fit(data, tmp_path / "local", "--executor", "local:2")
    assert local.returncode == 0, local.stderr
    address = f"dask:{dask_cluster.scheduler_address}"
    on_dask = fit(data, tmp_path / "dask", "--executor", address)
    assert on_dask.returncode == 0, on_dask.stderr
    assert "Traceback" not in on_dask.stderr
    a = json.loads((tmp_path / "local" / "fit.json").read_text())
    b = json.loads((tmp_path / "dask" / "fit.json").read_text())
    assert a["executor"] == "local:2" and b["executor"] == address
    assert a["status"] == b["status"] == "done" and b["runs"] > 3
    assert b["parameters"] == a["parameters"]          # value and std_error, every bit
    for key in ("chi2", "covariance", "iterations", "function_evaluations", "runs"):
        assert b[key] == a[key], key
    untimed = lambda history: [{k: v for k, v in h.items() if k != "seconds"}  # noqa: E731
                               for h in history]
    assert untimed(b["history"]) == untimed(a["history"])   # every iterate and its chi2
    assert ((tmp_path / "dask" / "residuals.csv").read_text()
            == (tmp_path / "local" / "residuals.csv").read_text())
    assert 0.2 < b["parameters"]["mu_w"]["value"] < 0.3
    # the cluster's workers computed the runs
    prefix = dask_cluster.scheduler.task_prefixes.get("evaluate_run")
    assert prefix is not None and prefix.all_durations["compute"] > 0, sorted(
        dask_cluster.scheduler.task_prefixes)
