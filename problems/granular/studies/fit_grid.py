"""The grid of a fit, chosen against the data's sigma (docs/fit.md, "Solver
accuracy").

A fit compares the discrete model with measurements; the grid's distance to
the PDE is a bias of every model value.  When no grid is given (no
``--grid``, ``--refine`` or spacing), the fit takes the refinement of the
default grid family whose predicted distance to the PDE is at most
:data:`SPACE_FRACTION` of every point's sigma, from the error model that
``run --target-error`` chooses with (:mod:`..app.error_model`: per angle and
refinement, the grid's largest relative error against the converged
solution from t = 1, plus that solution's own uncertainty).  The cheapest
refinement (fewest cells) that meets it is taken; when none does, the one
with the smallest predicted ratio, and the fit says so.

The error model was measured on the default scene at its coefficients; the
choice applies where the fit's runs are that scene but for the fitted
coefficients (a fit moves them by a few per cent; their effect on the grid's
error is not in the prediction), at angles the model covers and to t_end
<= 200.  Elsewhere the grid is the scene's and only the a-posteriori
estimate speaks of it.  Dimensionless: errors relative, ratios to sigma.
"""
from __future__ import annotations

import numpy as np

from ..app import error_model
from ..app.converged_table import ERROR_FROM
from ..app.accuracy_options import (CHOSEN, MEASURED_AT, T_END_MAX, first_chosen_given,
                                      scene_difference)

#: The predicted distance to the PDE (space error + the converged solution's
#: uncertainty) must be at most this fraction of every point's sigma; with
#: the time part at most 0.1 sigma (``fit.SOLVER_FRACTION``) the solver's
#: whole error is then at most 0.3 sigma per point.
SPACE_FRACTION = 0.2


def not_covered(config, data, names) -> str | None:
    """Why the error model cannot choose the fit's grid (``None``: it can).
    ``config``: the fit's base :class:`~..app.config.RunConfig` (before the
    grid is chosen); ``names``: the fitted parameters (free to differ from
    the scene's defaults)."""
    dest = first_chosen_given(config, skip=("rtol", "atol"))   # the fit chooses its rtol
    if dest is not None:
        return f"the grid is given ({CHOSEN[dest]})"
    dest = scene_difference(config, skip=set(names))
    if dest is not None:
        return (f"the error model is measured on the default scene; {MEASURED_AT[dest]} "
                f"differs from it")
    widths = {p.width for p in data.points} - {None}
    if widths:
        return "the data give a channel width (W); the error model is measured at the default"
    if config.output.t_end > T_END_MAX:
        return f"the error model covers t <= {T_END_MAX:g}; t-end is {config.output.t_end:g}"
    low, high = error_model.angle_range()
    outside = [p.theta for p in data.points if not low - 1e-9 <= p.theta <= high + 1e-9]
    if outside:
        return (f"the error model covers {low:g} to {high:g} deg; the data have "
                f"theta = {outside[0]:g}")
    return None


def predicted_ratios(data, accuracy, factor: float) -> np.ndarray:
    """Per data point: the predicted distance to the PDE of the default grid
    refined by ``factor`` (relative: space error + the converged solution's
    uncertainty, the worse of the two tabulated angles around theta) times
    the point's value, over its ``accuracy`` (sigma)."""
    out = np.empty(len(data.points))
    table = error_model.table()
    for i, p in enumerate(data.points):
        rel = 0.0
        for a in error_model._neighbours(p.theta):
            entry = table[a]
            if factor not in entry["space"]:
                return np.full(len(data.points), np.inf)
            rel = max(rel, entry["space"][factor][p.observable]
                      + entry["uncertainty"][p.observable])
        out[i] = rel * abs(p.value) / accuracy[i]
    return out


def choose_grid(config, data, accuracy, names) -> dict:
    """The fit's grid: ``{"refine": R or None, "rule", "met",
    "predicted_space_over_sigma_max", "why_not"}`` (``refine`` None: the
    scene's grid is kept, ``why_not`` says why)."""
    rule = (f"the cheapest refinement of the default grid whose predicted distance to the PDE "
            f"(error model: space error + the converged solution's uncertainty) is at most "
            f"{SPACE_FRACTION:g} sigma at every point")
    why_not = not_covered(config, data, names)
    if why_not is not None:
        return {"refine": None, "rule": rule, "met": None,
                "predicted_space_over_sigma_max": None, "why_not": why_not}
    worst = {f: float(np.max(predicted_ratios(data, accuracy, f)))
             for f in error_model.FACTORS}
    met = [f for f in error_model.FACTORS if worst[f] <= SPACE_FRACTION]
    factor = met[0] if met else min(worst, key=worst.get)
    early = sum(1 for p in data.points if p.t is not None and 0 < p.t < ERROR_FROM)
    return {"refine": factor, "rule": rule, "met": bool(met),
            "predicted_space_over_sigma_max": worst[factor], "why_not": None,
            "predicted_by_refinement": {f"{f:g}": worst[f] for f in error_model.FACTORS},
            # the model's errors are from t = 1: earlier points are predicted as if later
            "points_before_t1": early}


def describe(choice: dict, cells) -> str:
    """The line the fit prints about its grid (``cells``: (ny, nz) of its
    first run)."""
    grid = f"{cells[0]}x{cells[1]} cells"
    if choice["refine"] is None:
        return f"grid: {grid}, not chosen ({choice['why_not']})"
    ratio = choice["predicted_space_over_sigma_max"]
    if choice.get("points_before_t1"):
        grid += (f"; {choice['points_before_t1']} point(s) before t = {ERROR_FROM:g}, where the "
                 f"error model has no errors, predicted as at t = {ERROR_FROM:g}")
    if choice["met"]:
        return (f"grid: the default refined by {choice['refine']:g} ({grid}), chosen: its "
                f"predicted distance to the PDE <= {ratio:.2g} sigma at every point")
    return (f"warning: no grid of the error model is predicted within {SPACE_FRACTION:g} "
            f"sigma; the default refined by {choice['refine']:g} ({grid}) comes nearest, "
            f"{ratio:.2g} sigma")
