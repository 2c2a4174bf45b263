"""``run.nc``: its variables, their CF attributes, and the file itself,
written with the NetCDF library directly (no xarray on a run's path:
:func:`dataset` builds the same contents as an :class:`xarray.Dataset`, for
the API).

``run.nc`` follows the CF conventions (CF-1.10), so that cf-xarray, pint
(pint-xarray) and UDUNITS (cf-units) read it with no product code.  Every
variable is stored as the model's dimensionless value, with ``units`` its SI
unit (``"m"``, ``"s"``, ``"m/s"``, ``"m^2/s"``: UDUNITS strings that pint
reads too; ``"1"`` for the dimensionless ones) and ``scale_factor`` the model's unit in that SI unit
(sqrt(g d) = 0.0721 m/s for the run's d and g): the CF way to state a
scaled unit, since CF does not take UDUNITS' scaled units (``"0.00053 m"``)
and pint cannot parse them.  So ``xarray.open_dataset`` gives SI values
(``mask_and_scale=False``: the model's values, as stored), and the numbers
on disk still hold for every d with the same dimensionless parameters.
``time`` is the CF time (``axis = "T"``, ``standard_name = "time"``);
``z`` (depth below the free surface, normal to the bed, ``positive =
"down"``, ``axis = "Z"``) and ``y`` (``axis = "Y"``) have CF cell
``bounds`` (``z_bounds``, ``y_bounds``: shape (n, 2), built from the faces,
which stay as ``z_face`` and ``y_face``); no coordinate has a fill value
(the other variables have ``_FillValue = NaN``).
``field_time`` (the times at which the field ``V`` was kept) is a subset of
``time``: the same values.  ``references`` cites the paper the model comes
from (:data:`REFERENCES`).
"""
from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..atomic import replace_atomically, write_failure
from ..model.params import (GRAIN_DIAMETER_M as D_M, GRAVITY_M_S2, TIME_UNIT_S,
                            VELOCITY_UNIT_M_S)
from .provenance import git_commit, package_version

#: Scalar observables (one number per output time), in column order.
SCALARS = ("Vs", "Q", "h", "lambda")
#: Depth profiles (one value per row of cells).
PROFILES = ("V_wall", "V_centre")

#: (units, SI scale, SI units, long name) of every variable written.
VARIABLES = {
    "t": ("sqrt(d/g)", TIME_UNIT_S, "s", "time since release from rest"),
    "z": ("d", D_M, "m", "depth below the free surface (cell centres)"),
    "y": ("d", D_M, "m", "distance from the channel centre (cell centres)"),
    "Vs": ("sqrt(g d)", VELOCITY_UNIT_M_S, "m/s", "surface velocity at the side wall"),
    "Q": ("d sqrt(g d)", VELOCITY_UNIT_M_S * D_M, "m^2/s",
          "flow rate per unit width at the side wall, integral of V_wall over z"),
    "h": ("d", D_M, "m", "mean flowing depth <h> = Q / Vs"),
    "lambda": ("d", D_M, "m", "e-folding length of the wall profile's tail"),
    "V_wall": ("sqrt(g d)", VELOCITY_UNIT_M_S, "m/s", "velocity profile at the side wall"),
    "V_centre": ("sqrt(g d)", VELOCITY_UNIT_M_S, "m/s", "velocity profile at the channel centre"),
    "z_front": ("d", D_M, "m", "depth of the flowing/static frontier across the channel"),
    "V": ("sqrt(g d)", VELOCITY_UNIT_M_S, "m/s", "downslope velocity field V(y, z)"),
    "Vs_error": ("1", 1.0, "1", "estimated relative error of Vs against the PDE (space + time), "
                                "the central value of its bracket"),
    "Q_error": ("1", 1.0, "1", "estimated relative error of Q against the PDE (space + time), "
                               "the central value of its bracket"),
    **{f"{k}_error_{end}": ("1", 1.0, "1", f"{end} end of the bracket of the relative error of "
                                          f"{k} against the PDE (space + time)")
       for k in ("Vs", "Q") for end in ("low", "high")},
}
#: Series a run may add at its end (one value per output time).
END_SERIES = ("Vs_error", "Q_error", "Vs_error_low", "Vs_error_high", "Q_error_low",
              "Q_error_high")
#: The CF version ``run.nc`` and ``sweep.nc`` follow.
CONVENTIONS = "CF-1.10"
#: ``axis`` (and ``positive``) of the coordinates; z is depth measured down
#: from the free surface, normal to the inclined bed.  No CF standard name
#: fits z or y (``depth`` is vertical, z is not on a slope), nor the flow
#: variables; ``time`` has ``standard_name = "time"`` (canonical units s).
AXES = {"time": {"axis": "T", "standard_name": "time"},
        "z": {"axis": "Z", "positive": "down"}, "y": {"axis": "Y"}}
#: The CF (UDUNITS) SI unit of each model unit.
CF_UNITS = {"1": "1", "d": "m", "sqrt(d/g)": "s", "sqrt(g d)": "m/s", "d sqrt(g d)": "m^2/s"}
#: The paper the model comes from, and the one that proposed its rheology
#: (``references`` of ``run.nc`` and ``sweep.nc``; CITATION.cff lists them too).
REFERENCES = ("P. Jop, Y. Forterre and O. Pouliquen, Initiation of granular surface flows "
              "in a narrow channel (IUSTI, CNRS UMR 6595, Marseille); "
              "P. Jop, Y. Forterre and O. Pouliquen, A constitutive law for dense granular "
              "flows, Nature 441, 727-730 (2006), doi:10.1038/nature04801")


def unit_scale(model_units: str, d: float = D_M, g: float = GRAVITY_M_S2) -> float:
    """The model unit ``model_units`` in its SI unit (:data:`CF_UNITS`), for
    grains of diameter ``d`` (m) under gravity ``g`` (m s-2)."""
    return {"1": 1.0, "d": d, "sqrt(d/g)": math.sqrt(d / g), "sqrt(g d)": math.sqrt(g * d),
            "d sqrt(g d)": d * math.sqrt(g * d)}[model_units]


def cf_attrs(name: str, d: float = D_M, g: float = GRAVITY_M_S2) -> dict:
    """The CF attributes of a variable measured as ``VARIABLES[name]``: its
    SI ``units``, the ``scale_factor`` that takes the stored model value to
    them (none for a dimensionless variable), and the long name; ``d`` (m)
    and ``g`` (m s-2) fix the scale."""
    units, _, _, long_name = VARIABLES[name]
    attrs = {"units": CF_UNITS[units], "long_name": long_name}
    if units != "1":
        attrs["scale_factor"] = unit_scale(units, d, g)
        attrs["comment"] = (f"stored in the model's unit {units} (d = {d:g} m, g = {g:g} m s-2); "
                            f"scale_factor times the stored value is in {CF_UNITS[units]}")
    return attrs


def bounds(faces) -> np.ndarray:
    """CF cell bounds, shape (n, 2), of the cells between ``faces`` (n + 1)."""
    faces = np.asarray(faces, float)
    return np.stack([faces[:-1], faces[1:]], axis=-1)


def no_fill(ds) -> dict:
    """The encoding that writes ``ds``'s coordinates and cell bounds with no
    ``_FillValue`` (CF: a coordinate has no missing values)."""
    names = set(ds.coords) | {v.attrs["bounds"] for v in ds.variables.values()
                              if "bounds" in v.attrs} | {"z_face", "y_face"}
    return {n: {"_FillValue": None} for n in names if n in ds.variables
            and ds[n].dtype.kind == "f"}


def grain_and_gravity(record: dict) -> tuple[float, float]:
    """``(d, g)`` (m, m s-2) of a run, from the SI units its ``run.json``
    states (``units``: ``time_unit_s`` sqrt(d/g), ``velocity_unit_m_s``
    sqrt(g d)); the paper's glass beads when it states none."""
    units = record.get("units") or {}
    try:
        t_s, v_m_s = float(units["time_unit_s"]), float(units["velocity_unit_m_s"])
    except (KeyError, TypeError, ValueError):
        return D_M, GRAVITY_M_S2
    return t_s * v_m_s, v_m_s / t_s


def contents(t, arrays: dict, grid, field_t, fields, record: dict):
    """What ``run.nc`` holds, as stored: ``(data, coords, attrs)``, the data
    variables and the coordinates each ``name -> (dims, values, attributes)``
    in file order, and the global attributes.  ``arrays`` (name -> values at
    the output times ``t``, sqrt(d/g)) on ``grid``, the fields ``V(y, z)`` at
    ``field_t``, and ``record`` (what ``run.json`` says) as global
    attributes.  The values are the model's (dimensionless); each variable's
    ``scale_factor`` takes them to its SI ``units``."""
    d, g = grain_and_gravity(record)

    def var(dims, data, name, **extra):
        return (dims, data, {**cf_attrs(name, d, g), **extra})

    data = {}
    for k, a in arrays.items():
        dims = ("time",) if k in SCALARS + END_SERIES else ("time", "z") if k in PROFILES else ("time", "y")
        data[k] = var(dims, a.reshape(len(t), -1) if dims != ("time",) else a, k)
    if "lambda" in data:        # the same series under a name that is an identifier
        data["lambda_"] = (data["lambda"][0], data["lambda"][1],
                           {**data["lambda"][2], "comment": "the same values as lambda"})
    coords = {"time": var(("time",), np.asarray(t, float), "t", **AXES["time"]),
              "z": var(("z",), grid.z_centres, "z", bounds="z_bounds", **AXES["z"]),
              "y": var(("y",), grid.y_centres, "y", bounds="y_bounds", **AXES["y"])}
    # CF cell bounds, and the faces themselves (a graded grid is not known
    # from its centres alone); bounds take the coordinate's units (CF) and
    # carry its scale_factor, so that reading scales them alike
    length = {"scale_factor": unit_scale("d", d, g)}
    data["z_bounds"] = (("z", "nv"), bounds(grid.z_faces), dict(length))
    data["y_bounds"] = (("y", "nv"), bounds(grid.y_faces), dict(length))
    data["z_face"] = var(("z_face",), grid.z_faces, "z", long_name="cell faces in depth")
    data["y_face"] = var(("y_face",), grid.y_faces, "y", long_name="cell faces across the width")
    if fields:
        coords["field_time"] = var(("field_time",), field_t, "t",
                                   long_name="output times at which the field V was kept",
                                   comment="a subset of time (the same values)")
        data["V"] = var(("field_time", "z", "y"), np.array(fields), "V")
    version, commit = package_version(), git_commit()
    attrs = {"Conventions": CONVENTIONS,
             "title": "granular channel flow: mu(I) rheology, Coulomb side walls",
             "source": f"granular-mol {version}" + (f" (git {commit})" if commit else ""),
             "history": f"{record.get('finished', _now())}: "
                        f"{' '.join(record.get('command', []))}",
             "references": REFERENCES,
             "scene": record.get("scene_toml", ""),
             "command": " ".join(record.get("command", [])),
             "date": record.get("finished", _now()),
             "version": version, "git_commit": commit or "",
             "versions": json.dumps(_jsonable(record.get("versions", {}))),
             "state": record.get("state", ""), "verdict": str(record.get("verdict", "")),
             "message": str(record.get("message", "")), "backend": str(record.get("backend", "")),
             "t_reached": float(t[-1]) if len(t) else 0.0,
             "grain_diameter_m": d, "gravity_m_s2": g,
             "length_unit": f"d (grain diameter, {d * 1e3:g} mm)", "time_unit": "sqrt(d/g)",
             "velocity_unit": "sqrt(g d)"}
    for section, table in (record.get("scene") or {}).items():
        if isinstance(table, dict):
            for key, value in table.items():
                if isinstance(value, (bool, int, float, str)):
                    attrs[f"scene_{section}_{key}"] = (str(value).lower()
                                                       if isinstance(value, bool) else value)
    return data, coords, attrs


def dataset(t, arrays: dict, grid, field_t, fields, record: dict):
    """The :class:`xarray.Dataset` that ``run.nc`` holds, as stored
    (:func:`contents`); :func:`xarray.decode_cf` applies each variable's
    ``scale_factor``, as reading ``run.nc`` does."""
    import xarray as xr

    data, coords, attrs = contents(t, arrays, grid, field_t, fields, record)
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_netcdf(path: Path, t, arrays: dict, grid, field_t, fields, record: dict) -> None:
    """``run.nc`` (NetCDF-4, CF-1.10; see the module docstring), whole or not
    at all; a failure is an :class:`OSError` naming the file.  The file
    is the one ``xarray.Dataset.to_netcdf`` writes of :func:`dataset` with
    no ``_FillValue`` on the coordinates, the cell bounds and the faces:
    the same dimensions, variables (data variables, then coordinates),
    attributes and values."""
    data, coords, attrs = contents(t, arrays, grid, field_t, fields, record)
    variables = {**data, **coords}
    unfilled = set(coords) | {"z_bounds", "y_bounds", "z_face", "y_face"}

    def write(tmp: Path) -> None:
        import netCDF4

        try:
            nc = netCDF4.Dataset(tmp, mode="w", format="NETCDF4")
            try:
                for key, value in attrs.items():
                    nc.setncattr(key, value)
                sizes = {}
                for dims, values, _ in variables.values():
                    for dim, n in zip(dims, np.shape(values)):
                        sizes.setdefault(dim, n)
                for dim, n in sizes.items():
                    nc.createDimension(dim, n)
                made = []
                for name, (dims, values, var_attrs) in variables.items():
                    values = np.asarray(values)
                    fill = None if name in unfilled or values.dtype.kind != "f" else np.nan
                    v = nc.createVariable(name, values.dtype, dims, fill_value=fill)
                    v.set_auto_maskandscale(False)     # the values as given: no scale_factor
                    for key, value in var_attrs.items():
                        v.setncattr(key, value)
                    made.append((v, values))
                for v, values in made:
                    v[...] = values
            finally:
                nc.close()
        except (OSError, RuntimeError) as exc:
            raise write_failure(exc, path) from None
    replace_atomically(path, write)


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    return obj
