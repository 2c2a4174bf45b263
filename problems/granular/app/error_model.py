"""The measured error model of the default grid family, and the a-posteriori
error estimate of a run.

**The model** (``data/error_model.json``, made by ``scripts/error_model.py``):
at each of the paper's angles and each refinement R in :data:`FACTORS` of the
default grid, Vs(t) and Q(t) by IDA at rtol :data:`SPACE_RTOL` and at each
rtol of :data:`RTOLS`.  Against the converged solution (:mod:`.converged_table`)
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
coarsened by 2 and by 4 (every cell size doubled, quadrupled) and at ten
times its rtol.  Per output time and observable, with ``d = (f_h - f_2h) /
f_h``, ``d2 = (f_2h - f_4h) / f_h`` and ``d_t = (f - f_loose) / f``
(relative, dimensionless), it is a bracket [low, high] of the run's error
against the PDE and a central value:

* space: high ``|d|`` where the coarser pair differs at least as much as the
  finer one (``d2 / d >= 1``: the fine grid's error is at most ``|d|``),
  otherwise ``|d| + |d2|`` (the three grids do not converge monotonically,
  as on the coarsest grids); low ``|d| / SPACE_LOW``.  The grids of the
  default family are not asymptotic: Q's error there has two parts of
  opposite sign that cancel near R = 1.5-2 (it changes sign between R = 1.4
  and 2 at 28 deg), so a grid's error can be far below Richardson's
  ``|d| / 3`` at order 2: measured 1/14 of ``|d|`` at 28 deg on R = 1.4
  (3.6e-4 against ``|d|`` = 5.4e-3) and 1/31 at 31.2 deg on R = 2, where the
  true error is below the converged solution's uncertainty.  ``SPACE_LOW =
  2^5 - 1`` is Richardson's divisor for an effective order of 5.
* time: ``|d_t| / TIME_LOW`` to ``|d_t|``.  Tolerance proportionality would
  make the error at rtol a ninth of ``|d_t|``; IDA's largest errors from t = 1
  measured 0.05 to 0.36 of ``|d_t|`` at 28 deg, so the low end is ``|d_t| /
  21``.  Over 26.1-31.2 deg the ratio spans 0.02 to 1.4: the time part alone
  misses its error in 14 of 80 cases (by up to a factor 3.5, all below 6e-5,
  where the space part is 10 times larger), so only the total is a bracket.
* total: high the sum of the highs; low the larger of 0, space low minus time
  high and time low minus space high; central the sum of each part's
  geometric middle ``sqrt(low high)``, within [low, high].

The largest value of each from t = 1 is the bracket of the largest error
from t = 1 (the error at every time lies in its bracket, so their maxima
bracket its maximum).  The regularisation (delta, eps -> 0) is not in it: it
is 1.4e-4 in Q(1) at 28 deg, below 1e-5 from t = 20.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import converged_table as pde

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
#: The estimate's coarse grids: every cell size times these.
COARSENING = 2.0
COARSER = 4.0
#: The estimate's looser run: rtol (and atol, up to ATOL_MAX) times this.
LOOSENING = 10.0
#: The bracket's low ends (module docstring): the space difference over
#: 2^5 - 1 (an effective order 5), the time difference over 21.
SPACE_LOW = 31.0
TIME_LOW = 21.0


def loose_atol(atol: float) -> float:
    """atol of the estimate's looser run: ten times ``atol``, but not above
    the larger of ``atol`` and ATOL_MAX (a larger atol changes the creep of
    the static bed, not only the time error)."""
    return min(LOOSENING * atol, max(atol, ATOL_MAX))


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
PARTS = ("space", "space_low", "space_high", "time", "time_low", "time_high",
         "total", "low", "high")


def _rel(a, b, f):
    if b is None:
        return np.full(f.size, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        return (np.asarray(a, float) - np.asarray(b, float)) / np.abs(f)


def estimate(values: dict, coarse: dict | None, loose: dict | None, times,
             coarser: dict | None = None) -> dict:
    """The a-posteriori error bracket per output time (module docstring):
    ``{key: {part: [...]}}`` for the parts of :data:`PARTS` ("space",
    "time", "total": the central values; "low", "high": the total's bracket),
    relative to the run's own values (nan at t = 0, or where a part is
    missing), the ``max_from_t1`` of each part per key, and ``monotone``
    (whether the three grids converge monotonically at every time from t = 1;
    None without the grid coarsened by 4)."""
    times = np.asarray(times, float)
    sel = times >= pde.ERROR_FROM
    out = {}
    for k in KEYS:
        f = np.asarray(values[k], float)
        d = _rel(f, coarse[k] if coarse else None, f)
        d2 = _rel(coarse[k], coarser[k], f) if coarse and coarser else np.full(f.size, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            q = d2 / d
        # not monotone: the fine grid's error is bounded only by both differences
        steady = np.isnan(d2) | (q >= 1) | (d == 0)
        p = {"space_high": np.where(steady, np.abs(d), np.abs(d) + np.abs(d2)),
             "space_low": np.abs(d) / SPACE_LOW}
        dt = np.abs(_rel(f, loose[k] if loose else None, f))
        p.update(time_high=dt, time_low=dt / TIME_LOW)
        p["space"] = np.sqrt(p["space_low"] * p["space_high"])
        p["time"] = np.sqrt(p["time_low"] * p["time_high"])
        # a missing time part counts as zero: the space bracket alone
        th, tl, tc = (np.nan_to_num(p[x]) for x in ("time_high", "time_low", "time"))
        p["high"] = p["space_high"] + th
        p["low"] = np.maximum.reduce([np.zeros(f.size), p["space_low"] - th,
                                      tl - p["space_high"]])
        p["total"] = np.clip(p["space"] + tc, p["low"], p["high"])
        for a in p.values():
            a[times <= 0] = np.nan
        entry = dict(p)
        entry["max_from_t1"] = {part: (float(np.nanmax(a[sel])) if np.any(np.isfinite(a[sel]))
                                       else math.nan) for part, a in p.items()}
        entry["monotone"] = None if np.all(np.isnan(d2[sel])) else bool(np.all(steady[sel]))
        out[k] = entry
    return out


def within(predicted: dict, record_max: dict) -> dict:
    """Per key, where a --target-error prediction lies against the bracket
    (``record_max``: ``max_from_t1`` per key): "below", "within" or "above"."""
    out = {}
    for k, e in predicted.items():
        low, high = record_max[k]["low"], record_max[k]["high"]
        out[k] = "below" if e < low else "above" if e > high else "within"
    return out


# ------------------------------------------- the estimate on the model's runs
def _runs(path) -> dict:
    data = json.loads(open(path).read() if path else
                      (pde.PACKAGE_DIR / "data" / "error_estimate.json").read_text())
    return data


def estimate_runs_needed(factor: float, rtol: float) -> list[tuple[float, float]]:
    """The (refinement, rtol) runs the estimate of the default grid refined by
    ``factor`` at ``rtol`` repeats: coarsened by 2 and by 4, and rtol x 10."""
    return [(round(factor / COARSENING, 6), rtol), (round(factor / COARSER, 6), rtol),
            (factor, round(rtol * LOOSENING, 12))]


def measured_brackets(angle: float, model_path=None, estimate_path=None) -> list[dict]:
    """The estimate (:func:`estimate`) applied to the measured runs of the
    error model (``data/error_model.json``) and of its estimate runs
    (``data/error_estimate.json``) at a tabulated ``angle``, beside the true
    error of each (refinement, rtol) against the converged solution: per
    entry ``refine``, ``rtol`` and per key ``low``, ``central``, ``high``,
    ``true`` (largest relative error from t = 1), ``true_low``, ``true_high``
    (the largest of true -/+ the converged solution's relative uncertainty per
    time), ``space``/``time`` brackets and the true space and time errors."""
    model = json.loads(open(model_path).read() if model_path else
                       (pde.PACKAGE_DIR / "data" / "error_model.json").read_text())
    extra = _runs(estimate_path)
    by = {}
    for run in model["runs"] + extra["runs"]:
        if run["success"]:
            by.setdefault((run["angle"], round(run["refine"], 6), run["rtol"]), run)
    times = np.asarray(model["t"], float)
    ref = pde.from_table(angle, times)
    sel = times >= pde.ERROR_FROM
    out = []
    for factor in FACTORS:
        tight = by.get((angle, factor, model["space_rtol"]))
        for rtol in RTOLS:
            run = by.get((angle, factor, rtol))
            (cf, _), (qf, _), (_, lr) = estimate_runs_needed(factor, rtol)
            parts = [by.get((angle, cf, rtol)), by.get((angle, qf, rtol)), by.get((angle, factor, lr))]
            if run is None or tight is None or parts[0] is None:
                continue
            est = estimate(run, parts[0], parts[2], times, coarser=parts[1])
            entry = {"refine": factor, "rtol": rtol}
            for k in KEYS:
                f, c = np.asarray(run[k], float)[sel], ref[k][sel]
                e, u = np.abs(f / c - 1), ref.uncertainty[k][sel] / np.abs(c)
                m = est[k]["max_from_t1"]
                entry[k] = {"low": m["low"], "central": m["total"], "high": m["high"],
                            "true": float(e.max()), "true_low": float((e - u).max()),
                            "true_high": float((e + u).max()),
                            "space": (m["space_low"], m["space_high"]),
                            "time": (m["time_low"], m["time_high"]),
                            "true_space": pde.pde_errors(tight, ref)[k],
                            "true_time": _relative(run, tight, times)[k]}
            out.append(entry)
    return out
