"""The a-posteriori error estimate of a run (``run --error-estimate``) and
the runs that choose their own grid (``run --target-error``), each against
the converged solution of the PDE stored with the package."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from problems.granular.model import converged as pde
from problems.granular.cli import main

T_END = 20.0


def _series(out) -> dict:
    lines = [line for line in open(out / "timeseries.csv") if not line.startswith("#")]
    rows = list(csv.DictReader(lines))
    return {k: np.array([float(r[k]) for r in rows]) for k in ("t", "Vs", "Q")}


def _true_errors(out, angle) -> dict:
    """The run's relative error against the converged solution at the
    stored times from t = 1, and the indices of those times in the run."""
    s = _series(out)
    ref = pde.from_table(angle, [t for t in pde.TIMES if t <= T_END])
    sel = ref.times >= pde.ERROR_FROM
    idx = np.array([int(np.flatnonzero(np.isclose(s["t"], t))[0]) for t in ref.times[sel]])
    return {k: np.abs(s[k][idx] / ref[k][sel] - 1) for k in ("Vs", "Q")}, idx


@pytest.mark.parametrize("angle", [28.0, 29.5])
def test_the_estimate_brackets_the_true_error_within_a_factor_of_two(tmp_path, angle, capsys):
    out = tmp_path / "run"
    assert main(["run", "--angle", f"{angle}", "--t-end", f"{T_END}", "--error-estimate",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert "estimated error from t = 1: Vs" in capsys.readouterr().out
    est = json.loads((out / "run.json").read_text())["error_estimate"]
    true, idx = _true_errors(out, angle)
    for k in ("Vs", "Q"):
        estimate = est["max_from_t1"][k]["total"]
        assert 0.5 < estimate / true[k].max() < 2.0, (k, estimate, true[k].max())
        # the time part is far below the space part at the default tolerance
        assert est["max_from_t1"][k]["time"] < 0.2 * est["max_from_t1"][k]["space"]
    # Q's error comes from one front and converges in one direction: its
    # estimate holds at every output time, not only at the worst.
    q = np.array(est["Q_total"], dtype=float)[idx]
    assert np.all((0.5 < q / true["Q"]) & (q / true["Q"] < 2.0)), q / true["Q"]
    import xarray as xr

    with xr.open_dataset(out / "run.nc") as ds:
        assert ds["Q_error"].attrs["units"] == "1"
        assert np.allclose(ds["Q_error"].values[idx], q)


@pytest.mark.parametrize("angle", [28.0, 31.2])
def test_a_run_with_a_target_error_meets_it(tmp_path, angle, capsys):
    out = tmp_path / "run"
    assert main(["run", "--angle", f"{angle}", "--t-end", f"{T_END}", "--target-error", "1e-3",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    said = capsys.readouterr().out
    record = json.loads((out / "run.json").read_text())
    chose = record["target_error"]
    assert f"target error 0.001: the default grid refined by {chose['refine']:g}" in said
    # it chose a finer grid than the default (whose Q error is 2-3e-3) ...
    assert chose["refine"] > 1 and max(chose["predicted_error"].values()) <= 1e-3
    true, _ = _true_errors(out, angle)
    # ... and the run meets the target against the converged solution
    assert true["Vs"].max() < 1e-3 and true["Q"].max() < 1e-3, true
    # the scene it wrote reruns the same grid and tolerance without the target
    import tomllib

    scene = tomllib.loads((out / "scene.toml").read_text())["numerics"]
    assert "target_error" not in scene and scene["rtol"] == chose["rtol"]


def test_a_coarser_target_takes_a_cheaper_grid():
    from problems.granular.model import error_model

    loose, tight = error_model.choose(28.0, 1e-2), error_model.choose(28.0, 1e-3)
    assert loose.refine < tight.refine or loose.rtol > tight.rtol
    with pytest.raises(ValueError, match="allowed a target >="):
        error_model.choose(28.0, 1e-5)


@pytest.mark.parametrize("args, named", [
    (["--target-error", "0"], "allowed 0 < E < 1"),
    (["--target-error", "1e-6"], "allowed a target >="),
    (["--target-error", "1e-3", "--refine", "2"], "--refine"),
    (["--target-error", "1e-3", "--rtol", "1e-6"], "--rtol"),
    (["--target-error", "1e-3", "--grid", "10x40"], "--grid"),
    (["--target-error", "1e-3", "--backend", "cvode"], "--backend"),
    (["--target-error", "1e-3", "--width", "30"], "--width"),
    (["--target-error", "1e-3", "--t-end", "300"], "--t-end"),
])
def test_a_target_error_it_cannot_meet_or_apply_exits_2(tmp_path, monkeypatch, capsys, args,
                                                         named):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--quiet"] + args)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert named in err and "target-error" in err
    assert list(tmp_path.iterdir()) == []


def test_a_target_error_outside_the_measured_angles_names_the_range(tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "35", "--target-error", "1e-2", "--quiet"])
    assert info.value.code == 2
    assert "allowed --angle in [26.1, 32.15]" in capsys.readouterr().err
