"""Output folders that never lose a user's files.

The rules every command follows (docs/cli.md "Outputs"):

* Nothing is deleted that the same invocation did not create, except that
  ``--overwrite`` replaces the files an earlier run of the command wrote
  there: those its record (``run.json``, ``sweep.json``, and the JSON of
  ``study``, ``budget``, ``reproduce`` and ``stress``) lists under
  ``"files"``.  A file of one of the command's
  names that no such record lists is the user's: the command is refused
  (exit 2, naming it) and nothing is touched.  Every other file stays.
* ``--out DIR`` must be a new or an empty folder, or, with ``--overwrite``,
  any folder except the current directory and its parents.  A file, a
  symbolic link, a path with a null byte, or a folder that cannot be
  written is refused (exit 2) before anything is built or solved.
* A command writes under an exclusive lock file (:data:`LOCK_NAME`, created
  with ``O_EXCL`` and holding the process id), removed when it ends; so a
  second run given the same folder is refused, naming the process that
  holds it.
* A default folder (``theta_28``, ``theta_28-2``, ...) is claimed with
  ``os.mkdir``, which fails if the name exists; then the next suffix is
  tried.  Two runs started together never share one.
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

from ..errors import InputError

#: The lock file of a folder a command is writing into.
LOCK_NAME = ".granular-flow.lock"

#: The solver libraries' messages (:mod:`.solver_log`), in every output folder.
LOG_NAME = "solver.log"
#: The record a run (``run.json``) and a sweep (``sweep.json``) write first
#: into their folder; its ``"files"`` lists the files the command writes
#: there, which are all that a later ``--overwrite`` may replace.
RUN_RECORD = "run.json"
SWEEP_RECORD = "sweep.json"
#: Every file a run can write into its folder (``--overwrite`` replaces
#: these and only these); the dot files are the temporary names of the
#: files replaced atomically.
FIGURES = ("summary", "Vs", "Q", "h", "wall_profiles")


def run_files(plot_format: str = "png") -> tuple:
    """The files a run writes, its figures in ``plot_format`` (``--overwrite``
    replaces these and only these: a figure in another format is not this
    run's and stays)."""
    return ("run.json", "scene.toml", "timeseries.csv", "profiles.csv", "profiles.npz",
            "run.nc", "units.csv", LOG_NAME, *(f"{name}.{plot_format}" for name in FIGURES),
            ".run.json.tmp", ".run.nc.tmp", ".units.csv.tmp", ".profiles.npz.tmp")


RUN_FILES = run_files("png")


def run_written(output) -> list:
    """The files a run with the output settings ``output`` (formats, plots,
    plot format) writes: what its ``run.json`` lists under ``"files"``."""
    files = [RUN_RECORD, "scene.toml", LOG_NAME]
    if "csv" in output.formats:
        files += ["timeseries.csv", "profiles.csv", "profiles.npz", "units.csv"]
        if output.plots:
            drawn = FIGURES if output.figures == "all" else FIGURES[:1]
            files += [f"{name}.{output.plot_format}" for name in drawn]
    if "netcdf" in output.formats:
        files.append("run.nc")
    return files


def sweep_written(output) -> list:
    """The files a sweep writes beside its runs' folders: what its
    ``sweep.json`` lists under ``"files"``."""
    files = [SWEEP_RECORD, "summary.csv", "units.csv", LOG_NAME]
    if "netcdf" in output.formats:
        files.append("sweep.nc")
    if output.plots:
        files += [f"sweep_{k}.{output.plot_format}" for k in ("Vs", "Q", "h")]
    return files
#: What a sweep writes beside its runs' folders.
def sweep_files(plot_format: str = "png") -> tuple:
    """What a sweep writes beside its runs' folders, its figures in ``plot_format``."""
    return (SWEEP_RECORD, "sweep.nc", "summary.csv", "units.csv", LOG_NAME,
            *(f"sweep_{k}.{plot_format}" for k in ("Vs", "Q", "h")),
            f".{SWEEP_RECORD}.tmp", ".sweep.nc.tmp", ".summary.csv.tmp", ".units.csv.tmp")


SWEEP_FILES = sweep_files("png")
#: Highest suffix tried for a default folder name (``theta_28-9999``).
MAX_SUFFIX = 9999


def folder_label(angle: float) -> str:
    """An angle (degrees) as it appears in a folder name: the shortest
    decimal that reads back as the same float, without a trailing ``.0``
    (28 -> ``28``, 28.0000001 -> ``28.0000001``), so that distinct angles
    never share a folder."""
    text = repr(float(angle))
    return text[:-2] if text.endswith(".0") else text


def check_text(text: str, flag: str) -> None:
    """A path as typed: not empty, no null byte."""
    if text == "":
        raise InputError(f"{flag} '' is empty: allowed a folder path (use . for the current "
                         f"directory)")
    if "\0" in text:
        raise InputError(f"{flag} {text!r} contains a null byte: allowed a path without one")


def resolve_text(text, flag: str) -> Path:
    """An output path as every writer is given it: checked (:func:`check_text`),
    a leading ``~`` or ``~user`` expanded here, once, and the whole absolute
    path in UTF-8.  A ``~`` left to each writer would not do: the NetCDF
    writer expands it and the others do not, so that one run would write
    into two folders.  A name that is not UTF-8 is refused because the
    NetCDF library cannot open it (only after the solve, with the CSV files
    already written)."""
    if isinstance(text, bytes) or not isinstance(text, (str, os.PathLike)):
        raise InputError(f"{flag} = {text!r} is invalid: allowed a folder path (a str or an "
                         f"os.PathLike)")
    text = os.fspath(text)
    if isinstance(text, bytes):
        raise InputError(f"{flag} = {text!r} is invalid: allowed a folder path as a str")
    check_text(text, flag)
    expanded = os.path.expanduser(text) if text.startswith("~") else text
    if expanded.startswith("~"):
        raise InputError(f"{flag} {text} names an unknown user's home folder: allowed an "
                         f"existing user (~ or ~name), or ./{text} for a folder named so")
    try:
        os.path.abspath(expanded).encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(f"{flag} {ascii(os.path.abspath(expanded))} is not valid UTF-8: "
                         f"allowed a path whose every name is UTF-8 text") from None
    return Path(expanded)


def path_type(flag: str):
    """argparse ``type=`` of an output path (:func:`resolve_text`; refused:
    an argparse error, exit 2, usage and message)."""
    import argparse

    def convert(text: str) -> Path:
        try:
            return resolve_text(text, flag)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    return convert


def _not_writable(path: Path) -> str:
    """Why ``path`` (a folder) cannot be written, in words."""
    try:
        if os.statvfs(path).f_flag & os.ST_RDONLY:
            return "it is on a read-only file system"
    except OSError:
        pass
    mode = os.stat(path).st_mode
    if not mode & (stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH):
        return f"permission denied (mode {stat.filemode(mode)})"
    return "writing is not permitted (permission denied, or an immutable folder)"


def check_target(path: Path, flag: str) -> None:
    """Refuse, without touching anything, an output folder that cannot be
    used: a null byte, a symbolic link, a file, a folder that cannot be
    written, or a missing folder whose nearest existing parent is not a
    writable folder.  Raises :class:`InputError` naming ``flag``, the path
    and the reason."""
    text = os.fspath(path)
    check_text(text, flag)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        st = None
    except OSError as exc:              # a parent is a file, a name too long, a loop ...
        raise InputError(f"{flag} {text} cannot be used: {exc.strerror}") from None
    if st is not None:
        if stat.S_ISLNK(st.st_mode):
            raise InputError(f"{flag} {text} is a symbolic link (to {os.readlink(path)}): "
                             f"allowed a real folder (give the target itself if it is meant)")
        if not stat.S_ISDIR(st.st_mode):
            raise InputError(f"{flag} {text} is a file, not a folder: allowed a new or an "
                             f"empty folder")
        if not os.access(path, os.W_OK | os.X_OK):
            raise InputError(f"{flag} {text} cannot be written: {_not_writable(path)}")
        return
    parent = Path(os.path.abspath(path)).parent
    while not os.path.lexists(parent):
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{flag} {text} cannot be created: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {text} cannot be created in {parent}: "
                         f"{_not_writable(parent)}")


def _holder(lock: Path) -> str:
    """Who holds a lock file, in words: its process id if that process still
    runs; otherwise the lock is stale (empty, unreadable, or naming a
    process that no longer runs), and the words say so and how to remove it.
    A stale lock is reported, never taken over: two runs that both found it
    stale could each remove the other's new lock."""
    remove = f"remove it (rm {_quoted(lock)}) if no run writes there"
    try:
        text = lock.read_text()
    except OSError as exc:
        return f"another run (lock file {lock}, unreadable: {exc.strerror})"
    try:
        pid = int(text.split()[0])
    except (ValueError, IndexError):
        what = "empty" if not text.strip() else "without a process id"
        return (f"a stale lock file: {lock} is {what} (left by a run that could not write "
                f"it); {remove}")
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return (f"a stale lock file: {lock} names process {pid}, which no longer runs "
                f"(killed?); {remove}")
    except PermissionError:
        pass
    return f"another run, process {pid} (lock file {lock})"


def _quoted(path: Path) -> str:
    import shlex

    return shlex.quote(os.fspath(path))


class OutputFolder:
    """An output folder held by this process while a command writes into it.

    :meth:`claim` creates the folder if it is missing (remembering what it
    created), takes the lock file, and checks that the folder holds nothing
    else unless ``overwrite``; :meth:`release` removes the lock file, and the
    folders it created if they are still empty.  ``names``: the files the
    command writes there (what ``--overwrite`` may replace)."""

    def __init__(self, path, *, flag: str = "--out", overwrite: bool = False,
                 names=RUN_FILES, made=(), record: str | None = None,
                 allowed_by: str = "--overwrite") -> None:
        self.path = Path(path)
        self.flag = flag
        self.overwrite = overwrite
        # the flag that lets the command replace its own files (said in refusals)
        self.allowed_by = allowed_by
        self.names = tuple(names)
        # the file whose "files" says which of ``names`` an earlier run wrote
        # (None: a command without one, whose known names are its own)
        self.record = record
        # the folders this claim created (``made``: already, by the caller),
        # removed again if they are still empty at the end
        self._made: list[Path] = [Path(d) for d in made]
        self._locked = False

    # ----------------------------------------------------------- claiming
    def claim(self) -> "OutputFolder":
        check_target(self.path, self.flag)
        if self.overwrite:
            here = Path.cwd().resolve()
            if self.path.exists() and here.is_relative_to(self.path.resolve()):
                raise InputError(f"{self.flag} {self.path} with {self.allowed_by}: the current "
                                 f"directory or one of its parents is never overwritten; "
                                 f"allowed a folder below it")
        if not self._made:
            self._create()
        self._lock()
        try:
            self._check_contents()
        except BaseException:
            self.release()
            raise
        return self

    def _create(self) -> None:
        missing, p = [], self.path
        while not os.path.lexists(p):
            missing.append(p)
            p = p.parent
        for d in reversed(missing):
            try:
                os.mkdir(d)
            except FileExistsError:         # made meanwhile by another run: the lock decides
                continue
            except OSError as exc:
                self.release()
                raise InputError(f"{self.flag} {self.path} cannot be created: {exc.strerror} "
                                 f"({d})") from None
            self._made.append(d)

    def _lock(self) -> None:
        lock = self.path / LOCK_NAME
        try:
            fd = os.open(lock, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            self.release()
            holder = _holder(lock)
            if holder.startswith("a stale"):
                raise InputError(f"{self.flag} {self.path} holds {holder}") from None
            raise InputError(f"{self.flag} {self.path} is in use by {holder}: allowed "
                             f"a folder no other run is writing into") from None
        except OSError as exc:
            self.release()
            raise InputError(f"{self.flag} {self.path} cannot be written: {exc.strerror}") \
                from None
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(f"{os.getpid()}\n")
        except OSError as exc:
            # a lock without its process id would refuse every later run:
            # it is this claim's own file, so it goes
            try:
                os.unlink(lock)
            except OSError:
                pass
            self.release()
            raise InputError(f"{self.flag} {self.path} cannot be written: {exc.strerror} "
                             f"({lock})") from None
        self._locked = True

    def _check_contents(self) -> None:
        others = sorted(e for e in os.listdir(self.path) if e != LOCK_NAME)
        if others and not self.overwrite:
            shown = ", ".join(others[:3]) + (", ..." if len(others) > 3 else "")
            raise InputError(
                f"{self.flag} {self.path} exists and is not empty ({len(others)} "
                f"entr{'y' if len(others) == 1 else 'ies'}: {shown}): allowed a new or an "
                f"empty folder; --overwrite replaces only the files a run writes there and "
                f"keeps every other file")
        for name in self.names:
            p = self.path / name
            if p.is_dir() and not p.is_symlink():
                raise InputError(f"{self.flag} {self.path}: {p} is a folder where the command "
                                 f"writes a file: allowed a folder without it")
        if self.overwrite and self.record is not None:
            owned = self.owned()
            foreign = [n for n in self.names if os.path.lexists(self.path / n)
                       and (n not in owned or (self.path / n).is_symlink())]
            if foreign:
                why = (f"{self.record} there does not list it" if owned
                       else f"no {self.record} written by granular-flow lists it")
                raise InputError(
                    f"{self.flag} {self.path} with {self.allowed_by}: {self.path / foreign[0]} is "
                    f"not a file that granular-flow wrote ({why}), and {self.allowed_by} "
                    f"replaces only "
                    f"those: allowed a folder without it (move it away first)"
                    + (f"; also {', '.join(foreign[1:])}" if foreign[1:] else ""))

    def owned(self) -> set:
        """The files of :attr:`names` that the folder's record (written by an
        earlier run of the command) lists as written by it, with their
        temporary names; empty without such a record.  Without a record
        kind (:attr:`record` ``None``): every known name."""
        if self.record is None:
            return set(self.names)
        try:
            data = json.loads((self.path / self.record).read_text())
        except (OSError, ValueError):
            return set()
        files = data.get("files") if isinstance(data, dict) else None
        if not isinstance(files, list) or not isinstance(data.get("command"), list):
            return set()
        listed = {f for f in files if isinstance(f, str) and "/" not in f}
        if self.record not in listed:
            return set()
        return (listed | {f".{f}.tmp" for f in listed}) & set(self.names)

    # ------------------------------------------------------------ writing
    def clear_known(self) -> list[str]:
        """With ``overwrite``: remove the command's own files from an earlier
        run (the known names only), so that none of them mixes with this
        run's.  Returns the names removed."""
        removed = []
        if not self.overwrite:
            return removed
        owned = self.owned()        # read before anything goes: the record is one of them
        for name in self.names:
            if name not in owned:
                continue
            p = self.path / name
            if p.is_symlink() or p.is_file():
                p.unlink()
                removed.append(name)
        return removed

    @contextmanager
    def staged(self):
        """A fresh private folder inside this one to write the output set
        into; when the block ends normally its files are moved into place
        (each by one rename), else it is removed with what it holds (all of
        it written by this invocation)."""
        tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=self.path))
        try:
            yield tmp
        except OSError as exc:
            named = _named(exc, tmp, self.path)
            shutil.rmtree(tmp, ignore_errors=True)
            raise named from None
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self._publish(tmp)

    def _publish(self, tmp: Path) -> None:
        names = sorted(os.listdir(tmp))
        taken = [n for n in names if os.path.lexists(self.path / n)]
        if taken and not self.overwrite:
            raise InputError(f"{self.flag} {self.path}: {', '.join(taken)} appeared there while "
                             f"the command ran and is kept; the new outputs are in {tmp}")
        # an earlier run's files (its record lists them) that this one does not
        # write again go, so that the folder holds one run's outputs
        earlier = self.owned() if self.overwrite and self.record is not None else set()
        for n in names:
            os.replace(tmp / n, self.path / n)
        tmp.rmdir()
        for n in sorted(earlier - set(names) - {LOG_NAME}):
            p = self.path / n
            if p.is_file() and not p.is_symlink():
                p.unlink()

    # ------------------------------------------------------------- ending
    def release(self) -> None:
        """Remove the lock file, and the folders :meth:`claim` created if
        nothing was written into them."""
        if self._locked:
            try:
                (self.path / LOCK_NAME).unlink()
            except FileNotFoundError:
                pass
            self._locked = False
        for d in reversed(self._made):
            try:
                d.rmdir()               # only ever removes an empty folder
            except OSError:
                break
        self._made = []

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, *exc) -> bool:
        self.release()
        return False


def _named(exc: OSError, tmp: Path, folder: Path) -> OSError:
    """A write failure in the staging folder ``tmp`` named after the file of
    ``folder`` it was for: the file the error names, else the one written
    last (a full disk fails a write, which names no file)."""
    from ..atomic import write_failure

    name = None
    if exc.filename is not None and Path(os.path.abspath(exc.filename)).parent == tmp:
        name = Path(exc.filename).name
    elif exc.filename is None:
        try:
            entries = [e for e in os.scandir(tmp) if e.is_file()]
            name = max(entries, key=lambda e: e.stat().st_mtime_ns).name if entries else None
        except OSError:
            pass
    return exc if name is None else write_failure(exc, folder / name)


def record_of(command: list, names, **extra) -> dict:
    """What a command's record file says so that a later ``--overwrite`` may
    replace its files: the command and the files it writes (``names``; see
    :meth:`OutputFolder.owned`)."""
    return {"command": list(command), "files": [n for n in names if not n.endswith(".tmp")],
            **extra}


def claim_new(base, *, flag: str = "--out", names=RUN_FILES,
              record: str | None = None) -> OutputFolder:
    """Claim a new default folder: ``base``, else ``base-2``, ``base-3``, ...,
    each tried with ``os.mkdir`` (which fails if the name exists, so two
    runs started together never get the same one)."""
    base = Path(base)
    check_target(base.parent if str(base.parent) else Path("."), flag)
    for j in range(1, MAX_SUFFIX + 1):
        path = base if j == 1 else Path(f"{base}-{j}")
        try:
            os.mkdir(path)
        except FileExistsError:
            continue
        except OSError as exc:
            raise InputError(f"the output folder {path} cannot be created: {exc.strerror}; "
                             f"give {flag} DIR") from None
        return OutputFolder(path, flag=flag, names=names, made=[path], record=record).claim()
    raise InputError(f"{base}, {base}-2 ... {base}-{MAX_SUFFIX} all exist: give {flag} DIR")


def claim_out(out, *, overwrite: bool, default, names=RUN_FILES,
              flag: str = "--out", record: str | None = None) -> OutputFolder:
    """The folder a command writes into: ``out`` as given (see
    :meth:`OutputFolder.claim`), or without it a new default folder
    (:func:`claim_new`)."""
    if out is None:
        if overwrite:
            raise InputError(f"--overwrite goes with {flag} DIR: allowed only with a folder "
                             f"given (a default folder is always new)")
        return claim_new(default, flag=flag, names=names, record=record)
    return OutputFolder(out, flag=flag, overwrite=overwrite, names=names,
                        record=record).claim()
