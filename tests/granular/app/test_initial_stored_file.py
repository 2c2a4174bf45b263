"""``run --initial`` from a run.nc that holds a field variable but no usable
field: an empty ``field_time``, or cell faces that are not increasing, are
refused as input (exit 2, the file named, nothing written), never an
internal error."""
from __future__ import annotations

import os

import numpy as np
import pytest
import xarray as xr

from problems.granular.cli import main

SMALL = ["--grid", "4x20", "--quiet", "--no-plots"]


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    out = tmp_path_factory.mktemp("stored") / "run"
    assert main(["run", "--angle", "28", "--t-end", "2", "--fields", "all",
                 "--out", str(out)] + SMALL) == 0
    with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
        return ds.load()


def _write(ds: xr.Dataset, folder) -> None:
    os.makedirs(folder)
    for var in ds.variables.values():
        var.encoding = {}
    ds.to_netcdf(os.path.join(folder, "run.nc"))


def _no_field_times(ds):
    return ds.isel(field_time=slice(0, 0))


def _repeated_z_face(ds):
    zf = ds["z_face"].values.copy()
    zf[5] = zf[6]
    return ds.assign_coords(z_face=zf)


def _reversed_y_face(ds):
    return ds.assign_coords(y_face=ds["y_face"].values[::-1].copy())


@pytest.mark.parametrize("spoil, says", [
    (_no_field_times, "field_time is empty"),
    (_repeated_z_face, "z_face values are not finite and increasing"),
    (_reversed_y_face, "y_face values are not finite and increasing"),
])
def test_a_stored_file_without_a_usable_field_exits_2(stored, tmp_path, monkeypatch, capsys,
                                                       spoil, says):
    source = tmp_path / "source"
    _write(spoil(stored.copy(deep=True)), source)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--t-end", "5", "--grid", "6x20", "--quiet",
              "--no-plots", "--initial", str(source), "--out", "next"])
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    assert says in err and "internal error" not in err
    assert os.listdir(work) == []
    assert np.isfinite(stored["V"].values).all()
