"""``run.nc`` is written with the NetCDF library directly; the file is the
one xarray's ``to_netcdf`` writes of the same :class:`xarray.Dataset`
(:func:`problems.granular.app.run_cf.dataset`, no ``_FillValue`` on the
coordinates, bounds and faces): the same dimensions, variables in the same
order, types, storage, attributes (their types too) and values bit for bit."""
from __future__ import annotations

import netCDF4
import numpy as np
import pytest

from problems.granular.app import outputs, run_cf
from problems.granular.atomic import write_dataset
from problems.granular.cli import main

SMALL = ["--grid", "4x20", "--t-end", "3", "--quiet", "--no-plots"]


def _attrs(obj) -> list:
    return [(k, type(obj.getncattr(k)).__name__, repr(obj.getncattr(k))) for k in obj.ncattrs()]


def differences(new, old) -> list[str]:
    """What differs between the NetCDF files ``new`` and ``old``."""
    found = []
    with netCDF4.Dataset(new) as a, netCDF4.Dataset(old) as b:
        a.set_auto_maskandscale(False)
        b.set_auto_maskandscale(False)
        if a.data_model != b.data_model:
            found.append(f"data model {a.data_model} != {b.data_model}")
        dims = [[(n, len(d), d.isunlimited()) for n, d in x.dimensions.items()] for x in (a, b)]
        if dims[0] != dims[1]:
            found.append(f"dimensions {dims[0]} != {dims[1]}")
        if list(a.variables) != list(b.variables):
            found.append(f"variables {list(a.variables)} != {list(b.variables)}")
        if _attrs(a) != _attrs(b):
            found.append("global attributes")
        for name in set(a.variables) & set(b.variables):
            va, vb = a[name], b[name]
            va.set_auto_maskandscale(False)
            vb.set_auto_maskandscale(False)
            for what, x, y in (("dtype", va.dtype, vb.dtype),
                               ("dimensions", va.dimensions, vb.dimensions),
                               ("attributes", _attrs(va), _attrs(vb)),
                               ("storage", va.chunking(), vb.chunking()),
                               ("filters", va.filters(), vb.filters()),
                               ("endian", va.endian(), vb.endian())):
                if x != y:
                    found.append(f"{name}: {what} {x!r} != {y!r}")
            x, y = np.ascontiguousarray(va[...]), np.ascontiguousarray(vb[...])
            if x.shape != y.shape or x.tobytes() != y.tobytes():
                found.append(f"{name}: values")
    return found


def old_writer(path, *args) -> None:
    ds = run_cf.dataset(*args)
    write_dataset(path, ds, encoding=run_cf.no_fill(ds))


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A small run keeping its fields, and what its writer was given."""
    tmp = tmp_path_factory.mktemp("nc")
    calls = []
    real = outputs.write_netcdf

    def keep(path, *args):
        calls.append(args)
        real(path, *args)

    outputs.write_netcdf = keep
    try:
        assert main(["run", "--angle", "28", *SMALL, "--fields", "all", "--out",
                     str(tmp / "r")]) == 0
    finally:
        outputs.write_netcdf = real
    return tmp, calls[0]


def test_a_runs_file_is_the_one_xarray_writes_of_its_dataset(written):
    tmp, args = written
    old_writer(tmp / "old.nc", *args)
    assert differences(tmp / "r" / "run.nc", tmp / "old.nc") == []


def test_the_end_series_and_a_run_without_fields_are_written_alike(written, tmp_path):
    _, (t, arrays, grid, field_t, fields, record) = written
    arrays = {**arrays, **{k: np.linspace(0.01, 0.02, len(t)) for k in outputs.END_SERIES}}
    for kept in (fields, []):
        args = (t, arrays, grid, field_t if kept else np.array([]), kept, record)
        outputs.write_netcdf(tmp_path / "new.nc", *args)
        old_writer(tmp_path / "old.nc", *args)
        assert differences(tmp_path / "new.nc", tmp_path / "old.nc") == [], len(kept)
