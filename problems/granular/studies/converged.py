"""The converged solution of the channel PDE and errors against it: how it
is computed, and its computation where the package's table
(:mod:`problems.granular.app.converged_table`, whose names this module
also gives) has no entry.

Two independent estimates of Vs(t), Q(t) and h(t), from two grid families
that refine differently, are combined:

* the *reference family*, graded, finer than the default grid at the surface,
  the wall and in the bed: cells of ``0.25 / r`` d through a flowing layer of
  ``1.5 z_c + 2`` d, ``0.05 / r`` d at the surface and at the wall, ``0.5 / r``
  d toward the symmetry plane, ``1 / r`` d in the bed, growth ``1.1^(1/r)``,
  for r = 2, 3, 4.  Per output time the order p is solved from the three
  values and the estimate is the extrapolation with that p, with a margin of
  a quarter of its correction to the finest grid.  Where the three values are
  not monotone (or p is outside [0.5, 3]) the finest value is taken, with the
  spread of the three as its margin.
* the *check grid*: the default grid refined by :data:`CHECK_FACTOR` (cells
  of 0.045 d through the flowing layer, finer there than the reference
  family's finest, 0.0625 d).  Its sequence under refinement (x1.4, x2, x2.8,
  x4) is not monotone, so it is not extrapolated: at 28 deg x2.8 and x4
  differ by 2e-5 in Q and 4e-5 in Vs, relative.

The converged value is the mean of the two, carried to the regularisation's
limit (delta, eps -> 0): the scene is run on its default grid at delta = eps and
at a tenth of them (IDA rtol 1e-8); the change is linear in delta (measured:
the differences of 1e-6 -> 1e-7 and 1e-7 -> 1e-8 differ by a factor 10.0-10.2),
so the limit is the tenth's value plus a ninth of the change, and the
correction relative to the scene's value is 10/9 of the relative change.  At
28 deg it is -1.4e-4 in Q(1) and -1.9e-5 in Vs(1), below 1e-5 from t = 20 on
(creep of the static bed adds to Q).  The uncertainty is the larger of half
the two estimates' difference and the reference family's margin, plus a
quarter of the regularisation correction.  The grid runs are integrated by
IDA at rtol 1e-6 (time error below 1e-6 relative: the r = 2 grid at rtol 1e-8
differs by 1e-7).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from ..app.converged_table import (ANGLES, ERROR_FROM, KEYS, PACKAGE_DIR, TIMES,  # noqa: F401
                                   Converged, _default_scene, from_table, pde_errors, stored)
from ..atomic import write_text_atomically
from ..model.params import ChannelParams


#: The three refinement factors of the reference family.
FACTORS = (2.0, 3.0, 4.0)
FAMILY = ("spacing 0.25/r, surface 0.05/r, wall 0.05/r, centre 0.5/r, bed 1/r d, "
          "growth 1.1^(1/r), layer 1.5 z_c + 2 d")
INTEGRATOR = {"method": "ida", "rtol": 1e-6, "atol": 1e-10}
#: The check grid: the default grid refined by this factor.
CHECK_FACTOR = 2.8
#: The regularisation runs: delta and eps divided by this, on the default grid.
REGULARISATION_FACTOR = 10.0
REGULARISATION_INTEGRATOR = {"method": "ida", "rtol": 1e-8, "atol": 1e-13}
METHOD = ("the mean of two estimates (Richardson extrapolation over three grids of a graded "
          "reference family, and the default grid refined by 2.8), carried to delta, eps -> 0 "
          "by the linear change from delta = eps to a tenth of them; uncertainty the larger of "
          "half their difference and the extrapolation's margin, plus a quarter of the "
          "regularisation correction")


def family(angle_deg: float, r: float, base: ChannelParams | None = None) -> ChannelParams:
    """The reference grid ``r`` times finer than its base (module docstring);
    every other parameter is ``base``'s (the default scene at ``angle_deg``)."""
    base = base if base is not None else ChannelParams(angle_deg)
    return base.with_(ny=None, nz=None, spacing=0.25 / r, surface_spacing=0.05 / r,
                      wall_spacing=0.05 / r, centre_spacing=0.5 / r, bed_spacing=1.0 / r,
                      growth=1.1 ** (1 / r), layer=1.5 * base.flowing_depth_estimate + 2.0)


def extrapolate(r, v) -> tuple[float, float, float]:
    """``(value, order, uncertainty)`` from values ``v`` on grids ``r``
    (three, increasing): ``v = X + C r^-p``."""
    (r1, r2, r3), (v1, v2, v3) = r, v
    if v2 == v3:
        return v3, math.nan, abs(v2 - v1)

    def mismatch(p):
        return (v1 - v2) / (v2 - v3) - (r1 ** -p - r2 ** -p) / (r2 ** -p - r3 ** -p)

    try:
        p = brentq(mismatch, 0.3, 6.0)
    except ValueError:                       # not monotone: no order fits
        p = math.nan
    if math.isnan(p) or not 0.5 <= p <= 3.0:
        # no usable order: the finest value, within the spread of the three
        return v3, math.nan, max(abs(v3 - v2), abs(v3 - v1))
    c = (v2 - v3) / (r2 ** -p - r3 ** -p)
    x = v3 - c * r3 ** -p
    # a margin beyond the extrapolation: a quarter of its correction to the
    # finest grid (two triples at 28 deg, (1.5, 2, 3) and (2, 3, 4), differ
    # by about that much)
    return x, p, 0.25 * abs(x - v3)


def extrapolate_series(factors, runs: dict, key: str, times) -> tuple[list, list, list]:
    """Per output time: extrapolated value, order (nan where none) and uncertainty."""
    values, orders, unc = [], [], []
    for j, t in enumerate(times):
        v = [runs[r][key][j] for r in factors]
        x, p, u = extrapolate(factors, v) if t > 0 else (0.0, math.nan, 0.0)
        values.append(x), orders.append(p), unc.append(u)
    return values, orders, unc


def regularisation_correction(scene: dict, tenth: dict, key: str) -> list:
    """Relative correction of ``key`` from the scene's delta, eps to their
    limit 0, from runs at delta and at delta / 10 (module docstring)."""
    f = REGULARISATION_FACTOR
    return [0.0 if a == 0 else (b / a - 1) * f / (f - 1)
            for a, b in zip(scene[key], tenth[key])]


def combine(factors, runs: dict, check: dict, key: str, times,
            regularisation: tuple | None = None) -> dict:
    """The two estimates of ``key`` at ``times`` combined and carried to the
    regularisation's limit (module docstring; ``regularisation``: the runs
    at delta and at delta / 10): ``{"": value, "_uncertainty": ..,
    "_reference": .., "_reference_order": .., "_check": ..,
    "_regularisation": ..}``, lists over the times (order None where none
    fits; the regularisation correction relative)."""
    ref, order, margin = extrapolate_series(factors, runs, key, times)
    other = [float(v) for v in check[key]]
    corr = (regularisation_correction(*regularisation, key) if regularisation is not None
            else [0.0] * len(other))
    mean = [0.5 * (a + b) for a, b in zip(ref, other)]
    value = [m * (1 + c) for m, c in zip(mean, corr)]
    unc = [max(0.5 * abs(a - b), m) + 0.25 * abs(c * v)
           for a, b, m, c, v in zip(ref, other, margin, corr, mean)]
    return {"": value, "_uncertainty": unc, "_reference": ref,
            "_reference_order": [None if math.isnan(p) else p for p in order],
            "_check": other, "_regularisation": corr}


def run_family_grid(params: ChannelParams, times, integrator: dict | None = None) -> dict:
    """One grid of the reference family, the check grid or a regularisation
    run, integrated with ``integrator`` (default :data:`INTEGRATOR`); raises if
    the integration fails."""
    import mol

    from .channel import GranularChannel

    system = GranularChannel(params)
    system.select_observables(list(KEYS))
    start = time.perf_counter()
    sol = mol.solve(system, list(times), **(integrator or INTEGRATOR))
    if not sol.success:
        raise RuntimeError(f"the reference grid {system.grid.ny}x{system.grid.nz} at "
                           f"{params.angle_deg:g} deg failed: {sol.message}")
    return {"n": system.n, "cells": [system.grid.ny, system.grid.nz],
            "seconds": time.perf_counter() - start, "t": [float(t) for t in times],
            **{k: [float(v) for v in sol[k]] for k in KEYS}}


#: The fields of ChannelParams that are the model (not the grid).
_MODEL = ("width", "depth", "mu_s", "mu_2", "I0", "phi", "mu_w", "delta", "eps", "full_channel")


def converged(params: ChannelParams, times, cache: Path | None = None,
              progress=None) -> Converged:
    """The converged solution of ``params``' scene at ``times``: from the
    package's table where it has the scene (default scene at one of
    :data:`ANGLES`, times among :data:`TIMES`), otherwise computed on the
    reference family (three runs: about 3 minutes at 28 deg on 2 cores) and
    kept in ``cache`` (a folder; nothing in it is ever removed)."""
    times = np.asarray(times, float)
    if _default_scene(params):
        hit = from_table(params.angle_deg, times)
        if hit is not None:
            return hit
    if cache is None:
        raise LookupError(f"no stored converged solution for this scene at {params.angle_deg:g} "
                          "deg and these times, and no cache to compute it into")
    base = params.with_(ny=None, nz=None)
    runs = {}
    scene = ChannelParams(params.angle_deg).with_(**{f: getattr(base, f) for f in _MODEL})
    tenth = scene.with_(delta=scene.delta / REGULARISATION_FACTOR,
                        eps=scene.eps / REGULARISATION_FACTOR)
    grids = {**{r: family(params.angle_deg, r, base) for r in FACTORS},
             "check": scene.refined(CHECK_FACTOR), "delta": scene, "delta/10": tenth}
    for r, grid in grids.items():
        integrator = REGULARISATION_INTEGRATOR if r in ("delta", "delta/10") else INTEGRATOR
        key = _cache_key(grid, times, integrator)
        path = Path(cache) / f"converged_{key}.json"
        if path.exists():
            runs[r] = json.loads(path.read_text())
            continue
        if progress:
            progress(f"converged solution: {r if isinstance(r, str) else f'reference grid r = {r:g}'} "
                     f"at {params.angle_deg:g} deg")
        runs[r] = run_family_grid(grid, times, integrator)
        path.parent.mkdir(parents=True, exist_ok=True)
        # the process id in the name: two processes may fill the same cache
        write_text_atomically(path, json.dumps(runs[r]),
                              path.with_name(f"{path.name}.{_pid()}.partial"))
    values, unc = {}, {}
    for k in KEYS:
        c = combine(FACTORS, runs, runs["check"], k, times,
                    regularisation=(runs["delta"], runs["delta/10"]))
        values[k], unc[k] = np.asarray(c[""]), np.asarray(c["_uncertainty"])
    return Converged(angle_deg=params.angle_deg, times=times, values=values, uncertainty=unc,
                     source=f"computed on the reference family and the check grid (cache {cache})")


def _pid() -> int:
    import os

    return os.getpid()


def _cache_key(params: ChannelParams, times, integrator: dict | None = None) -> str:
    import hashlib

    text = json.dumps({"scene": params.describe(), "times": [float(t) for t in times],
                       "integrator": integrator or INTEGRATOR}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:20]
