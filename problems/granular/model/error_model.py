"""The measured error model of the default grid family, and the a-posteriori
error estimate of a run.

**The model** (``data/error_model.json``, made by ``scripts/error_model.py``):
at each of the paper's angles and each refinement R in :data:`FACTORS` of the
default grid, Vs(t) and Q(t) by IDA at rtol :data:`SPACE_RTOL` and at each
rtol of :data:`RTOLS`.  Against the converged solution (:mod:`.converged`)
they give, per observable, the grid's *space* error (the tight run) and the
*time* error of each rtol (against the tight run on the same grid), each the
largest relative error over the output times from t = 1.

**The choice** (``--target-error E``): the predicted total error of (R, rtol)
at an angle is, per observable, space + time + the converged solution's own
uncertainty (so that the prediction bounds the true error, not only the
error against an estimate); between two tabulated angles the larger of their
predictions counts.  The cheapest R (fewest cells), then the loosest rtol,
whose prediction is at most E in Vs and in Q is chosen.

**The estimate** (``--error-estimate``): the run is repeated on its grid
coarsened by 2 (every cell size doubled) and at ten times its rtol.  Per
output time, the space error is Richardson's ``|f_h - f_2h| / (2^p - 1)``
with the scheme's formal order p = 2 (verified on the manufactured solution),
and the time error the difference from the looser run (an upper estimate);
the total estimate is their sum.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import converged as pde

#: Refinements of the default grid in the model.
FACTORS = (0.5, 0.7, 1.0, 1.4, 2.0)
#: rtol of the runs that measure the space error, and the ladder of the time error.
SPACE_RTOL = 1e-7
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6)
#: atol of a run = ATOL_PER_RTOL * rtol (the product's default ratio), at
#: most ATOL_MAX (the bound the command line allows, below the creep scale).
ATOL_PER_RTOL = 1e-4
ATOL_MAX = 1e-8


def atol_of(rtol: float) -> float:
    return min(ATOL_PER_RTOL * rtol, ATOL_MAX)
KEYS = ("Vs", "Q")
#: Formal order of the discretisation, used by the Richardson estimate.
FORMAL_ORDER = 2.0
#: The estimate's coarse grid: every cell size times this.
COARSENING = 2.0
#: The estimate's looser run: rtol times this.
LOOSENING = 10.0


@dataclass(frozen=True)
class Choice:
    """What ``--target-error`` chose: the refinement of the default grid,
    IDA's tolerances and the predicted total error per observable."""

    target: float
    refine: float
    rtol: float
    atol: float
    predicted: dict
    angles: tuple          # the tabulated angles the prediction came from

    def describe(self) -> dict:
        return {"target_error": self.target, "refine": self.refine, "rtol": self.rtol,
                "atol": self.atol, "predicted_error": self.predicted,
                "from_angles": list(self.angles),
                "model": "space + time + the converged solution's uncertainty, measured on "
                         "the default grid family (problems/granular/data/error_model.json)"}


@lru_cache(maxsize=4)
def table(path=None) -> dict:
    """Per angle (str, ``%g``): ``{"space": {R: {key: e}}, "time": {(R, rtol):
    {key: e}}, "uncertainty": {key: u}, "cells": {R: n}, "seconds": {(R,
    rtol): s}}``, errors against the converged solution from t = 1.  ``path``:
    another model file than the package's."""
    if path is None:
        text = (pde.PACKAGE_DIR / "data" / "error_model.json").read_text()
    else:
        text = open(path).read()
    data = json.loads(text)
    times = np.asarray(data["t"], float)
    out = {}
    by = {}
    for run in data["runs"]:
        by[(run["angle"], run["refine"], run["rtol"])] = run
    for angle in sorted({r["angle"] for r in data["runs"]}):
        ref = pde.from_table(angle, times)
        if ref is None:
            continue
        entry = {"space": {}, "time": {}, "cells": {}, "seconds": {},
                 "uncertainty": {k: ref.relative_uncertainty(k) for k in KEYS}}
        for factor in data["factors"]:
            tight = by.get((angle, factor, data["space_rtol"]))
            if tight is None or not tight["success"]:
                continue
            entry["space"][factor] = pde.pde_errors(tight, ref)
            entry["cells"][factor] = tight["n"]
            for rtol in data["rtols"]:
                run = by.get((angle, factor, rtol))
                if run is not None and run["success"]:
                    entry["time"][(factor, rtol)] = _relative(run, tight, times)
                    entry["seconds"][(factor, rtol)] = run["seconds"]
        out[f"{angle:g}"] = entry
    return out


def _relative(run: dict, reference: dict, times) -> dict:
    sel = np.asarray(times) >= pde.ERROR_FROM
    return {k: float(np.max(np.abs(np.asarray(run[k])[sel] / np.asarray(reference[k])[sel] - 1)))
            for k in KEYS}


def angle_range(path=None) -> tuple[float, float]:
    angles = [float(a) for a in table(path)]
    return min(angles), max(angles)


def _neighbours(angle: float, path=None) -> list[str]:
    """The tabulated angles whose predictions bound ``angle``'s."""
    angles = sorted(float(a) for a in table(path))
    if not angles[0] - 1e-9 <= angle <= angles[-1] + 1e-9:
        raise ValueError(f"the error model is measured from {angles[0]:g} to {angles[-1]:g} deg")
    below = max(a for a in angles if a <= angle + 1e-9)
    above = min(a for a in angles if a >= angle - 1e-9)
    return list(dict.fromkeys(f"{a:g}" for a in (below, above)))


def predicted(angle: float, factor: float, rtol: float, path=None) -> dict | None:
    """The predicted total error per observable of the default grid refined
    by ``factor`` at ``rtol`` (None where the model has no such run)."""
    worst = {k: 0.0 for k in KEYS}
    for a in _neighbours(angle, path):
        entry = table(path)[a]
        if factor not in entry["space"] or (factor, rtol) not in entry["time"]:
            return None
        for k in KEYS:
            e = (entry["space"][factor][k] + entry["time"][(factor, rtol)][k]
                 + entry["uncertainty"][k])
            worst[k] = max(worst[k], e)
    return worst


def smallest_predicted(angle: float, path=None) -> float:
    """The smallest total error (worse of Vs and Q) the model can promise at ``angle``."""
    best = math.inf
    for factor in FACTORS:
        for rtol in RTOLS:
            p = predicted(angle, factor, rtol, path)
            if p is not None:
                best = min(best, max(p.values()))
    return best


def choose(angle: float, target: float, path=None) -> Choice:
    """The cheapest (refinement, rtol) whose predicted total error is at most
    ``target`` in Vs and Q at ``angle``; ValueError saying the allowed range
    when none is."""
    neighbours = _neighbours(angle, path)
    for factor in FACTORS:                      # fewest cells first
        for rtol in RTOLS:                      # loosest first
            p = predicted(angle, factor, rtol, path)
            if p is not None and max(p.values()) <= target:
                return Choice(target=target, refine=factor, rtol=rtol,
                              atol=atol_of(rtol), predicted=p,
                              angles=tuple(float(a) for a in neighbours))
    raise ValueError(f"no grid of the error model reaches {target:g} at {angle:g} deg: "
                     f"allowed a target >= {smallest_predicted(angle, path):.3g} there")


# ------------------------------------------------------------- the estimate
def estimate(values: dict, coarse: dict | None, loose: dict | None, times) -> dict:
    """The a-posteriori error estimate per output time (module docstring):
    ``{key: {"space": [...], "time": [...], "total": [...]}}``, relative to
    the run's own values (nan at t = 0, or where a part is missing), and
    ``max_from_t1`` per key and part."""
    times = np.asarray(times, float)
    out = {}
    for k in KEYS:
        f = np.asarray(values[k], float)
        with np.errstate(divide="ignore", invalid="ignore"):
            space = (np.abs(f - np.asarray(coarse[k], float)) / (COARSENING ** FORMAL_ORDER - 1)
                     / np.abs(f)) if coarse is not None else np.full(f.size, np.nan)
            time = (np.abs(f - np.asarray(loose[k], float)) / np.abs(f)
                    if loose is not None else np.full(f.size, np.nan))
        space[times <= 0] = np.nan
        time[times <= 0] = np.nan
        total = np.where(np.isnan(time), space, space + time)
        sel = times >= pde.ERROR_FROM
        out[k] = {"space": space, "time": time, "total": total,
                  "max_from_t1": {part: (float(np.nanmax(a[sel])) if np.any(np.isfinite(a[sel]))
                                         else math.nan)
                                  for part, a in (("space", space), ("time", time),
                                                  ("total", total))}}
    return out
