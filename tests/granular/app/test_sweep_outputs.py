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

import xarray as xr  # noqa: E402  (a dependency of the package: never skipped)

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
        if "nv" in var.dims:        # cell bounds: the run's cells, then NaN
            n = var.shape[0]
            np.testing.assert_array_equal(swept[name].values[i][:n], var.values, err_msg=name)
            assert np.isnan(swept[name].values[i][n:]).all()
            assert swept[name].attrs["scale_factor"] == var.attrs["scale_factor"]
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
    with xr.open_dataset(sweep / "sweep.nc", mask_and_scale=False) as swept:
        assert check_cf(swept) == []
        assert swept["angle"].dims == ("angle",) and list(swept["angle"].values) == list(ANGLES)
        assert parses_as_udunits(swept["angle"].attrs["units"])
        assert swept["Vs"].dims == ("angle", "time")
        assert swept["V_wall"].dims == ("angle", "time", "z_index")
        assert swept.attrs["version"] and "git_commit" in swept.attrs
        for i, angle in enumerate(ANGLES):
            folder = sweep / f"theta_{angle:g}"
            record = json.loads((folder / "run.json").read_text())
            with xr.open_dataset(folder / "run.nc", mask_and_scale=False) as run:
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
        if record.get("t_steady") is None:
            assert row["t_steady"] == ""
        else:
            assert float(row["t_steady"]) == pytest.approx(record["t_steady"], rel=1e-9)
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


def test_the_sweep_folder_holds_the_sweeps_files_and_its_runs_and_nothing_else(sweep):
    """Every entry beside the runs' folders is one of the sweep's own files
    (what --overwrite may replace), and no temporary is left."""
    runs = {row["folder"] for row in _summary(sweep / "summary.csv")}
    assert runs == {f"theta_{a:g}" for a in ANGLES}
    entries = {p.name for p in sweep.iterdir()}
    assert runs <= entries and all((sweep / r).is_dir() for r in runs)
    own = entries - runs
    assert {"sweep.nc", "summary.csv", "units.csv"} <= own <= set(SWEEP_FILES)
    assert not any(name.endswith(".tmp") for name in entries)


#: Both sides are written with 10 significant digits (``%.10g``): each is
#: within 5e-10 of the double, so two of them within 1e-9 (relative); 2e-9
#: leaves a margin for the last digit.
PRINTED = 2e-9


def _series(path):
    rows = _summary(path)
    return {k: np.array([float(r[k]) for r in rows]) for k in ("t", "Vs", "Q", "h")}


def test_vs_and_q_of_the_sweep_are_those_of_each_run(sweep):
    """Vs, Q and h of every angle, read from that run's own timeseries.csv and
    run.json, equal the summary row (their final values) and the sweep.nc
    series (at every output time)."""
    summary = {float(r["angle_deg"]): r for r in _summary(sweep / "summary.csv")}
    with xr.open_dataset(sweep / "sweep.nc", mask_and_scale=False) as swept:
        for i, angle in enumerate(ANGLES):
            folder = sweep / f"theta_{angle:g}"
            series = _series(folder / "timeseries.csv")
            record = json.loads((folder / "run.json").read_text())
            assert series["t"][-1] == pytest.approx(float(summary[angle]["t_reached"]))
            # the nearest sweep time of each printed one
            rows = np.abs(swept["time"].values[None, :] - series["t"][:, None]).argmin(axis=1)
            np.testing.assert_allclose(swept["time"].values[rows], series["t"], rtol=PRINTED)
            for key in ("Vs", "Q", "h"):
                final = series[key][-1]
                assert float(summary[angle][key]) == pytest.approx(final, rel=PRINTED, abs=1e-300)
                assert record["final"][key] == pytest.approx(final, rel=PRINTED, abs=1e-300)
                np.testing.assert_allclose(swept[key].values[i][rows], series[key], rtol=PRINTED,
                                           atol=1e-300, err_msg=f"{key} at {angle} deg")
            if summary[angle]["state"] != "not integrated":
                assert series["Vs"][-1] > 0 and series["Q"][-1] > 0       # 28 deg flows
                # h = Q / Vs, recomputed from the run's own columns
                assert series["h"][-1] == pytest.approx(series["Q"][-1] / series["Vs"][-1],
                                                        rel=3 * PRINTED)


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
    with xr.open_dataset(out / "sweep.nc", mask_and_scale=False) as swept:
        assert swept["time"].values[-1] == 2.0
    # a sweep that writes no NetCDF leaves no sweep.nc of an earlier one
    assert main(args + ["--overwrite", "--formats", "csv"] + SMALL) == 0
    assert not (out / "sweep.nc").exists() and (out / "summary.csv").exists()
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "summary.csv",
                                                     "summary_old.csv", "sweep.json",
                                                     "theta_28", "theta_29", "units.csv"]


def test_grids_times_and_ends_that_differ_and_a_run_that_never_started(tmp_path):
    """Two grids of different sizes, a run stopped at its steady state on
    output times of its own, and an angle that never ran."""
    for name, args in (("a", ["--angle", "28", "--grid", "4x20", "--t-end", "2"]),
                       ("b", ["--angle", "28", "--grid", "4x10", "--t-end", "2"]),
                       ("c", ["--angle", "26.1", "--grid", "4x20", "--t-end", "1000",
                              "--stop-steady", "1e-3", "--steady-window", "10"])):
        assert main(["run", *args, "--out", str(tmp_path / name), "--quiet", "--no-plots"]) == 0
    write_sweep_outputs(tmp_path, [(30.0, tmp_path / "never"), (28.0, tmp_path / "a"),
                                   (28.5, tmp_path / "b"), (26.1, tmp_path / "c")],
                        ["granular-flow", "sweep"])
    rows = _summary(tmp_path / "summary.csv")
    assert [r["state"] for r in rows] == ["finished"] * 3 + ["not run"]
    steady = json.loads((tmp_path / "c" / "run.json").read_text())
    assert steady["t_steady"] is not None
    assert float(rows[0]["t_steady"]) == pytest.approx(steady["t_steady"], rel=1e-9)
    assert float(rows[0]["Vs"]) == pytest.approx(steady["final"]["Vs"], rel=1e-9)
    assert rows[1]["t_steady"] == "" and rows[3]["Vs"] == "" and rows[3]["folder"] == "never"
    with xr.open_dataset(tmp_path / "sweep.nc", mask_and_scale=False) as swept:
        assert list(swept["angle"].values) == [26.1, 28.0, 28.5, 30.0]
        assert swept.sizes["z_index"] == 20
        for i, name in ((0, "c"), (1, "a"), (2, "b")):
            with xr.open_dataset(tmp_path / name / "run.nc", mask_and_scale=False) as run:
                _same_as_the_run(swept, i, run)
                later = swept["time"].values > run["time"].values[-1]
                assert np.isnan(swept["Vs"].values[i][later]).all()
        assert swept["time"].values[-1] == steady["t_reached"]       # the union of the times
        assert np.isnan(swept["Vs"].values[3]).all() and swept["state"].values[3] == "not run"
        assert swept["t_steady"].values[0] == steady["t_steady"]
        assert np.isnan(swept["t_steady"].values[1])
