"""A few angles through ``problems.granular.run`` into one xarray dataset
along an ``angle`` dimension (the runs' ``to_xarray()`` concatenated),
saved to NetCDF (``sweep.nc``).

Usage: ``python examples/sweep_dataset.py [--quick] [--out DIR]``
(as the product's commands: a new folder ``sweep_dataset`` by default, ``-2``,
``-3``... if it exists; ``--out DIR`` a new or an empty folder; an existing
file is never replaced);
``--quick``: three angles on one coarse uniform grid to t = 5 (every
variable along ``angle``); without it the paper's angles on their default
graded grids to t = 200 (the series over time along ``angle``; each angle's
grid follows its flowing depth)."""
import argparse
import sys
from pathlib import Path

import numpy as np
import xarray as xr

import problems.granular as granular
from problems.granular.app.run_cf import no_fill


def main(quick: bool, out: Path) -> xr.Dataset:
    angles = (27.0, 28.0, 29.0) if quick else (26.1, 27.03, 28.0, 28.85, 29.5, 31.2)
    settings = dict(grid=(6, 30), depth=30.0, t_end=5) if quick else {}
    runs = [granular.run(angle=a, **settings) for a in angles]
    datasets = [r.to_xarray() for r in runs]
    if any(not (ds["z"].equals(datasets[0]["z"]) and ds["y"].equals(datasets[0]["y"]))
           for ds in datasets):
        # the graded default grid follows the flowing depth of each angle:
        # along angle, only the series over time share their coordinates
        datasets = [ds[[k for k in ds.data_vars if ds[k].dims == ("time",)]]
                    for ds in datasets]
    # what differs between the runs is kept per angle, the rest as global attributes
    datasets = [ds.assign(verdict=r.verdict, scene=ds.attrs["scene"])
                for ds, r in zip(datasets, runs)]
    sweep = xr.concat(datasets, dim=xr.DataArray(list(angles), dims="angle", name="angle",
                                                 attrs={"units": "degree",
                                                        "long_name": "inclination"}),
                      join="outer", combine_attrs="drop_conflicts")
    out.mkdir(parents=True, exist_ok=True)
    if (out / "sweep.nc").exists():      # never a file this script did not write
        raise FileExistsError(f"{out / 'sweep.nc'} exists: give a new folder")
    # CF: coordinates and cell bounds carry no fill value (xarray's default
    # encoding gives every float variable one)
    sweep.to_netcdf(out / "sweep.nc", encoding=no_fill(sweep))
    final = sweep["Vs"].isel(time=-1)
    for angle, vs, verdict in zip(angles, final.values, sweep["verdict"].values):
        print(f"theta = {angle:g} deg: Vs(t_end) = {vs:.4g} sqrt(g d); {verdict}")
    print(f"dataset: {out / 'sweep.nc'} {dict(sweep.sizes)}")
    assert np.all(np.diff(final.values) > 0), "Vs grows with the angle"
    return sweep


if __name__ == "__main__":
    from problems.granular.app.output_folder import claim_out

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse grid, t_end = 5")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder of sweep.nc (default: a new folder sweep_dataset)")
    args = parser.parse_args()
    try:        # claimed before anything runs, by the product's own rules
        folder = claim_out(args.out, overwrite=False, default="sweep_dataset",
                           names=("sweep.nc",))
    except granular.InputError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        sys.exit(2)
    with folder:
        main(args.quick, folder.path)
