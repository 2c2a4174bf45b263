"""``run.nc`` and ``sweep.nc`` read by the field's own tools, with no code of
the product: cf-xarray finds the axes and the cell bounds, pint (through
pint-xarray) converts the surface velocity to m/s, and UDUNITS (cf-units)
parses every variable's units.  The velocity in m/s must equal the run's
own SI figure: the value ``run.json`` gives at the last output time times
the velocity unit sqrt(g d) in m/s that ``run.json`` states."""
from __future__ import annotations

import json

import netCDF4
import numpy as np
import pytest
import xarray as xr

import cf_units
import cf_xarray.units  # registers the .cf accessor; a pint registry for UDUNITS
import pint_xarray  # noqa: F401  (registers the .pint accessor)

from problems.granular.cli import main

SHORT = ["--t-end", "2", "--grid", "4x20", "--no-plots", "--quiet"]


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("readers")
    assert main(["run", "--angle", "28", "--out", str(root / "run")] + SHORT) == 0
    assert main(["sweep", "--angles", "27", "29", "--out", str(root / "sweep")] + SHORT) == 0
    return root


def si_velocity(record: dict) -> float:
    """The run's own SI figure of Vs at its last output time, m/s."""
    return record["final"]["Vs"] * record["units"]["velocity_unit_m_s"]


def coordinate_names(nc: netCDF4.Dataset) -> set[str]:
    """The coordinates of a file as stored: dimension coordinates, those a
    variable names in ``coordinates``, and cell bounds."""
    names = {n for n in nc.variables if n in nc.dimensions}
    for var in nc.variables.values():
        attrs = var.ncattrs()
        if "coordinates" in attrs:
            names |= set(var.getncattr("coordinates").split())
        if "bounds" in attrs:
            names.add(var.getncattr("bounds"))
    return names & set(nc.variables)


def check_readers(path, cells: int | None = None) -> xr.Dataset:
    """What every file must pass: cf-units parses each variable's units, no
    coordinate has a fill value, cf-xarray finds T, Y, Z and the bounds of
    z and y.  Returns the dataset read by xarray (in SI)."""
    with netCDF4.Dataset(path) as nc:
        for name, var in nc.variables.items():
            if var.dtype == str or var.dtype.kind == "S":
                continue
            units = var.getncattr("units") if "units" in var.ncattrs() else \
                nc.variables[name.replace("_bounds", "")].getncattr("units")
            cf_units.Unit(units)                   # raises on units UDUNITS does not read
        coords = coordinate_names(nc)
        assert {"time", "z", "y", "z_bounds", "y_bounds"} <= coords
        with_fill = [n for n in coords if "_FillValue" in nc.variables[n].ncattrs()]
        assert with_fill == [], with_fill
    ds = xr.load_dataset(path)
    assert ds.cf.axes["T"] == ["time"] and ds.cf.axes["Z"] == ["z"] and ds.cf.axes["Y"] == ["y"]
    assert ds.cf.bounds["z"] == ["z_bounds"] and ds.cf.bounds["y"] == ["y_bounds"]
    assert ds.attrs["Conventions"] == "CF-1.10" and "Jop" in ds.attrs["references"]
    return ds


def test_run_nc_is_read_by_cf_xarray_pint_and_udunits(folders):
    record = json.loads((folders / "run" / "run.json").read_text())
    ds = check_readers(folders / "run" / "run.nc")
    for registry in (None, cf_xarray.units.units):     # pint's own, and cf-xarray's UDUNITS one
        q = ds.pint.quantify(unit_registry=registry)
        vs = q["Vs"].isel(time=-1).pint.to("m/s")
        assert float(vs.pint.magnitude) == pytest.approx(si_velocity(record), rel=1e-10)
    assert float(q["time"].pint.to("s").pint.magnitude[-1]) == pytest.approx(
        record["final"]["t"] * record["units"]["time_unit_s"], rel=1e-10)
    # the bounds of cell i are faces i and i + 1 (here in m, as read)
    np.testing.assert_array_equal(ds["z_bounds"].values[:, 0], ds["z_face"].values[:-1])
    np.testing.assert_array_equal(ds["z_bounds"].values[:, 1], ds["z_face"].values[1:])
    np.testing.assert_array_equal(ds["y_bounds"].values[:, 0], ds["y_face"].values[:-1])
    np.testing.assert_array_equal(ds["y_bounds"].values[:, 1], ds["y_face"].values[1:])
    assert np.all((ds["z_bounds"][:, 0] < ds["z"]) & (ds["z"] < ds["z_bounds"][:, 1]))
    # as stored, the model's values: the faces in d
    with xr.open_dataset(folders / "run" / "run.nc", mask_and_scale=False) as raw:
        assert raw["z_face"].values[0] == 0 and raw["z_face"].values[-1] > 10


def test_sweep_nc_is_read_by_cf_xarray_pint_and_udunits(folders):
    sweep = folders / "sweep"
    ds = check_readers(sweep / "sweep.nc")
    q = ds.pint.quantify()
    for i, angle in enumerate(ds["angle"].values):
        record = json.loads((sweep / f"theta_{angle:g}" / "run.json").read_text())
        last = q["Vs"].isel(angle=i).dropna("time").isel(time=-1).pint.to("m/s")
        assert float(last.pint.magnitude) == pytest.approx(si_velocity(record), rel=1e-10)
        faces = ds["z_face"].isel(angle=i).dropna("z_face_index").values
        cells = ds["z_bounds"].isel(angle=i).values[: faces.size - 1]
        np.testing.assert_array_equal(cells[:, 0], faces[:-1])
        np.testing.assert_array_equal(cells[:, 1], faces[1:])
