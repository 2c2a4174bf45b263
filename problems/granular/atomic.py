"""Files written whole or not at all: into a temporary name beside the
target, then one rename, so that a reader (or a run stopped half way) sees
the old file or the complete new one, never a part."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable


def replace_atomically(path: Path, write: Callable[[Path], None], tmp: Path | None = None) -> None:
    """``write(tmp)`` then rename ``tmp`` onto ``path`` (``tmp`` default:
    ``.<name>.tmp`` in the same folder, so the rename stays on one file
    system)."""
    # absolute: a writer that resolves a relative path its own way (xarray
    # expands "~") still gets the one folder meant
    path = Path(os.path.abspath(path))
    tmp = path.with_name(f".{path.name}.tmp") if tmp is None else Path(os.path.abspath(tmp))
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException as exc:
        # the temporary is this call's own; a failed write leaves no trace
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.filename != os.fspath(path):
            # named after the file meant, not its temporary (or nothing)
            raise write_failure(exc, path) from None
        raise


def write_text_atomically(path: Path, text: str, tmp: Path | None = None) -> None:
    replace_atomically(path, lambda p: p.write_text(text), tmp)


#: Below this much free space a failed write is put down to a full disk.
NEARLY_FULL_BYTES = 1 << 20


def write_failure(exc: BaseException, path: Path) -> OSError:
    """``exc``, raised while ``path`` was written, as an :class:`OSError`
    naming the file and the cause.  The NetCDF library reports a full disk
    as "NetCDF: HDF error", without an errno: the free space, looked at
    while the partial file still holds its blocks, tells that case apart."""
    import errno

    path = os.path.abspath(path)
    if isinstance(exc, OSError) and exc.errno is not None:
        code, why = exc.errno, exc.strerror or str(exc)
    else:
        code, why = errno.EIO, f"{type(exc).__name__}: {exc}"
        try:
            st = os.statvfs(os.path.dirname(path))
            if st.f_bavail * st.f_frsize < NEARLY_FULL_BYTES:
                code, why = errno.ENOSPC, f"{os.strerror(errno.ENOSPC)} ({exc})"
        except OSError:
            pass
    return OSError(code, f"{os.path.basename(path)} could not be written: {why}", path)


def write_dataset(path: Path, ds, **kwargs) -> None:
    """An :class:`xarray.Dataset` as the NetCDF-4 file ``path``, whole or not
    at all (:func:`replace_atomically`); a failure is an :class:`OSError`
    naming the file and the cause (:func:`write_failure`)."""
    def write(tmp: Path) -> None:
        try:
            ds.to_netcdf(tmp, engine="netcdf4", format="NETCDF4", **kwargs)
        except (OSError, RuntimeError) as exc:
            raise write_failure(exc, path) from None
    replace_atomically(path, write)
