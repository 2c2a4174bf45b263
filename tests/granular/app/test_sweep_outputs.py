"""A sweep's own outputs: ``sweep.nc`` (every angle along ``angle``, the
same values as each run's ``run.nc``) and ``summary.csv`` (one row per
angle, the same values as each run's ``run.json``), which ``--overwrite``
replaces, leaving every other file."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from problems.granular.cli import main
from problems.granular.app.output_folder import SWEEP_FILES
from problems.granular.app.sweep_outputs import SUMMARY_COLUMNS, write_sweep_outputs

from .test_cf_outputs import check_cf, parses_as_udunits

xr = pytest.importorskip("xarray")

SMALL = ["--grid", "4x20", "--t-end", "3", "--quiet", "--no-plots"]
ANGLES = (20.0, 28.0)


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "s"
    assert main(["sweep", "--angles", *map(str, ANGLES), "--jobs", "2", "--out", str(out)]
                + SMALL) == 0
    return out


def _summary(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _same_as_the_run(swept, i, run):
    """Angle ``i`` of ``sweep.nc`` holds exactly what the run's ``run.nc`` holds."""
    rows = np.searchsorted(swept["time"].values, run["time"].values)
    np.testing.assert_array_equal(swept["time"].values[rows], run["time"].values)
    for name, var in run.data_vars.items():
        if "field_time" in var.dims:
            assert name not in swept
            continue
        got = swept[name].values[i][rows]
        if var.ndim == 2:
            got = got[:, : var.shape[1]]
            assert np.isnan(swept[name].values[i][rows][:, var.shape[1]:]).all()
        np.testing.assert_array_equal(got, var.values, err_msg=name)
        assert swept[name].attrs["units"] == var.attrs["units"]
    for grid in ("z", "y", "z_face", "y_face"):
        n = run.sizes[grid]
        np.testing.assert_array_equal(swept[grid].values[i][:n], run[grid].values)


def test_sweep_nc_has_every_angle_and_each_runs_values(sweep):
    with xr.open_dataset(sweep / "sweep.nc") as swept:
        assert check_cf(swept) == []
        assert swept["angle"].dims == ("angle",) and list(swept["angle"].values) == list(ANGLES)
        assert parses_as_udunits(swept["angle"].attrs["units"])
        assert swept["Vs"].dims == ("angle", "time")
        assert swept["V_wall"].dims == ("angle", "time", "z_index")
        assert swept.attrs["version"] and "git_commit" in swept.attrs
        for i, angle in enumerate(ANGLES):
            folder = sweep / f"theta_{angle:g}"
            record = json.loads((folder / "run.json").read_text())
            with xr.open_dataset(folder / "run.nc") as run:
                _same_as_the_run(swept, i, run)
            assert swept["state"].values[i] == record["state"]
            assert swept["t_reached"].values[i] == record["t_reached"]
            assert swept["folder"].values[i] == folder.name


def test_summary_csv_has_each_runs_record(sweep):
    rows = _summary(sweep / "summary.csv")
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    assert [float(r["angle_deg"]) for r in rows] == list(ANGLES)
    for row in rows:
        record = json.loads((sweep / row["folder"] / "run.json").read_text())
        assert row["state"] == record["state"]
        assert float(row["t_reached"]) == record["t_reached"]
        assert row["t_steady"] == ("" if record.get("t_steady") is None
                                   else pytest.approx(record["t_steady"]))
        for k in ("Vs", "Q", "h"):
            assert float(row[k]) == pytest.approx(record["final"][k], rel=1e-9, abs=1e-300)
        if record["state"] == "not integrated":          # below the threshold: at rest
            assert row["steps"] == row["wall_time_s"] == "" and float(row["Vs"]) == 0.0
        else:
            assert int(row["steps"]) == record["stats"]["n_steps"]
            assert float(row["wall_time_s"]) == pytest.approx(record["wall_time_s"], rel=1e-9)
    units = {(r["file"], r["column"]): r for r in _summary(sweep / "units.csv")}
    assert set(units) == {("summary.csv", c) for c in SUMMARY_COLUMNS}
    assert units[("summary.csv", "Vs")]["model_units"] == "sqrt(g d)"
    assert units[("summary.csv", "wall_time_s")]["si_units"] == "s"


def test_the_sweep_files_are_the_sweeps_own():
    assert {"sweep.nc", "summary.csv", "units.csv", ".sweep.nc.tmp"} <= set(SWEEP_FILES)


def test_overwrite_replaces_the_sweep_files_and_nothing_else(tmp_path):
    out = tmp_path / "s"
    args = ["sweep", "--angles", "28", "29", "--out", str(out)]
    assert main(args + SMALL) == 0
    (out / "notes.txt").write_text("the user's\n")
    (out / "summary_old.csv").write_text("kept\n")
    before = (out / "sweep.nc").stat().st_ino
    assert main(args + ["--overwrite", "--grid", "4x20", "--t-end", "2", "--quiet",
                        "--no-plots"]) == 0
    assert (out / "notes.txt").read_text() == "the user's\n"
    assert (out / "summary_old.csv").read_text() == "kept\n"
    assert [float(r["t_reached"]) for r in _summary(out / "summary.csv")] == [2.0, 2.0]
    assert (out / "sweep.nc").stat().st_ino != before
    with xr.open_dataset(out / "sweep.nc") as swept:
        assert swept["time"].values[-1] == 2.0
    # a sweep that writes no NetCDF leaves no sweep.nc of an earlier one
    assert main(args + ["--overwrite", "--formats", "csv"] + SMALL) == 0
    assert not (out / "sweep.nc").exists() and (out / "summary.csv").exists()
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.csv",
                                                     "summary_old.csv", "theta_28", "theta_29",
                                                     "units.csv"]


def test_grids_of_different_sizes_and_a_run_that_never_started(tmp_path):
    for name, grid in (("a", "4x20"), ("b", "4x10")):
        assert main(["run", "--angle", "28", "--out", str(tmp_path / name), "--grid", grid,
                     "--t-end", "2", "--quiet", "--no-plots"]) == 0
    write_sweep_outputs(tmp_path, [(30.0, tmp_path / "never"), (28.0, tmp_path / "a"),
                                   (28.5, tmp_path / "b")], ["granular-flow", "sweep"])
    rows = _summary(tmp_path / "summary.csv")
    assert [r["state"] for r in rows] == ["finished", "finished", "not run"]
    with xr.open_dataset(tmp_path / "sweep.nc") as swept:
        assert list(swept["angle"].values) == [28.0, 28.5, 30.0]
        assert swept.sizes["z_index"] == 20
        for i, name in ((0, "a"), (1, "b")):
            with xr.open_dataset(tmp_path / name / "run.nc") as run:
                _same_as_the_run(swept, i, run)
        assert np.isnan(swept["Vs"].values[2]).all() and swept["state"].values[2] == "not run"
