"""The outputs load the way people expect: ``run.nc`` follows the CF
conventions (SI units a UDUNITS parser reads with the model's unit as
``scale_factor``, the axes of the coordinates, one time axis), the CSV
files have their units beside them, and both ``run.nc``
and ``run.json`` say which code wrote them."""
from __future__ import annotations

import csv
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from problems.granular.cli import main
from problems.granular.app import provenance
from problems.granular.model.params import (GRAIN_DIAMETER_M, TIME_UNIT_S,
                                            VELOCITY_UNIT_M_S)

import xarray as xr  # noqa: E402  (a dependency of the package: never skipped)

SMALL = ["--grid", "4x20", "--t-end", "3", "--quiet", "--no-plots"]
#: What the outputs may say in ``units`` when no UDUNITS parser is installed.


def parses_as_udunits(units: str) -> bool:
    """``units`` is a unit UDUNITS reads (through cf_units, a test
    dependency: it must be installed, never skipped)."""
    import cf_units

    try:
        cf_units.Unit(units)
    except ValueError:
        return False
    return True


def check_cf(ds) -> list[str]:
    """What in ``ds`` (read as stored: ``mask_and_scale=False``) breaks the
    CF rules these outputs follow."""
    problems = []
    if ds.attrs.get("Conventions") != "CF-1.10":
        problems.append(f"Conventions = {ds.attrs.get('Conventions')!r}")
    if "Jop" not in ds.attrs.get("references", ""):
        problems.append("no references")
    for name, var in ds.variables.items():
        if var.dtype.kind in "OSU":             # labels (state, folder) have no units
            continue
        units = var.attrs.get("units")
        if name.endswith("_bounds"):            # CF: a bounds variable takes its coordinate's
            units = ds[name.replace("_bounds", "")].attrs["units"]
        if units is None:
            problems.append(f"{name}: no units")
        elif not parses_as_udunits(units):
            problems.append(f"{name}: units {units!r} do not parse")
        for custom in ("model_units", "si_scale", "si_units"):
            if custom in var.attrs:
                problems.append(f"{name}: custom attribute {custom}")
        if not name.endswith("_bounds") and "long_name" not in var.attrs \
                and "standard_name" not in var.attrs:
            problems.append(f"{name}: neither long_name nor standard_name")
    z = ds["z"].attrs
    if z.get("positive") != "down" or z.get("axis") != "Z":
        problems.append(f"z: positive {z.get('positive')!r}, axis {z.get('axis')!r}")
    if ds["y"].attrs.get("axis") != "Y":
        problems.append("y without its axis")
    t = ds["time"].attrs
    if t.get("axis") != "T" or t.get("standard_name") != "time" or t.get("units") != "s":
        problems.append(f"time: {t}")
    return problems


def test_the_checks_catch_what_they_check():
    bad = xr.Dataset({"Vs": (("time",), [0.0], {"units": "sqrt(g d)", "long_name": "v"}),
                      "h": (("time",), [0.0], {"long_name": "h", "si_scale": 1.0})},
                     coords={"time": ("time", [0.0], {"units": "1", "long_name": "t"}),
                             "z": ("z", [0.0], {"units": "1", "long_name": "z"}),
                             "y": ("y", [0.0], {"units": "1", "long_name": "y"})})
    problems = "\n".join(check_cf(bad))
    for words in ("Conventions", "references", "Vs: units 'sqrt(g d)' do not parse",
                  "h: no units", "h: custom attribute si_scale", "z:", "y without", "time:"):
        assert words in problems, problems
    assert not parses_as_udunits("sqrt(d/g)")


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cf") / "run"
    assert main(["run", "--angle", "28", "--fields", "1,2.5", "--out", str(out)] + SMALL) == 0
    return out


def test_run_nc_follows_the_cf_conventions(one_run):
    with xr.open_dataset(one_run / "run.nc", mask_and_scale=False) as ds:
        assert check_cf(ds) == []
        assert ds["Vs"].attrs["units"] == "m/s" and ds["z"].attrs["units"] == "m"
        # the model's values are stored, the scale of its unit beside them
        assert ds["Vs"].attrs["scale_factor"] == pytest.approx(VELOCITY_UNIT_M_S, rel=1e-14)
        assert ds["time"].attrs["scale_factor"] == pytest.approx(TIME_UNIT_S, rel=1e-14)
        assert ds["z"].attrs["scale_factor"] == pytest.approx(GRAIN_DIAMETER_M, rel=1e-14)
        stored_t = ds["time"].values
    with xr.open_dataset(one_run / "run.nc") as ds:       # read: in SI
        np.testing.assert_allclose(ds["time"].values, stored_t * TIME_UNIT_S, rtol=1e-14)
        assert set(ds["field_time"].values) <= set(ds["time"].values)
        assert "subset of time" in ds["field_time"].attrs["comment"]
        # every earlier name is kept, and lambda is there under an identifier too
        assert {"Vs", "Q", "h", "lambda", "V_wall", "V_centre", "z_front", "V", "z_face",
                "y_face"} <= set(ds.variables)
        np.testing.assert_array_equal(ds["lambda_"].values, ds["lambda"].values)


def test_the_csv_files_have_their_units_beside_them(one_run):
    rows = list(csv.DictReader(open(one_run / "units.csv")))
    by = {(r["file"], r["column"]): r for r in rows}
    series = next(csv.reader(open(one_run / "timeseries.csv")))
    profiles = next(csv.reader(open(one_run / "profiles.csv")))
    assert series == ["t", "Vs", "Q", "h", "lambda"]        # the columns as they were
    assert {("timeseries.csv", c) for c in series} | {("profiles.csv", c) for c in profiles} \
        == set(by)
    assert by[("timeseries.csv", "t")]["model_units"] == "sqrt(d/g)"
    assert float(by[("timeseries.csv", "t")]["si_scale"]) == TIME_UNIT_S
    assert by[("profiles.csv", "V_wall")]["si_units"] == "m/s"


def test_run_json_and_run_nc_name_the_version_and_the_commit(one_run):
    record = json.loads((one_run / "run.json").read_text())
    assert record["version"] == provenance.package_version() != ""
    head = None
    if shutil.which("git"):
        done = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              cwd=Path(provenance.__file__).parent)
        head = done.stdout.strip() if done.returncode == 0 else None
    if head is not None:        # run from a checkout (as the tests are)
        assert record["git_commit"] == head
    with xr.open_dataset(one_run / "run.nc") as ds:
        assert ds.attrs["version"] == record["version"]
        assert ds.attrs["git_commit"] == (record["git_commit"] or "")
    # and the scalars at the last output time
    series = list(csv.DictReader(open(one_run / "timeseries.csv")))
    assert record["final"]["t"] == float(series[-1]["t"]) == record["t_reached"]
    for k in ("Vs", "Q", "h"):
        assert record["final"][k] == pytest.approx(float(series[-1][k]), rel=1e-9)


def test_no_commit_is_named_without_git_or_outside_a_checkout(monkeypatch, tmp_path):
    def no_git(*args, **kwargs):
        raise FileNotFoundError("git")

    def other_repo(*args, **kwargs):
        return subprocess.CompletedProcess(args, 0, f"{tmp_path}\n{'a' * 40}\n", "")

    try:
        for fake in (no_git, other_repo):
            provenance.git_commit.cache_clear()
            monkeypatch.setattr(provenance.subprocess, "run", fake)
            assert provenance.git_commit() is None
            assert provenance.provenance()["git_commit"] is None
    finally:
        monkeypatch.undo()
        provenance.git_commit.cache_clear()


def test_profiles_csv_holds_the_profiles_of_profiles_npz_row_by_row(one_run):
    """One row per output time and depth, time outer, depth inner, each value
    to 10 significant digits of the npz's (the depth part of the rows is
    formatted once, the profiles at each output)."""
    import numpy as np

    with np.load(one_run / "profiles.npz") as npz:
        t, z, wall, centre = (npz[k] for k in ("t", "z", "V_wall", "V_centre"))
    with open(one_run / "profiles.csv", newline="") as fh:
        reader = csv.reader(fh)
        assert next(reader) == ["t", "z", "V_wall", "V_centre"]
        table = np.array([[float(x) for x in row] for row in reader])
    assert table.shape == (t.size * z.size, 4)
    expected = np.column_stack([np.repeat(t, z.size), np.tile(z, t.size), wall.ravel(),
                                centre.ravel()])
    np.testing.assert_allclose(table, expected, rtol=1e-9, atol=0)
    assert open(one_run / "profiles.csv", newline="").read().count("\r\n") == table.shape[0] + 1
