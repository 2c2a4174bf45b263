"""The size of a run, computed from its parameters before anything is built.

The number of unknowns follows from the grid: ``ny x nz`` cells (``2 ny``
across a full channel, ``nz`` for the 1-D column without wall friction), and
``nz`` grows with the depth, whose automatic value ``max(2 z_c + 10, 20)`` d
grows without bound as ``tan theta -> inf`` or ``mu_w -> 0`` (``z_c = W (tan
theta - mu_s) / mu_w``).  Everything here is computed in floating point, so a
depth of 1e308 d gives an infinite count instead of an OverflowError.

The memory estimate is an upper estimate of the linear solver's share: the
LU factors of the iteration matrix in the natural ordering (y fastest) fill
at most the band of half-width ``b`` (the cells across), ``n (2 b + 1)``
entries of 8 bytes plus as many for indices; the band and its LU of
SUNDIALS' direct band solver below its ``band_max_unknowns`` (6,000),
with the copy of the band CVODE keeps, ``8 n (5 b + 3 b + 3)`` bytes
(:func:`mol.backends.sundials.direct_band_bytes`); and some
40 vectors of length ``n`` (state, history, Jacobian values).  Measured for
comparison (docs/performance.md "Scaling"): 641 MB peak for IDA at 128k unknowns, of
which about 200 MB is the interpreter and libraries.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from mol.backends import sundials

from ..errors import InputError
from ..model.params import GRID_SIZES, ChannelParams, flowing_depth_estimate, flowing_layer_depth

#: Share of the physical memory a run may plan to use by default.
MEMORY_SHARE = 0.5
#: Up to this many unknowns CVODE and IDA use the direct band solver: the
#: libraries' default, one number in mol.
BAND_MAX_UNKNOWNS = sundials.BAND_MAX_UNKNOWNS
#: Vectors of length n besides the LU factors.
VECTORS = 40
#: Unknowns a run may have by default, per process (times the MPI ranks).
#: The largest serial grid measured (docs/performance.md "Scaling") has
#: 128k unknowns: 641 MB and about a second per Newton iteration; the cost
#: grows faster than n, so at 300k a run to t_end = 200 already takes hours,
#: and above it a run that fits in memory can still run for days.  The
#: default grid (3,040), ``--refine 2`` and the study grids up to ``x8``
#: (195k) stay below.
DEFAULT_MAX_UNKNOWNS = 300_000


def default_max_unknowns() -> int:
    """The default limit on unknowns: :data:`DEFAULT_MAX_UNKNOWNS` for each
    MPI rank the run was launched on."""
    from .ranks import mpi_launch
    return DEFAULT_MAX_UNKNOWNS * max(1, mpi_launch()[1])


@dataclass(frozen=True)
class Size:
    """Unknowns ``n`` (a float: it may be ``inf``), cells across and over
    the depth, the depth H in d, and the estimated bytes."""

    n: float
    cells_y: float
    cells_z: float
    depth: float
    bytes: float


def physical_memory() -> float:
    """Bytes of physical memory (``inf`` if the system does not say)."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def depth_of(params: ChannelParams, angles) -> float:
    """Depth in d as the run will use it: the given one, or the automatic
    one of the steepest angle, in floating point (``inf`` if it overflows)."""
    if params.depth is not None:
        return float(params.depth)
    deepest = 20.0
    for a in angles:
        zc = flowing_depth_estimate(a, params.width, params.mu_s, params.mu_w)
        if math.isfinite(zc):
            deepest = max(deepest, 2.0 * zc + 10.0)
    return deepest


def size_of(params: ChannelParams, angles=(), *, form: str = "ode", reduce: bool = True,
            scale: float = 1.0) -> Size:
    """The size of the system of ``params`` at every angle of ``angles``
    (the run's schedule; the deepest counts).  ``scale``: the factor on the
    unknowns of the largest grid the command builds (4 for a reference
    refined by 2 both ways)."""
    angles = list(angles) or [params.angle_deg]
    depth = depth_of(params, angles)
    cz = float(params.nz) if params.nz is not None else max(3.0, _graded_cells_z(params, angles, depth))
    cy = float(params.ny) if params.ny is not None else max(2.0, _graded_cells_y(params))
    across = 2.0 * cy if params.full_channel else cy
    if reduce and params.mu_w == 0:
        n, band = cz, 1.0
    else:
        n, band = across * cz + (2.0 * cz if form == "dae" else 0.0), across
    n *= scale
    lu = 16.0 * n * (2.0 * band + 1.0)
    direct_band = 8.0 * n * (8.0 * band + 3.0) if n <= BAND_MAX_UNKNOWNS else 0.0
    return Size(n, cy, cz, depth, lu + direct_band + 8.0 * VECTORS * n)


def _ramp(fine: float, coarse: float, growth: float) -> float:
    """Cells of a geometric ramp from ``fine`` to ``coarse`` (an upper bound)."""
    if growth <= 1 or coarse <= fine:
        return 0.0
    return math.log(coarse / fine) / math.log(growth) + 1.0


def _graded_cells_z(params: ChannelParams, angles, depth: float) -> float:
    """Cells over the depth of the graded grid, in floating point (``inf``
    when it overflows), without building it: the flowing layer at
    ``spacing``, the bed at ``bed_spacing`` and the ramps between."""
    zc = max(flowing_depth_estimate(a, params.width, params.mu_s, params.mu_w) for a in angles)
    layer = flowing_layer_depth(zc, depth)
    fine, size, bed = (min(params.surface_spacing, params.spacing), params.spacing,
                       max(params.bed_spacing, params.spacing))
    with np.errstate(over="ignore", divide="ignore"):
        if params.growth <= 1:                          # every cell at the fine size
            return depth / fine
        ramps = _ramp(fine, size, params.growth) + _ramp(size, bed, params.growth)
        return min(depth / fine, layer / size + max(0.0, depth - layer) / bed + ramps)


def _graded_cells_y(params: ChannelParams) -> float:
    """Cells across the half channel of the graded grid (see above)."""
    coarse, fine = params.centre_spacing, min(params.wall_spacing, params.centre_spacing)
    if params.growth <= 1:
        return 0.5 * params.width / fine
    return min(0.5 * params.width / fine,
               0.5 * params.width / coarse + _ramp(fine, coarse, params.growth))


def _bytes(b: float) -> str:
    if not math.isfinite(b):
        return "an unbounded amount"
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b / 1e3:.3g} kB"


def _cause(params: ChannelParams, angles, size: Size, labels) -> str:
    """What made the system this large, in the user's terms."""
    if params.nz is not None or params.ny is not None:
        return f"{labels('grid', '--grid')} {size.cells_y:.6g}x{size.cells_z:.6g}"
    changed = [k for k in GRID_SIZES if getattr(params, k) != getattr(ChannelParams, k)]
    if changed:
        sizes = ", ".join(f"{labels(k, '--' + k.replace('_', '-'))} {getattr(params, k):.6g}"
                          for k in changed)
        return (f"the graded grid's sizes ({sizes}): {size.cells_y:.3g} x {size.cells_z:.3g} "
                f"cells")
    if params.depth is not None:
        return (f"{labels('depth', '--depth')} {params.depth:.6g} d ({size.cells_z:.3g} cells "
                f"of at most {max(params.bed_spacing, params.spacing):g} d)")
    steepest = max(angles, key=lambda a: flowing_depth_estimate(a, params.width, params.mu_s,
                                                                  params.mu_w))
    zc = flowing_depth_estimate(steepest, params.width, params.mu_s, params.mu_w)
    return (f"the automatic depth H = max(2 z_c + 10, 20) = {size.depth:.3g} d, with z_c = "
            f"W (tan theta - mu_s) / mu_w = {zc:.3g} d at theta = {steepest:.6g} deg, W = "
            f"{params.width:.6g} d, mu_w = {params.mu_w:.6g} ({labels('angle', '--angle')}, "
            f"{labels('width', '--width')}, {labels('mu_w', '--mu-w')} or "
            f"{labels('depth', '--depth')} set it)")


def check_size(params: ChannelParams, angles=(), *, form: str = "ode", reduce: bool = True,
               scale: float = 1.0, max_unknowns: int | None = None,
               labels=lambda dest, flag: flag) -> Size:
    """Refuse a run too large to build (an :class:`InputError` giving the
    size, the memory estimate and the cause).  Without ``max_unknowns`` the
    limits are :func:`default_max_unknowns` and :data:`MEMORY_SHARE` of the
    physical memory; with it, that many unknowns.  ``labels(dest, flag)``
    names an input as the user gave it (a flag or a scene key)."""
    angles = list(angles) or [params.angle_deg]
    size = size_of(params, angles, form=form, reduce=reduce, scale=scale)
    memory = physical_memory()
    if max_unknowns is not None:
        too_large = not size.n <= max_unknowns
        limit = f"the limit --max-unknowns {max_unknowns}"
        allowed = f"at most {max_unknowns:,} unknowns: a smaller grid or depth"
    elif not size.n <= (default := default_max_unknowns()):
        too_large = True
        limit = (f"the default limit of {default:,} unknowns ({DEFAULT_MAX_UNKNOWNS:,} per "
                 f"process); --max-unknowns N raises the limit to N unknowns")
        allowed = f"at most {default:,} unknowns: a smaller grid or depth, or --max-unknowns"
    else:
        too_large = not size.bytes <= MEMORY_SHARE * memory
        limit = (f"{MEMORY_SHARE:.0%} of the physical memory ({_bytes(memory)}); "
                 f"--max-unknowns N raises the limit to N unknowns")
        allowed = "a smaller grid or depth"
    if too_large:
        what = "" if scale == 1 else f" (the refined reference grid: {scale:g} times the scene's)"
        raise InputError(
            f"the system would have {size.n:.3g} unknowns{what} and its linear solver would "
            f"need about {_bytes(size.bytes)}, above {limit}. Cause: "
            f"{_cause(params, angles, size, labels)}; allowed: {allowed}")
    return size
