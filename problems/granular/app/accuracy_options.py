"""``run --target-error E`` and ``run --error-estimate``: the inputs they
allow, the choice of grid and tolerance, and the estimate's extra runs
(the numbers are :mod:`.error_model`'s)."""
from __future__ import annotations

import math

import numpy as np

from . import error_model
from ..errors import InputError
from ..model.params import ChannelParams

#: Inputs --target-error chooses itself (dest -> flag): none may be given.
CHOSEN = {"grid": "--grid", "spacing": "--spacing", "surface_spacing": "--surface-spacing",
          "wall_spacing": "--wall-spacing", "centre_spacing": "--centre-spacing",
          "bed_spacing": "--bed-spacing", "growth": "--growth", "refine": "--refine",
          "rtol": "--rtol", "atol": "--atol"}
#: The model inputs the error model was measured at (dest -> flag): must keep their defaults.
MEASURED_AT = {"width": "--width", "depth": "--depth", "delta": "--delta", "eps": "--eps",
               "mu_s": "--mu-s", "mu_2": "--mu-2", "mu_w": "--mu-w", "I0": "--I0",
               "phi": "--phi", "walls": "--walls", "full_channel": "--full-channel",
               "angle_step": "--angle-step", "angle_ramp": "--angle-ramp", "form": "--form"}
#: The error model's times reach this far.
T_END_MAX = 200.0


def first_chosen_given(config, skip=()) -> str | None:
    """The first input of :data:`CHOSEN` (but those in ``skip``) that
    ``config`` was given, or ``None``.  A scene's grid = "auto" is the
    default grid, the one the error model chooses from: not given."""
    for dest in CHOSEN:
        if dest in skip:
            continue
        if dest in config.given and not (dest == "grid" and config.numerics.grid is None):
            return dest
    return None


def scene_difference(config, skip=()) -> str | None:
    """The first input of :data:`MEASURED_AT` (but those in ``skip``) whose
    value in ``config`` is not the default scene's, or ``None``."""
    for dest in MEASURED_AT:
        if dest in skip:
            continue
        default = {"walls": True, "full_channel": False, "angle_step": (), "angle_ramp": (),
                   "form": None}.get(dest, getattr(ChannelParams, dest, None))
        value = config.get(dest)
        if dest == "form" and value == "ode":
            continue
        if value not in (default, None) or (dest in ("angle_step", "angle_ramp") and value):
            return dest
    return None


def choose_for_target(config, name) -> error_model.Choice:
    """Check that ``--target-error`` can apply to ``config`` (a
    :class:`~.config.RunConfig`: the inputs it chooses are not given, the
    scene is the one the model was measured on) and choose the refinement and
    IDA's tolerances (the caller puts them into the configuration).
    ``name(dest, flag)`` names an input as the user gave it.  Raises
    :class:`InputError`."""
    target = config.numerics.target_error
    flag = name("target_error", "--target-error")
    if not (isinstance(target, (int, float)) and math.isfinite(target) and 0 < target < 1):
        raise InputError(f"{flag} = {target!r} is invalid: allowed 0 < E < 1 (a relative error)")
    dest = first_chosen_given(config)
    if dest is not None:
        raise InputError(f"{flag} chooses the grid and the tolerances itself: allowed "
                         f"without {name(dest, CHOSEN[dest])}")
    backend = config.numerics.backend
    if backend != "ida":
        raise InputError(f"{flag}: the error model is IDA's: allowed {name('backend', '--backend')} "
                         f"ida (the default), got {backend}")
    dest = scene_difference(config)
    if dest is not None:
        value = config.get(dest)
        shown = [list(v) for v in value] if isinstance(value, tuple) else value
        raise InputError(f"{flag}: the error model is measured on the default scene; "
                         f"allowed only with the default {name(dest, MEASURED_AT[dest])} "
                         f"(got {shown!r})")
    t_end, angle = config.output.t_end, config.inclination.angle
    if not t_end <= T_END_MAX:
        raise InputError(f"{flag}: the error model covers t <= {T_END_MAX:g}: allowed "
                         f"{name('t_end', '--t-end')} <= {T_END_MAX:g}")
    try:
        return error_model.choose(angle, target)
    except ValueError as exc:
        low, high = error_model.angle_range()
        raise InputError(f"{flag} {target:g}: {exc}"
                         + ("" if low <= angle <= high else
                            f"; allowed --angle in [{low:g}, {high:g}] with {flag}")) from None


def describe_choice(choice: error_model.Choice, params: ChannelParams) -> str:
    p = choice.predicted
    return (f"target error {choice.target:g}: the default grid refined by {choice.refine:g} "
            f"({params.cells_y}x{params.cells_z} cells), IDA rtol {choice.rtol:g}; predicted "
            f"error Vs {p['Vs']:.1e}, Q {p['Q']:.1e}")


def estimate_run(params: ChannelParams, config, times) -> dict:
    """The a-posteriori error bracket of a finished run at its output
    ``times`` (:func:`.error_model.estimate`): the run's configuration
    repeated on its grid coarsened by 2 and by 4 and at ten times its
    tolerances.  Returns the runs' values (None where one did not run), how
    each went, and the --target-error prediction it is compared with (None
    without a target)."""
    from dataclasses import replace

    from .runner import run

    def again(p, rtol, atol):
        # the same history and solver, only Vs and Q, to the same times, integrated
        one = replace(config, output=replace(config.output, times=tuple(times),
                                             observables=("Vs", "Q"), fields="none",
                                             stop_steady=None, force=True))
        try:
            result = run(one.with_channel(p).replace(rtol=rtol, atol=atol))
        except ValueError as exc:             # e.g. a coarse grid below the minimum size
            return None, f"not run: {exc}"
        sol = result.solution
        if not sol.success or sol.t.size != len(times):
            return None, f"failed: {sol.message}"
        return {k: np.asarray(sol[k]) for k in ("Vs", "Q")}, f"{sol.stats.wall_time:.3g} s"

    n = config.numerics
    grids = {}
    for name, by in (("coarse", error_model.COARSENING), ("coarser", error_model.COARSER)):
        p = params.refined(1 / by)
        grids[name] = (p, *again(p, n.rtol, n.atol))
    loose, loose_how = again(params, n.rtol * error_model.LOOSENING,
                             error_model.loose_atol(n.atol))
    (cp, coarse, coarse_how), (qp, coarser, coarser_how) = grids["coarse"], grids["coarser"]
    predicted = None
    if n.target_error is not None:
        try:
            predicted = error_model.choose(config.inclination.angle, n.target_error).predicted
        except ValueError:
            predicted = None
    return {"coarse": coarse, "coarser": coarser, "loose": loose, "predicted": predicted,
            "how": {"space": f"grid coarsened by {error_model.COARSENING:g} "
                             f"({cp.cells_y}x{cp.cells_z} cells): {coarse_how}; by "
                             f"{error_model.COARSER:g} ({qp.cells_y}x{qp.cells_z} cells): "
                             f"{coarser_how}",
                    "time": f"difference from rtol x {error_model.LOOSENING:g}: {loose_how}"}}


BRACKET = ("the run's relative error against the PDE from t = 1 lies in [low, high]: "
           "space from the grid coarsened by 2 (|d|/31 .. |d|, or |d| + |d2| where the grids "
           "coarsened by 2 and 4 do not converge monotonically), time from rtol x 10 "
           "(|d_t|/21 .. |d_t|); central: the sum of each part's geometric middle "
           "(docs/accuracy.md; problems/granular/app/error_model.py)")


def estimate_record(values: dict, extra: dict, times) -> tuple[dict, dict]:
    """``(record for run.json, series)``: the series are ``Vs_error`` and
    ``Q_error`` (the central value) and ``*_error_low``, ``*_error_high``
    (the bracket), relative (dimensionless)."""
    est = error_model.estimate(values, extra["coarse"], extra["loose"], times,
                               coarser=extra.get("coarser"))
    m = {k: est[k]["max_from_t1"] for k in est}
    record = {"method": extra["how"], "relative": True, "bracket": BRACKET,
              "max_from_t1": m,
              "monotone": {k: est[k]["monotone"] for k in est},
              "t": [float(t) for t in times],
              **{f"{k}_{part}": [None if not math.isfinite(v) else float(v) for v in est[k][part]]
                 for k in est for part in error_model.PARTS}}
    if extra.get("predicted") is not None:
        record["target_prediction"] = {"predicted_error": extra["predicted"],
                                       "against_bracket": error_model.within(extra["predicted"], m)}
    series = {}
    for k in est:
        series[f"{k}_error"] = est[k]["total"]
        series[f"{k}_error_low"] = est[k]["low"]
        series[f"{k}_error_high"] = est[k]["high"]
    return record, series


def describe_estimate(record: dict) -> str:
    m = record["max_from_t1"]
    text = "estimated error from t = 1: " + ", ".join(
        f"{k} {m[k]['low']:.1e} .. {m[k]['high']:.1e}, central {m[k]['total']:.1e} "
        f"(space {m[k]['space_low']:.1e} .. {m[k]['space_high']:.1e}, "
        f"time {m[k]['time_low']:.1e} .. {m[k]['time_high']:.1e})" for k in m)
    failed = [f"{part}: {how}" for part, how in record["method"].items()
              if "failed" in how or "not run" in how]
    if failed:
        text += "; the estimate is incomplete (" + "; ".join(failed) + ")"
    target = record.get("target_prediction")
    if target is not None:
        text += "\n" + describe_prediction(target, m)
    return text


def describe_prediction(target: dict, m: dict) -> str:
    """One line: whether the --target-error prediction lies within the bracket, or why not."""
    p, where = target["predicted_error"], target["against_bracket"]
    shown = ", ".join(f"{k} {p[k]:.1e}" for k in p)
    if all(w == "within" for w in where.values()):
        return f"the target error's prediction ({shown}) lies within the estimated bracket"
    reasons = []
    for k, w in where.items():
        if w == "below":
            reasons.append(f"{k} {p[k]:.1e} is below the bracket's low end {m[k]['low']:.1e}: "
                           "the error is larger than the error model measured on this grid")
        elif w == "above":
            reasons.append(f"{k} {p[k]:.1e} is above the bracket's high end {m[k]['high']:.1e}: "
                           "the prediction adds the converged solution's uncertainty and the "
                           "worse neighbouring angle, a bound beyond this run's error")
    return "the target error's prediction is not within the bracket: " + "; ".join(reasons)
