"""``granular-flow`` on a disk that fills up while one named file is written
(run in a subprocess by the fault-injection tests).

``FAULT_FILE`` names the file (its temporary ``.NAME.tmp`` counts as it;
``*SUFFIX``: any file whose name ends with SUFFIX);
the ``FAULT_OPEN``-th time it is opened for writing (default 1), its
``FAULT_WRITE``-th write (default 1) raises ``OSError(ENOSPC)`` after half of
its bytes went to the disk, as a full disk does.  ``run.nc`` and ``sweep.nc``,
which the NetCDF library writes itself, fail after a partial file as that
library fails on a full disk ("NetCDF: HDF error"): ``run.nc`` in
``netCDF4.Dataset``, ``sweep.nc`` in ``xarray.Dataset.to_netcdf``."""
import builtins
import errno
import io
import os
import signal
import sys

NAME = os.environ.get("FAULT_FILE", "")
AT_OPEN = int(os.environ.get("FAULT_OPEN", "1"))
AT_WRITE = int(os.environ.get("FAULT_WRITE", "1"))
_opened = [0]


def _is_target(path) -> bool:
    try:
        base = os.path.basename(os.fspath(path))
    except TypeError:
        return False
    if NAME.startswith("*"):            # "*.tmp.json": every name that ends so
        return base.endswith(NAME[1:])
    return base in (NAME, f".{NAME}.tmp")


class _FillingFile:
    """A file whose ``AT_WRITE``-th write finds the disk full."""

    def __init__(self, fh) -> None:
        self._fh = fh
        self._writes = 0

    def write(self, data):
        self._writes += 1
        if self._writes >= AT_WRITE:
            self._fh.write(data[: len(data) // 2])
            self._fh.flush()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return self._fh.write(data)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._fh.close()
        return False

    def __iter__(self):
        return iter(self._fh)

    def __getattr__(self, name):
        return getattr(self._fh, name)


_real_open = builtins.open


def _open(file, mode="r", *args, **kwargs):
    fh = _real_open(file, mode, *args, **kwargs)
    if any(c in mode for c in "wax+") and _is_target(file):
        _opened[0] += 1
        if _opened[0] == AT_OPEN:
            return _FillingFile(fh)
    return fh


if NAME:
    builtins.open = io.open = _open
    if NAME.endswith(".nc"):
        import xarray as xr

        from problems.granular import atomic

        real_to_netcdf = xr.Dataset.to_netcdf

        def _to_netcdf(self, path=None, *args, **kwargs):
            if path is not None and _is_target(path):
                with _real_open(path, "wb") as fh:
                    fh.write(b"\x89HDF partial")
                raise RuntimeError("NetCDF: HDF error")
            return real_to_netcdf(self, path, *args, **kwargs)

        xr.Dataset.to_netcdf = _to_netcdf
        atomic.NEARLY_FULL_BYTES = 1 << 62      # the library's error is read as a full disk
    if NAME == "run.nc":        # xarray itself needs netCDF4.Dataset to stay the class
        import netCDF4

        real_nc_dataset = netCDF4.Dataset

        def _nc_dataset(filename, mode="r", *args, **kwargs):
            if mode != "r" and _is_target(filename):
                with _real_open(filename, "wb") as fh:
                    fh.write(b"\x89HDF partial")
                raise RuntimeError("NetCDF: HDF error")
            return real_nc_dataset(filename, mode, *args, **kwargs)

        netCDF4.Dataset = _nc_dataset

if __name__ == "__main__":
    from problems.granular.app import figure_process

    if sys.argv[1:] == ["--figure-process"]:    # the run's figure process: the same disk
        for _s in figure_process._LEFT_TO_THE_RUN:
            signal.signal(_s, signal.SIG_IGN)
        sys.exit(figure_process.main())
    figure_process.COMMAND = [sys.executable, __file__, "--figure-process"]
    from problems.granular.entry import entry

    sys.exit(entry(sys.argv[1:]))
