"""The outputs of one run, written as the run goes.

:class:`RunWriter` is an observer of the solve.  It writes ``run.json`` with
``"state": "running"`` before the first step, appends a row to
``timeseries.csv`` (and ``profiles.csv``) at every output time and flushes it
(``units.csv`` beside them gives every column's units), and at the end,
however the run ended (finished, failed, interrupted, or a crash), writes
``profiles.npz``, ``run.nc`` (NetCDF-4) and the final
``run.json`` from what it has.  So an interrupted run keeps every output
time it reached, and ``run.json`` says where it stopped; a process killed
outright keeps the CSV rows and a ``run.json`` that still says ``running``.

Units (dimensionless, as in :mod:`problems.granular.model.params`): lengths in d,
times in sqrt(d/g), velocities in sqrt(g d), flow rate in d sqrt(g d).

``run.nc`` follows the CF conventions (CF-1.10): see :mod:`.run_cf`, which
writes it with the NetCDF library directly.
"""
from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from ..atomic import replace_atomically, write_failure, write_text_atomically
from .config import FORMATS
# the CF description of the variables and run.nc itself (re-exported: the
# sweep's outputs, the figures and the API take them from here)
from .run_cf import (AXES, CF_UNITS, CONVENTIONS, END_SERIES, PROFILES,  # noqa: F401
                     REFERENCES, SCALARS, VARIABLES, _jsonable, _now, bounds, cf_attrs,
                     dataset, grain_and_gravity, no_fill, unit_scale, write_netcdf)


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
        self._depth_rows: list[str] | None = None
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
            cols = [np.asarray(obs[k], dtype=float) for k in PROFILES if k in self.names]
            if self._depth_rows is None:
                # each row's depth part, formatted once: only the profiles
                # change from one output to the next
                fields = ",".join(["%.10g"] * len(cols))
                self._depth_rows = [f",{_fmt(z)},{fields}\r\n"
                                    for z in self.system.grid.z_centres]
            # one row per depth, as _fmt formats, in ONE printf for the
            # whole block (these rows are most of a run's CSV cost; one
            # format per row took 2.3 times as long)
            stamp = _fmt(t)
            block = "".join([stamp + row for row in self._depth_rows])
            self._profiles[0].text(block % tuple(np.column_stack(cols).ravel().tolist()))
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


def write_npz(path: Path, **arrays) -> None:
    """``profiles.npz``, whole or not at all; a failure names the file."""
    def write(tmp: Path) -> None:
        try:
            with open(tmp, "wb") as fh:        # a file object: numpy adds no suffix
                np.savez_compressed(fh, **arrays)
        except OSError as exc:
            raise write_failure(exc, path) from None
    replace_atomically(path, write)


def write_csv(path: Path, rows) -> None:
    """A small CSV file, whole or not at all."""
    import io

    text = io.StringIO(newline="")
    csv.writer(text).writerows(rows)
    write_text_atomically(path, text.getvalue())
