"""The outputs of one run, written as the run goes.

:class:`RunWriter` is an observer of the solve.  It writes ``run.json`` with
``"state": "running"`` before the first step, appends a row to
``timeseries.csv`` (and ``profiles.csv``) at every output time and flushes it
(``units.csv`` beside them gives every column's units), and at the end,
however the run ended (finished, failed, interrupted, or a crash), writes
``profiles.npz``, ``run.nc`` (NetCDF-4 through xarray) and the final
``run.json`` from what it has.  So an interrupted run keeps every output
time it reached, and ``run.json`` says where it stopped; a process killed
outright keeps the CSV rows and a ``run.json`` that still says ``running``.

Units (dimensionless, as in :mod:`problems.granular.model.params`): lengths in d,
times in sqrt(d/g), velocities in sqrt(g d), flow rate in d sqrt(g d).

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
which stay as ``z_face`` and ``y_face``); no coordinate has a fill value.
``field_time`` (the times at which the field ``V`` was kept) is a subset of
``time``: the same values.  ``references`` cites the paper the model comes
from (:data:`REFERENCES`).
"""
from __future__ import annotations

import csv
import json
import math
import os
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..model.params import (GRAIN_DIAMETER_M as D_M, GRAVITY_M_S2, TIME_UNIT_S,
                            VELOCITY_UNIT_M_S)
from ..atomic import (replace_atomically, write_dataset, write_failure,
                      write_text_atomically)
from .config import FORMATS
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


def units_rows(columns: dict) -> list[list[str]]:
    """Rows of ``units.csv``: ``file, column, model_units, si_scale,
    si_units, long_name`` for each ``{file: [column, ...]}`` (a column
    named as in :data:`VARIABLES`, ``t`` the time)."""
    rows = [["file", "column", "model_units", "si_scale", "si_units", "long_name"]]
    for file, names in columns.items():
        for name in names:
            units, si, si_units, long_name = VARIABLES[name]
            rows.append([file, name, units, repr(float(si)), si_units, long_name])
    return rows


def _fmt(x) -> str:
    return f"{float(x):.10g}"


class RunWriter:
    """Streams one run's outputs into ``out`` (an observer of
    :func:`mol.solve`; see the module docstring).

    Parameters
    ----------
    out : Path or None
        Output folder; created if missing (``None``: the writer keeps the
        outputs in memory and writes nothing, as on the ranks other than 0
        of a run under mpiexec).  Nothing in it is removed: the
        caller claims it (:mod:`problems.granular.app.output_folder`), so that it
        is new or empty, or holds only an earlier run's files that
        ``--overwrite`` replaces.
    system : the channel system (its grid and ``observable_names``).
    header : dict
        What ``run.json`` says from the start (command, scene, backend, ...).
    fields : "none", "all" or a sequence of times
        When to keep the full field ``V(y, z)`` (memory grows only with these).
    formats : sequence from :data:`~problems.granular.app.config.FORMATS`
    """

    def __init__(self, out: Path, system, header: dict, fields="none",
                 formats=FORMATS) -> None:
        self.out = None if out is None else Path(out)     # None: keep, write nothing
        self.system = system
        self.names = tuple(system.observable_names)
        self.header = dict(header)
        self.formats = tuple(formats)
        self.field_times = None if isinstance(fields, str) else np.asarray(fields, float)
        self.keep_all_fields = fields == "all"
        self.t: list[float] = []
        self.rows: dict[str, list] = {k: [] for k in self.names}
        self.field_t: list[float] = []
        self.fields: list[np.ndarray] = []
        self.interrupted = False
        self.extra_series: dict = {}        # name -> values at the output times (END_SERIES)
        #: The output time at which the writer asked the solve to stop
        #: (``None``: it never did).
        self.stopped_at: float | None = None
        self._files: list = []
        self._series = self._profiles = None
        #: The end files written so far (names in the folder), as :meth:`close` goes.
        self.end_written: list[str] = []
        #: Files the caller writes after the final ``run.json`` (the figures):
        #: listed in it as written, until :meth:`write_record` says otherwise.
        self.pending: tuple = ()

    # ------------------------------------------------------------ streaming
    def open(self) -> "RunWriter":
        """``run.json`` ("running"), ``scene.toml`` (the header's
        ``scene_toml``), the CSV files' headers and ``units.csv``.  A file
        that cannot be written is an :class:`OSError` naming it; ``run.json``
        then says ``failed`` and why, if it was written."""
        if self.out is None:
            return self
        self.out.mkdir(parents=True, exist_ok=True)
        self._write_json({**self.header, "state": "running", "started": _now()})
        try:
            if "scene_toml" in self.header:
                write_text_atomically(self.out / "scene.toml", self.header["scene_toml"])
            if "csv" in self.formats:
                columns = {"timeseries.csv": ["t"] + [k for k in SCALARS if k in self.names]}
                self._series = self._csv("timeseries.csv", columns["timeseries.csv"])
                if any(k in self.names for k in PROFILES):
                    columns["profiles.csv"] = ["t", "z"] + [k for k in PROFILES
                                                            if k in self.names]
                    self._profiles = self._csv("profiles.csv", columns["profiles.csv"])
                write_csv(self.out / "units.csv", units_rows(columns))
        except OSError as exc:
            self.fail(exc, {"state": "failed", "success": False, "t_reached": 0.0,
                            "message": f"the run could not start: {disk_words(exc)}"})
            raise
        return self

    def _csv(self, name: str, header: list[str]):
        path = self.out / name
        fh = open(path, "w", newline="")
        self._files.append(fh)
        stream = _Stream(fh, path)
        stream.rows([header])
        return stream, None

    def wants_state(self, t: float) -> bool:
        """Whether the whole field at output time ``t`` is kept (a solve over
        several ranks gathers it to rank 0 only then)."""
        return bool(self.keep_all_fields or (self.field_times is not None and np.any(
            np.isclose(self.field_times, t, rtol=0, atol=1e-9))))

    def on_output(self, t: float, u: np.ndarray, obs: dict) -> bool:
        """Record and write one output time; ``True`` (stop) once interrupted."""
        if self.t and t <= self.t[-1]:          # a restart repeats its first output
            return self.interrupted
        self.t.append(float(t))
        for k in self.names:
            self.rows[k].append(np.array(obs[k], dtype=float))
        if self._series is not None:
            self._series[0].rows([[_fmt(t)] + [_fmt(obs[k]) for k in SCALARS
                                               if k in self.names]])
        if self._profiles is not None:
            cols = [obs[k] for k in PROFILES if k in self.names]
            z = self.system.grid.z_centres
            # one row per depth, as _fmt formats (one printf per row: the
            # rows of every output time are most of a run's CSV cost)
            block = np.column_stack([np.full(z.size, float(t)), z,
                                     *(np.asarray(c, dtype=float) for c in cols)])
            line = ",".join(["%.10g"] * block.shape[1]) + "\r\n"
            self._profiles[0].text("".join(line % tuple(r) for r in block.tolist()))
        if self.wants_state(t) and u.size == self.system.grid.n:
            g = self.system.grid
            self.field_t.append(float(t))
            self.fields.append(np.array(u[: g.n]).reshape(g.nz, g.ny))
        if self.interrupted and self.stopped_at is None:
            self.stopped_at = float(t)
        return self.interrupted

    # --------------------------------------------------------------- ending
    def close(self, record: dict) -> None:
        """Write the end-of-run files and the final ``run.json`` (``record`` is
        merged into the header; it must hold ``state``).  A run ended before
        its first output writes ``run.json`` alone.  A file that cannot be
        written leaves ``run.json`` saying ``failed`` and why, and is raised
        (an :class:`OSError` naming it)."""
        self._close_csv()
        if self.out is None:
            return
        final, arrays = self._final(record)
        g = self.system.grid
        try:
            if self.t and "csv" in self.formats and any(k in self.names
                                                        for k in PROFILES + ("z_front",)):
                kept = {k: arrays[k] for k in PROFILES + ("z_front",) if k in arrays}
                write_npz(self.out / "profiles.npz", t=np.array(self.t), z=g.z_centres,
                          y=g.y_centres, z_faces=g.z_faces, y_faces=g.y_faces, **kept)
                self.end_written.append("profiles.npz")
            if self.t and "netcdf" in self.formats:
                write_netcdf(self.out / "run.nc", np.array(self.t), arrays, g,
                             np.array(self.field_t), self.fields, final)
                self.end_written.append("run.nc")
            self._write_json(self._final(record)[0])    # listing the end files now there
        except OSError as exc:
            # run.json tells what happened, if there is room left for it (the
            # failed file's temporary is gone by now, which frees its space)
            self.fail(exc, {**record, "state": "failed", "success": False,
                            "message": f"{disk_words(exc)}; {record.get('message', '')}"
                                       .rstrip("; ")})
            raise

    def _close_csv(self) -> None:
        for fh in self._files:
            try:
                fh.close()
            except OSError:         # a full disk: every whole row was flushed already
                pass
        self._files = []

    def fail(self, exc: OSError, record: dict) -> None:
        """A file could not be written (``exc``): the CSV files are closed and
        ``run.json`` says so (``record``: its state, ``failed``, and message),
        listing the files that exist; nothing further is drawn."""
        self.pending = ()
        self.write_record(record)

    def _final(self, record: dict) -> tuple[dict, dict]:
        """The final ``run.json`` record (``record`` merged into the header,
        with what was reached) and the arrays of the output times."""
        final = {**self.header, **record, "finished": _now(), "outputs_written": len(self.t)}
        if isinstance(self.header.get("files"), list) and self.out is not None:
            # what is there (and the figures about to be drawn), so that the
            # record never lists a file a failure or a signal left unwritten
            final["files"] = [f for f in self.header["files"] if f == "run.json"
                              or f in self.pending or os.path.lexists(self.out / f)]
        arrays = {k: np.array(v) for k, v in self.rows.items()}
        if self.t:      # the scalars at the last output time (the steady state if it stopped there)
            final["final"] = {"t": self.t[-1], **{k: float(arrays[k][-1]) for k in SCALARS
                                                 if k in arrays}}
        arrays.update({k: np.asarray(v, float) for k, v in self.extra_series.items()
                       if len(v) == len(self.t)})
        return final, arrays

    def write_record(self, record: dict) -> None:
        """The final ``run.json`` alone (``record`` merged into the header, as
        :meth:`close` writes it), over what it said before: for a run whose
        end files were cut short."""
        self._close_csv()
        self.pending = ()
        if self.out is not None:
            self._write_last_word(self._final(record)[0])

    def _write_last_word(self, final: dict) -> None:
        """The final ``run.json`` on a disk that may be full: whole if there is
        room for a second copy, else the essentials written over this run's
        own ``run.json`` in place (truncating it frees the blocks the short
        record needs), so that it never goes on saying ``running``."""
        try:
            self._write_json(final)
            return
        except OSError:
            pass
        essentials = {k: final[k] for k in ("command", "state", "success", "message",
                                            "started", "finished", "t_reached",
                                            "outputs_written", "files") if k in final}
        try:
            with open(self.out / "run.json", "w") as fh:
                fh.write(json.dumps(_jsonable(essentials), indent=2, default=str) + "\n")
        except OSError:
            pass

    def _write_json(self, record: dict) -> None:
        write_text_atomically(self.out / "run.json", json.dumps(
            _jsonable(record), indent=2, allow_nan=False, default=str) + "\n")


def disk_words(exc: OSError) -> str:
    """A write failure in words: the cause and the file (the message of
    :func:`~problems.granular.atomic.write_failure` names the file already)."""
    why = exc.strerror or str(exc)
    return why if exc.filename is None else f"{why} ({exc.filename})"


class _Stream:
    """A CSV file written row by row, each batch flushed.  When the disk is
    full part way, the file is cut back to its last whole row, and the
    error names the file."""

    def __init__(self, fh, path: Path) -> None:
        self.fh, self.path = fh, Path(path)
        self.writer = csv.writer(fh)
        self.size = 0           # bytes of whole rows on the disk

    def rows(self, rows) -> None:
        self._write(lambda: self.writer.writerows(rows))

    def text(self, text: str) -> None:
        """Whole rows already in CSV form (the csv module's ``\\r\\n`` ends)."""
        self._write(lambda: self.fh.write(text))

    def _write(self, write) -> None:
        try:
            write()
            self.fh.flush()
        except OSError as exc:
            try:
                os.truncate(self.path, self.size)
            except OSError:
                pass
            raise write_failure(exc, self.path) from None
        self.size = os.fstat(self.fh.fileno()).st_size

    def close(self) -> None:
        self.fh.close()


def write_netcdf(path: Path, t, arrays: dict, grid, field_t, fields, record: dict) -> None:
    """``run.nc`` (CF-1.10; see the module docstring): the time series,
    profiles and fields with their units, and the scene and provenance as
    global attributes (:func:`dataset`)."""
    ds = dataset(t, arrays, grid, field_t, fields, record)
    write_dataset(path, ds, encoding=no_fill(ds))


def write_npz(path: Path, **arrays) -> None:
    """``profiles.npz``, whole or not at all; a failure names the file."""
    def write(tmp: Path) -> None:
        try:
            with open(tmp, "wb") as fh:        # a file object: numpy adds no suffix
                np.savez_compressed(fh, **arrays)
        except OSError as exc:
            raise write_failure(exc, path) from None
    replace_atomically(path, write)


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


def dataset(t, arrays: dict, grid, field_t, fields, record: dict):
    """The :class:`xarray.Dataset` that ``run.nc`` holds, as stored:
    ``arrays`` (name -> values at the output times ``t``, sqrt(d/g)) on
    ``grid``, the fields ``V(y, z)`` at ``field_t``, and ``record`` (what
    ``run.json`` says) as global attributes.  The values are the model's
    (dimensionless); each variable's ``scale_factor`` takes them to its SI
    ``units`` (:func:`xarray.decode_cf` applies it, as reading ``run.nc``
    does)."""
    import xarray as xr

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
    return xr.Dataset(data, coords=coords, attrs=attrs)


def write_csv(path: Path, rows) -> None:
    """A small CSV file, whole or not at all."""
    import io

    text = io.StringIO(newline="")
    csv.writer(text).writerows(rows)
    write_text_atomically(path, text.getvalue())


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
