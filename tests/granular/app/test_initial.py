"""``run --initial``: a run continued from a stored field takes up where
the stored run was, and a stored state reused at another angle evolves from
it; bad inputs exit 2 with nothing written (another grid or depth is
remapped: test_initial_grid.py)."""
from __future__ import annotations

import os

import numpy as np
import pytest
import xarray as xr

from problems.granular.cli import main

SMALL = ["--grid", "6x30", "--quiet", "--no-plots", "--rtol", "1e-6", "--atol", "1e-10"]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    out = tmp_path_factory.mktemp("stored") / "run"
    assert main(["run", "--angle", "28", "--t-end", "40", "--fields", "20,40",
                 "--out", str(out)] + SMALL) == 0
    return out


def test_a_continued_run_takes_up_where_the_stored_one_was(stored, tmp_path):
    out = tmp_path / "more"
    assert main(["run", "--angle", "28", "--t-end", "60", "--initial", str(stored),
                 "--initial-time", "20", "--fields", "40", "--out", str(out)] + SMALL) == 0
    with xr.open_dataset(stored / "run.nc", mask_and_scale=False) as a, \
            xr.open_dataset(out / "run.nc", mask_and_scale=False) as b:     # as stored
        assert float(b["time"][0]) == 20.0 and float(b["time"][-1]) == 60.0
        for k in ("Vs", "Q"):
            x, y = float(a[k].sel(time=40)), float(b[k].sel(time=40))
            assert abs(y / x - 1) < 1e-4, (k, x, y)      # both at rtol 1e-6
        va, vb = a["V"].sel(field_time=40).values, b["V"].sel(field_time=40).values
        assert np.abs(vb - va).max() < 1e-4 * np.abs(va).max()


def test_a_flowing_state_below_the_threshold_is_integrated_and_slows(stored, tmp_path):
    """At 20 deg (below tan(theta) = mu_s) a pile at rest is answered without
    integrating; one started from the 28 deg flow is integrated, and slows."""
    out = tmp_path / "stop"
    assert main(["run", "--angle", "20", "--depth", "35", "--t-end", "60", "--initial",
                 str(stored), "--out", str(out)] + SMALL) == 0
    with xr.open_dataset(stored / "run.nc", mask_and_scale=False) as a, \
            xr.open_dataset(out / "run.nc", mask_and_scale=False) as b:     # as stored
        assert float(b["time"][0]) == 40.0
        assert float(b["Vs"][-1]) < 0.5 * float(a["Vs"].sel(time=40))


@pytest.mark.parametrize("args, says, with_initial", [
    (["--initial", "nowhere"], "no such file", False),
    (["--initial-time", "20"], "needs --initial", False),
    (["--width", "21"], "19 d wide", True),
    (["--initial-time", "7"], "stored field times 20, 40", True),
    (["--t-end", "30"], "not before", True),
    (["--form", "dae", "--backend", "ida"], "ODE form", True),
])
def test_a_start_that_does_not_fit_exits_2(stored, tmp_path, monkeypatch, capsys, args, says,
                                            with_initial):
    monkeypatch.chdir(tmp_path)
    base = ["run", "--angle", "28", "--quiet"]
    if with_initial:
        base += ["--initial", str(stored)]
    if "--grid" not in args:
        base += ["--grid", "6x30"]
    with pytest.raises(SystemExit) as info:
        main(base + args)
    assert info.value.code == 2
    assert says in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def test_a_run_without_fields_cannot_be_continued(tmp_path, monkeypatch, capsys):
    plain = tmp_path / "plain"
    assert main(["run", "--angle", "28", "--t-end", "5", "--out", str(plain)] + SMALL) == 0
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--initial", str(plain), "--out",
              str(tmp_path / "x")] + SMALL)
    assert info.value.code == 2 and "made with --fields" in capsys.readouterr().err
