"""What a sweep writes beside its runs' folders, read back from the runs'
own files once they have ended (so it says exactly what they say).

``summary.csv``
    One row per angle, in increasing angle: ``angle_deg, state, reason,
    t_reached, t_steady, Vs, Q, h, steps, wall_time_s, folder``.  ``reason``
    says why a run failed (empty otherwise); an angle whose worker was lost
    for good (:func:`~.executor.run_all`) is ``failed`` with the executor's
    reason, whatever its ``run.json`` still says (``running``: its process
    ended before writing its end).  ``Vs, Q, h`` are the
    values at the run's last output time (the steady state when the run
    stopped there; ``run.json`` ``"final"``), ``t_steady`` is empty when no
    steady state was reached, ``steps`` and ``wall_time_s`` are empty for
    an angle answered without integrating (below the threshold).  An angle
    whose run never started (a sweep interrupted first) has state
    ``not run``.  ``units.csv`` beside it gives each column's units.

``sweep.nc`` (CF-1.10, the units as in ``run.nc``: the model's values
stored, each with its SI ``units`` and ``scale_factor``; written when the
runs write NetCDF)
    Every angle along an ``angle`` dimension.  The scalar series (``Vs, Q,
    h, lambda, ...``) are ``(angle, time)`` on one time axis, the union of
    the runs' output times: a sweep's runs share their output times, so
    this is each run's own axis, and a run that ended earlier (a steady
    state, a failure, an interruption) is NaN after its last time.  The
    profiles keep each angle's own grid (the depth of the pile, and so the
    grid, differs per angle; nothing is interpolated): ``V_wall`` and
    ``V_centre`` are ``(angle, time, z_index)`` with the auxiliary
    coordinate ``z(angle, z_index)``, ``z_front`` is ``(angle, time,
    y_index)`` with ``y(angle, y_index)``, and the cell faces are
    ``z_face(angle, z_face_index)`` and ``y_face(angle, y_face_index)``, and the cell bounds
    ``z_bounds(angle, z_index, nv)`` and ``y_bounds(angle, y_index, nv)``
    (of ``z`` and ``y``); a shorter grid is NaN-padded.  No coordinate has
    a fill value.  The fields ``V(y, z)`` stay in the runs'
    ``run.nc``.  ``state``, ``t_reached`` and ``t_steady`` are per angle.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..atomic import write_dataset
from .outputs import (CONVENTIONS, REFERENCES, VARIABLES, _now, cf_attrs,
                      no_fill, write_csv)
from .provenance import git_commit, package_version

#: The columns of ``summary.csv``.
SUMMARY_COLUMNS = ("angle_deg", "state", "reason", "t_reached", "t_steady", "Vs", "Q", "h", "steps",
                   "wall_time_s", "folder")
#: (model units, SI scale, SI units, long name) of the summary's columns
#: that are not in :data:`~problems.granular.app.outputs.VARIABLES`.
_SUMMARY_UNITS = {
    "angle_deg": ("degree", 1.0, "degree", "inclination of the channel"),
    "state": ("", "", "", "how the run ended (finished, failed, interrupted, not integrated, "
                          "not run)"),
    "reason": ("", "", "", "why the run failed (empty: it did not)"),
    "t_reached": VARIABLES["t"][:3] + ("last output time reached",),
    "t_steady": VARIABLES["t"][:3] + ("time at which the steady state was detected "
                                      "(empty: not reached)",),
    "steps": ("1", 1.0, "1", "steps taken by the integrator"),
    "wall_time_s": ("s", 1.0, "s", "wall-clock time of the solve"),
    "folder": ("", "", "", "the run's folder, beside this file"),
}
#: Extra dimension of each grid variable of a run in ``sweep.nc``.
_GRIDS = {"z": "z_index", "y": "y_index", "z_face": "z_face_index", "y_face": "y_face_index"}


def summary_units(name: str) -> tuple:
    return _SUMMARY_UNITS.get(name) or VARIABLES[name]


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _number(value):
    """A number of ``run.json`` as a CSV cell (empty: absent)."""
    if value is None or isinstance(value, str):
        return ""
    return f"{float(value):.10g}"


#: The reason of a run whose ``run.json`` still says ``running`` after its
#: sweep ended without a word from the executor.
UNFINISHED = "its process ended before the run wrote its end (run.json says running)"


def run_state(record: dict | None, lost: str | None = None) -> tuple[str, str]:
    """``(state, reason)`` of a run from its ``run.json`` record (``None``:
    absent) once its sweep or ensemble has ended; ``lost``: the executor's
    reason when the run's worker was lost for good, which wins."""
    if lost is not None:
        return "failed", lost
    if record is None:
        return "not run", ""
    state = str(record.get("state", ""))
    if state == "running":
        return "failed", UNFINISHED
    return state, (str(record.get("message", "")) if state in ("failed", "crashed") else "")


def summary_row(angle: float, folder: Path, lost: str | None = None) -> list[str]:
    """The ``summary.csv`` row of the run in ``folder`` (``lost``: see
    :func:`run_state`)."""
    record = _read_json(folder / "run.json")
    state, reason = run_state(record, lost)
    if record is None:
        return [repr(float(angle)), state, reason] + [""] * 7 + [folder.name]
    final = record.get("final") or {}
    stats = record.get("stats") or {}
    return [repr(float(angle)), state, reason, _number(record.get("t_reached")),
            _number(record.get("t_steady")), _number(final.get("Vs")), _number(final.get("Q")),
            _number(final.get("h")), _number(stats.get("n_steps")),
            _number(record.get("wall_time_s")), folder.name]


def write_sweep_outputs(out: Path, runs, command: list[str], lost: dict | None = None) -> None:
    """``summary.csv``, its ``units.csv`` and (when the runs wrote
    ``run.nc``) ``sweep.nc`` into ``out``, from ``runs``: ``(angle, folder)``
    of every angle of the sweep.  ``lost``: angle (degrees) -> the
    executor's reason, for the angles whose worker was lost for good."""
    lost = {float(a): why for a, why in (lost or {}).items()}
    runs = sorted(((float(a), Path(f)) for a, f in runs), key=lambda r: r[0])
    write_csv(out / "summary.csv", [list(SUMMARY_COLUMNS)]
              + [summary_row(a, f, lost.get(a)) for a, f in runs])
    units = [["file", "column", "model_units", "si_scale", "si_units", "long_name"]]
    for name in SUMMARY_COLUMNS:
        model, si, si_units, long_name = summary_units(name)
        units.append(["summary.csv", name, model, repr(float(si)) if si != "" else "",
                      si_units, long_name])
    write_csv(out / "units.csv", units)
    write_sweep_netcdf(out / "sweep.nc", runs, command, lost)


def write_sweep_netcdf(path: Path, runs, command: list[str], lost: dict | None = None) -> bool:
    """``sweep.nc`` (see the module docstring; ``lost`` as for
    :func:`write_sweep_outputs`); ``False`` (nothing written) when no run
    wrote a ``run.nc``."""
    import xarray as xr

    angles = np.array([a for a, _ in runs])
    loaded = []
    for _, folder in runs:
        nc = folder / "run.nc"
        if nc.is_file():
            with xr.open_dataset(nc, mask_and_scale=False) as ds:     # as stored
                loaded.append(ds.load())
        else:
            loaded.append(None)
    present = [ds for ds in loaded if ds is not None]
    if not present:
        return False
    times = np.unique(np.concatenate([ds["time"].values for ds in present]))
    size = {dim: max(ds.sizes.get(grid, 0) for ds in present) for grid, dim in _GRIDS.items()}
    nan = np.nan

    def blank(*shape):
        return np.full(shape, nan)

    series: dict = {}
    attrs: dict = {}
    grids = {g: blank(len(runs), size[d]) for g, d in _GRIDS.items()}
    for i, ds in enumerate(loaded):
        if ds is None:
            continue
        rows = np.searchsorted(times, ds["time"].values)
        for g in _GRIDS:
            if g in ds:
                grids[g][i, : ds.sizes[g]] = ds[g].values
                attrs.setdefault(g, dict(ds[g].attrs))
        for name, var in ds.data_vars.items():
            if "field_time" in var.dims:
                continue
            dims = var.dims
            if dims == ("time",):
                key = (name, ("angle", "time"))
                shape = (len(runs), times.size)
            elif len(dims) == 2 and dims[0] == "time" and dims[1] in _GRIDS:
                key = (name, ("angle", "time", _GRIDS[dims[1]]))
                shape = (len(runs), times.size, size[_GRIDS[dims[1]]])
            else:
                continue
            if name not in series:
                series[name] = (key[1], blank(*shape))
                attrs[name] = {k: v for k, v in var.attrs.items() if k != "_FillValue"}
            target = series[name][1]
            if len(shape) == 2:
                target[i, rows] = var.values
            else:
                target[i, rows, : var.shape[1]] = var.values
    records = [_read_json(folder / "run.json") or {} for _, folder in runs]

    def per_angle(key):
        return np.array([nan if r.get(key) is None or isinstance(r.get(key), str)
                         else float(r[key]) for r in records])

    data = {name: (dims, values, attrs[name]) for name, (dims, values) in series.items()}
    lost = lost or {}
    states = [run_state(r or None, lost.get(a))[0] for (a, _), r in zip(runs, records)]
    data["state"] = (("angle",), np.array(states, object),
                     {"long_name": "how the run ended"})
    time_attrs = {k: v for k, v in present[0]["time"].attrs.items() if k != "_FillValue"}
    scale = {k: v for k, v in time_attrs.items() if k in ("units", "scale_factor", "comment")}
    data["t_reached"] = (("angle",), per_angle("t_reached"),
                         {**scale, "long_name": "last output time reached"})
    data["t_steady"] = (("angle",), per_angle("t_steady"),
                        {**scale, "long_name": "time at which the steady state was "
                                               "detected (NaN: not reached)"})
    coords = {"angle": (("angle",), angles, {"units": "degree",
                                             "long_name": "inclination of the channel"}),
              "time": (("time",), times, time_attrs),
              "folder": (("angle",), np.array([f.name for _, f in runs], object),
                         {"long_name": "the run's folder, beside this file"})}
    for g, d in _GRIDS.items():     # the faces: variables (no series lies on them)
        grid_attrs = {k: v for k, v in attrs.get(g, cf_attrs(g.split("_")[0])).items()
                      if k != "_FillValue"}
        if g.endswith("_face"):
            grid_attrs.pop("positive", None)        # CF: on a vertical coordinate only
        (data if g.endswith("_face") else coords)[g] = (("angle", d), grids[g], grid_attrs)
    for g in ("z", "y"):            # CF cell bounds of each angle's cells, from its faces
        faces = grids[f"{g}_face"]
        cells = np.full((len(runs), size[_GRIDS[g]], 2), nan)
        cells[:, :, 0], cells[:, :, 1] = faces[:, :-1], faces[:, 1:]
        cells[np.isnan(cells).any(axis=-1)] = nan       # past an angle's last cell
        length = {k: v for k, v in coords[g][2].items() if k == "scale_factor"}
        data[f"{g}_bounds"] = (("angle", _GRIDS[g], "nv"), cells, length)
        coords[g][2]["bounds"] = f"{g}_bounds"
    version, commit = package_version(), git_commit()
    ds = xr.Dataset(data, coords=coords, attrs={
        "Conventions": CONVENTIONS,
        "title": "granular channel flow: a sweep over the inclination",
        "source": f"granular-mol {version}" + (f" (git {commit})" if commit else ""),
        "history": f"{_now()}: {' '.join(command)}", "references": REFERENCES,
        "command": " ".join(command),
        "date": _now(), "version": version, "git_commit": commit or "",
        "length_unit": "d (grain diameter, 0.53 mm)", "time_unit": "sqrt(d/g)",
        "velocity_unit": "sqrt(g d)"})
    # the labels as character arrays, which every CF reader takes (not all
    # take NetCDF-4 variable-length strings)
    chars = {name: {"dtype": "S1"} for name in ("state", "folder")}
    write_dataset(path, ds, encoding={**no_fill(ds), **chars})
    return True
