"""A few angles through ``problems.granular.run`` into one xarray dataset
along an ``angle`` dimension (the runs' ``to_xarray()`` concatenated),
saved to NetCDF (``sweep.nc``).

Usage: ``python examples/sweep_dataset.py [--quick] [--out DIR]``;
``--quick``: three angles on a coarse grid to t = 5."""
import argparse
from pathlib import Path

import numpy as np
import xarray as xr

import problems.granular as granular


def main(quick: bool, out: Path) -> xr.Dataset:
    angles = (27.0, 28.0, 29.0) if quick else (26.1, 27.03, 28.0, 28.85, 29.5, 31.2)
    settings = dict(grid=(6, 30), depth=30.0, t_end=5) if quick else dict(depth=40.0)
    runs = [granular.run(angle=a, **settings) for a in angles]
    # each run's scene is a global attribute of its own: kept per angle
    datasets = [r.to_xarray().assign(verdict=r.verdict) for r in runs]
    sweep = xr.concat(datasets, dim=xr.DataArray(list(angles), dims="angle", name="angle",
                                                 attrs={"units": "degree",
                                                        "long_name": "inclination"}),
                      join="outer", combine_attrs="drop_conflicts")
    out.mkdir(parents=True, exist_ok=True)
    sweep.to_netcdf(out / "sweep.nc")
    final = sweep["Vs"].isel(time=-1)
    for angle, vs, verdict in zip(angles, final.values, sweep["verdict"].values):
        print(f"theta = {angle:g} deg: Vs(t_end) = {vs:.4g} sqrt(g d); {verdict}")
    print(f"dataset: {out / 'sweep.nc'} {dict(sweep.sizes)}")
    assert np.all(np.diff(final.values) > 0), "Vs grows with the angle"
    return sweep


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse grid, t_end = 5")
    parser.add_argument("--out", type=Path, default=Path("."), help="folder of sweep.nc")
    args = parser.parse_args()
    main(args.quick, args.out)
