"""``run --initial RUN [--initial-time T]``: a run that starts from a state
another run stored (its field ``V(field_time, z, y)`` in ``run.nc``, kept with
``--fields``), so that a long run can be continued and a steady state reused,
at the same or another angle.

The stored grid must be the run's own (the same cells and depth); the run
starts at the stored time T and keeps its output times after T.  It starts
from the cell velocities alone, so it takes the ODE form on the 2-D grid, at
one angle (no steps or ramp, whose times would mean another history)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.params import ChannelParams, channel_grid


def check_outside(config, out, name, out_flag: str = "--out") -> None:
    """Refuse an ``--initial`` that lies inside the folder the run writes
    into: the run would replace the very file it starts from."""
    if config.numerics.initial is None or out is None:
        return
    source = Path(config.numerics.initial).resolve()
    folder = Path(out).resolve()
    if source == folder or folder in source.parents:
        raise InputError(f"{name('initial', '--initial')} {str(config.numerics.initial)!r} is "
                         f"inside {out_flag} {str(out)!r}: the run would replace the file it "
                         f"starts from; allowed a start from another folder")


def load_initial(config, params: ChannelParams, name) -> tuple[float, np.ndarray]:
    """``(T, u0)`` of ``config``'s ``--initial`` (``name(dest, flag)`` names an
    input as the user gave it); :class:`InputError` with the allowed forms
    when the file, the field, the time or the grid does not fit."""
    n, inc = config.numerics, config.inclination
    flag = name("initial", "--initial")
    if n.solve_form != "ode":
        raise InputError(f"{flag} starts from the cell velocities: allowed with the ODE form "
                         f"(got {name('form', '--form')} {n.solve_form})")
    if inc.steps or inc.ramp:
        raise InputError(f"{flag}: allowed at one angle, without "
                         f"{name('angle_step', '--angle-step')} or "
                         f"{name('angle_ramp', '--angle-ramp')}")
    if params.mu_w == 0 and n.reduce:
        raise InputError(f"{flag}: a run without wall friction is the 1-D column; allowed "
                         f"with {name('reduce', '--no-reduce')} (the 2-D grid)")
    path = Path(n.initial)
    if path.is_dir():
        path = path / "run.nc"
    if not path.is_file():
        what = "no such file" if not Path(n.initial).exists() else "not a run folder or a file"
        raise InputError(f"{flag} {str(n.initial)!r}: {what}: allowed a run folder that holds "
                         f"run.nc, or a run.nc")
    import xarray as xr

    try:
        ds = xr.open_dataset(path)
    except (OSError, ValueError) as exc:
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise InputError(f"{flag} {str(path)!r} is not a readable NetCDF file ({reason}): "
                         f"allowed a run.nc that a run wrote") from None
    with ds:
        if "V" not in ds or "field_time" not in ds.coords:
            raise InputError(f"{flag} {str(path)!r} holds no stored field: allowed a run made "
                             f"with --fields (e.g. --fields all, or --fields T)")
        times = np.asarray(ds["field_time"].values, float)
        wanted = n.initial_time
        if wanted is None:
            j = times.size - 1
        else:
            hit = np.flatnonzero(np.isclose(times, wanted, rtol=0, atol=1e-9))
            if not hit.size:
                shown = (", ".join(f"{t:g}" for t in times) if times.size <= 12 else
                         ", ".join(f"{t:g}" for t in times[:5]) + f", ... ({times.size} in all), "
                         + ", ".join(f"{t:g}" for t in times[-3:]))
                raise InputError(f"{name('initial_time', '--initial-time')} = {wanted!r}: "
                                 f"allowed one of the stored field times {shown}")
            j = int(hit[0])
        field = np.asarray(ds["V"].values[j], float)
        z, y = np.asarray(ds["z"].values, float), np.asarray(ds["y"].values, float)
    grid = channel_grid(params)
    if (field.shape != (grid.nz, grid.ny) or not np.allclose(z, grid.z_centres, atol=1e-9)
            or not np.allclose(y, grid.y_centres, atol=1e-9)):
        raise InputError(f"{flag} {str(path)!r}: its grid ({field.shape[1]}x{field.shape[0]} "
                         f"cells, depth {_depth(z):g} d, half width {_depth(y):g} d) is not "
                         f"this run's ({grid.ny}x{grid.nz}, depth {params.H:g} d, half width "
                         f"{params.width / 2:g} d): allowed a run on the same grid "
                         f"({name('grid', '--grid')} and the graded sizes, "
                         f"{name('depth', '--depth')}, {name('width', '--width')})")
    t0 = float(times[j])
    if not (math.isfinite(t0) and t0 < config.output.t_end):
        raise InputError(f"{flag}: the stored time {t0:g} is not before "
                         f"{name('t_end', '--t-end')} {config.output.t_end:g}: allowed a t-end "
                         f"after it")
    if not np.all(np.isfinite(field)):
        raise InputError(f"{flag} {str(path)!r}: the stored field at t = {t0:g} is not finite")
    return t0, field.reshape(-1)


def _depth(z) -> float:
    return float(z[-1] + (z[-1] - z[-2]) / 2) if len(z) > 1 else float("nan")
