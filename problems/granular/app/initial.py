"""``run --initial RUN [--initial-time T]``: a run that starts from a state
another run stored (its field ``V(field_time, z, y)`` in ``run.nc``, kept with
``--fields``), so that a long run can be continued and a steady state reused,
at the same or another angle, depth or grid.

On the run's own grid the stored cell velocities are the start as they are.
On another grid (another depth, spacing, graded or uniform, half or full
channel, of the same width) they are remapped conservatively onto its cells
(:mod:`mol.remap`: a limited linear reconstruction in each direction,
integrated exactly over the new cells, so the flux through the cross-section
is kept and a linear field is reproduced), with the channel's boundaries
beyond the ends: the stress-free surface and the symmetry plane even, the
no-slip bed odd, the side wall carried linearly through.  Where the new pile
is deeper than the stored one, the cells below the stored bed start at rest;
where it is shallower, the stored flow below the new bed is left out (its
share is recorded).  ``run.json`` records the start under ``"initial"``
(:func:`initial_record`).  The run starts at the stored time T and keeps its
output times after T.  It starts from the cell velocities alone, so it takes
the ODE form on the 2-D grid, at one angle (no steps or ramp, whose times
would mean another history).  Lengths in d, times in sqrt(d/g), velocities
in sqrt(g d)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mol.grid import Grid2D
from mol.remap import remap

from ..errors import InputError
from ..model.observables import surface_value
from ..model.params import ChannelParams, channel_grid

#: The channel's ends for the remap: (surface, bed) in z, (centre, wall) in y.
Z_ENDS = ("even", "odd")
#: Faces that agree to this (in d) are the same face.
SAME_FACE = 1e-9


@dataclass
class Start:
    """A stored state on the run's grid: its time ``t0`` (sqrt(d/g)), the cell
    velocities ``V`` (flat, sqrt(g d)) and what ``run.json`` says of it."""

    t0: float
    V: np.ndarray
    record: dict = field(default_factory=dict)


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
    """``(T, u0)`` of ``config``'s ``--initial`` on ``params``' grid (``name(dest,
    flag)`` names an input as the user gave it); :class:`InputError` with the
    allowed forms when the file, the field, the time or the grid does not fit."""
    start = load_start(config, params, name)
    return start.t0, start.V


def initial_record(config, params: ChannelParams) -> dict:
    """``{"initial": ...}`` for ``run.json`` (``{}`` for a start from rest):
    the source, the time, whether the state was interpolated, from which grid,
    and the interpolation's measured effect."""
    if config.numerics.initial is None:
        return {}
    return {"initial": load_start(config, params, config.label).record}


def load_start(config, params: ChannelParams, name) -> Start:
    """The :class:`Start` of ``config``'s ``--initial`` on ``params``' grid."""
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
    t0, field_, stored, stored_obs = _read(path, n.initial_time, flag, name)
    if not (math.isfinite(t0) and t0 < config.output.t_end):
        raise InputError(f"{flag}: the stored time {t0:g} is not before "
                         f"{name('t_end', '--t-end')} {config.output.t_end:g}: allowed a t-end "
                         f"after it")
    if not np.all(np.isfinite(field_)):
        raise InputError(f"{flag} {str(path)!r}: the stored field at t = {t0:g} is not finite")
    grid = channel_grid(params)
    record = {"source": str(path.resolve()), "time": t0, "stored": stored_obs,
              "stored_grid": describe_grid(stored), "grid": describe_grid(grid)}
    if _same(stored, grid):
        record.update(interpolated=False)
        return Start(t0, field_.reshape(-1), record)
    source, values = _channel_source(stored, field_, params, path, flag, name)
    V = remap(source, values, grid, ends=(Z_ENDS, (_centre_end(source), "linear")))
    record.update(interpolated=True, method="conservative remap, limited linear in z then y",
                  effect=_effect(source, values, grid, V), depth=_depth_note(source, grid, values))
    return Start(t0, V.reshape(-1), record)


def _read(path: Path, wanted, flag, name):
    """``(T, V, stored grid, {"Vs", "Q"} at T)`` of the stored run ``path``."""
    import xarray as xr

    try:
        ds = xr.open_dataset(path, mask_and_scale=False)     # as stored: in d, sqrt(d/g)
    except (OSError, ValueError) as exc:
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise InputError(f"{flag} {str(path)!r} is not a readable NetCDF file ({reason}): "
                         f"allowed a run.nc that a run wrote") from None
    with ds:
        if "V" not in ds or "field_time" not in ds.coords:
            raise InputError(f"{flag} {str(path)!r} holds no stored field: allowed a run made "
                             f"with --fields (e.g. --fields all, or --fields T)")
        times = np.asarray(ds["field_time"].values, float)
        if not times.size:
            raise InputError(f"{flag} {str(path)!r} holds no stored field (its field_time is "
                             f"empty): allowed a run made with --fields (e.g. --fields all, or "
                             f"--fields T)")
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
        t0 = float(times[j])
        field_ = np.asarray(ds["V"].values[j], float)
        z, y = np.asarray(ds["z"].values, float), np.asarray(ds["y"].values, float)
        zf = np.asarray(ds["z_face"].values, float) if "z_face" in ds else _faces_of(z)
        yf = np.asarray(ds["y_face"].values, float) if "y_face" in ds else _faces_of(y)
        obs = {}
        if "time" in ds.coords:
            at = np.flatnonzero(np.isclose(np.asarray(ds["time"].values, float), t0, rtol=0,
                                           atol=1e-9))
            for k in ("Vs", "Q"):
                if k in ds and at.size:
                    obs[k] = float(ds[k].values[at[0]])
    if zf is None or yf is None or field_.shape != (zf.size - 1, yf.size - 1):
        raise InputError(f"{flag} {str(path)!r}: its cell faces are not stored and its cells "
                         f"are not uniform: allowed a run.nc that holds z_face and y_face")
    for axis, faces in (("z", zf), ("y", yf)):
        if not (np.all(np.isfinite(faces)) and np.all(np.diff(faces) > 0)):
            raise InputError(f"{flag} {str(path)!r}: its {axis}_face values are not finite and "
                             f"increasing: allowed a run.nc that a run wrote")
    return t0, field_, Grid2D.from_faces(yf, zf), obs


def _faces_of(c) -> np.ndarray | None:
    """The faces of uniform cells with centres ``c`` (``None`` if not uniform)."""
    if c.size < 2 or not np.allclose(np.diff(c), c[1] - c[0], rtol=1e-9, atol=0):
        return None
    h = c[1] - c[0]
    return np.concatenate([c - h / 2, [c[-1] + h / 2]])


def _same(a: Grid2D, b: Grid2D) -> bool:
    return ((a.ny, a.nz) == (b.ny, b.nz)
            and np.allclose(a.y_faces, b.y_faces, rtol=0, atol=SAME_FACE)
            and np.allclose(a.z_faces, b.z_faces, rtol=0, atol=SAME_FACE))


def _channel_source(stored: Grid2D, V, params: ChannelParams, path, flag, name):
    """The stored grid and field as a source for the run's grid: a half
    channel mirrored about y = 0 when the run has the full one; refuses
    another width, or a grid that is not the channel's."""
    yf, zf = stored.y_faces, stored.z_faces
    half = abs(yf[0]) <= SAME_FACE
    width = 2 * yf[-1]
    if abs(zf[0]) > SAME_FACE or not (half or abs(yf[0] + yf[-1]) <= SAME_FACE):
        raise InputError(f"{flag} {str(path)!r}: its grid (y from {yf[0]:g} to {yf[-1]:g} d, z "
                         f"from {zf[0]:g} d) is not a channel's: allowed a run.nc that a run "
                         f"wrote")
    if abs(width - params.width) > SAME_FACE * max(1.0, params.width):
        raise InputError(f"{flag} {str(path)!r}: its channel is {width:g} d wide, this run's "
                         f"{params.width:g} d: allowed a run of the stored width "
                         f"({name('width', '--width')} {width:g}); the depth and the grid may "
                         f"differ")
    if half and params.full_channel:
        yf = np.concatenate([-yf[::-1], yf[1:]])
        V = np.concatenate([V[:, ::-1], V], axis=1)
    return Grid2D.from_faces(yf, zf), V


def _centre_end(source: Grid2D) -> str:
    """The remap's end at the source's lowest y: the symmetry plane of a half
    channel (even), or the other side wall of a full one (linear)."""
    return "even" if abs(source.y_lo) <= SAME_FACE else "linear"


def wall_estimate(grid: Grid2D, V) -> dict:
    """``Vs`` and ``Q`` of the cell field ``V`` (shape ``(nz, ny)``) from its
    wall column carried linearly to the wall face y = y_hi (second order, the
    same rule on every grid, so that the change between two grids is the
    interpolation's): ``Vs`` extrapolated to z = 0, ``Q`` the midpoint
    integral over z (d sqrt(g d)); and ``flux``, the mean over y of the
    integral over z of ``V`` (the same unit)."""
    V = np.asarray(V, float).reshape(grid.nz, grid.ny)
    yc, zc = grid.y_centres, grid.z_centres
    w = V[:, -1]
    if grid.ny > 1:
        w = w + (V[:, -1] - V[:, -2]) * (grid.y_hi - yc[-1]) / (yc[-1] - yc[-2])
    flux = float(grid.z_widths @ V @ grid.y_widths) / (grid.y_hi - grid.y_lo)
    return {"Vs": surface_value(w, zc), "Q": float(w @ grid.z_widths), "flux": flux}


def _effect(source: Grid2D, values, grid: Grid2D, V) -> dict:
    """The stored and interpolated fields' :func:`wall_estimate` and their
    relative changes."""
    a, b = wall_estimate(source, values), wall_estimate(grid, V)
    out = {"stored": a, "interpolated": b}
    out["relative_change"] = {k: (b[k] - a[k]) / a[k] if a[k] else 0.0 for k in a}
    return out


def _depth_note(source: Grid2D, grid: Grid2D, values) -> dict:
    """What the change of depth did: the cells below a shallower stored pile
    start at rest; a deeper stored pile's flow below the new bed is left out."""
    hs, h = source.z_hi, grid.z_hi
    if abs(h - hs) <= SAME_FACE:
        return {"stored": hs, "run": h}
    if h > hs:
        return {"stored": hs, "run": h, "below_stored_bed": "at rest"}
    below = np.clip((source.z_faces[1:] - h) / source.z_widths, 0, 1)   # each row's share
    part = float((below * source.z_widths) @ np.asarray(values) @ source.y_widths)
    whole = float(source.z_widths @ np.asarray(values) @ source.y_widths)
    return {"stored": hs, "run": h, "flux_share_left_out": part / whole if whole else 0.0}


def describe_grid(g: Grid2D) -> dict:
    """The cells of ``g``: counts, extent (d) and sizes (d)."""
    hy, hz = g.y_widths, g.z_widths
    return {"ny": g.ny, "nz": g.nz, "depth": g.z_hi, "y": [g.y_lo, g.y_hi],
            "channel": "half" if abs(g.y_lo) <= SAME_FACE else "full", "uniform": g.uniform,
            "dy": [float(hy.min()), float(hy.max())], "dz": [float(hz.min()), float(hz.max())]}
