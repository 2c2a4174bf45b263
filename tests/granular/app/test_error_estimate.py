"""The a-posteriori error estimate of a run (``run --error-estimate``) and
the runs that choose their own grid (``run --target-error``), each against
the converged solution of the PDE stored with the package."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from problems.granular.studies import converged as pde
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


def test_the_estimate_brackets_the_true_error(tmp_path, capsys):
    angle = 28.0
    out = tmp_path / "run"
    assert main(["run", "--angle", f"{angle}", "--t-end", f"{T_END}", "--error-estimate",
                 "--out", str(out), "--quiet", "--no-plots"]) == 0
    said = capsys.readouterr().out
    assert "estimated error from t = 1: Vs" in said and "central" in said
    est = json.loads((out / "run.json").read_text())["error_estimate"]
    true, idx = _true_errors(out, angle)
    ref = pde.from_table(angle, [t for t in pde.TIMES if t <= T_END])
    sel = ref.times >= pde.ERROR_FROM
    for k in ("Vs", "Q"):
        m = est["max_from_t1"][k]
        u = ref.uncertainty[k][sel] / np.abs(ref[k][sel])
        # within the converged solution's uncertainty, the truth is in the bracket
        assert m["low"] <= (true[k] + u).max() and (true[k] - u).max() <= m["high"], (k, m)
        assert m["low"] <= m["total"] <= m["high"]
        assert f"{k} {m['low']:.1e} .. {m['high']:.1e}" in said
    assert "target_prediction" not in est
    import xarray as xr

    with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
        for name in ("Q_error", "Q_error_low", "Q_error_high", "Vs_error"):
            assert ds[name].attrs["units"] == "1"
        assert np.allclose(ds["Q_error"].values[idx], np.array(est["Q_total"], float)[idx])
        assert np.all(ds["Q_error_low"].values[idx] <= ds["Q_error_high"].values[idx])


@pytest.mark.parametrize("angle", [28.0, 31.2])
def test_a_run_with_a_target_error_meets_it(tmp_path, angle, capsys):
    out = tmp_path / "run"
    estimate = ["--error-estimate"] if angle == 28.0 else []
    assert main(["run", "--angle", f"{angle}", "--t-end", f"{T_END}", "--target-error", "1e-3",
                 "--out", str(out), "--quiet", "--no-plots"] + estimate) == 0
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
    if estimate:
        # the estimate says in one line where the prediction lies against its bracket
        est = record["error_estimate"]
        where = est["target_prediction"]["against_bracket"]
        line = [x for x in said.splitlines() if x.startswith("the target error's prediction")]
        assert len(line) == 1
        assert ("lies within" in line[0]) == all(w == "within" for w in where.values())
        ref = pde.from_table(angle, [t for t in pde.TIMES if t <= T_END])
        sel = ref.times >= pde.ERROR_FROM
        for k in ("Vs", "Q"):
            m, u = est["max_from_t1"][k], ref.uncertainty[k][sel] / np.abs(ref[k][sel])
            assert m["low"] <= (true[k] + u).max() and (true[k] - u).max() <= m["high"]


def test_a_coarser_target_takes_a_cheaper_grid():
    from problems.granular.app import error_model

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
