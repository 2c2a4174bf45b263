"""The error budget of a scene: each source of error in ``Vs(t)`` and
``Q(t)`` measured on its own, and the setting each needs for a target error.

* time integration: the default integrator (IDA) at a ladder of rtol against the scene's time
  reference (same grid, same regularisation);
* space: the scene's grid coarsened and refined by 2 (every cell size of the
  graded grid halved or doubled), Richardson's estimate of the error of the
  scene's grid from the observed order;
* regularisation: delta = eps at 10x, 1x and 1/10 of the scene's; the error
  is linear in delta (measured), so the scene's error is the difference
  from delta/10 times 10/9;
* domain depth: H doubled.

Every error is the max over the study's output times of the relative error
(``mol.accuracy.relative_errors``).  The runs other than the time ladder use
rtol 1e-8, far below the errors they measure.
"""
from __future__ import annotations

import math

import mol
from mol.accuracy import relative_errors

from ..model.channel import GranularChannel
from ..app.config import RunConfig
from ..app.solver_tuning import DEFAULT_BACKEND, DEFAULT_RTOL
from ..model.params import ChannelParams
from ..app.runner import run
from .study import KEYS

BUDGET_RTOL = 1e-8
TIME_LADDER = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
TARGETS = (1e-3, 1e-4)


def _run(params: ChannelParams, times, rtol=BUDGET_RTOL):
    sol = run(RunConfig.of(params, backend=DEFAULT_BACKEND, rtol=rtol, atol=rtol * 1e-4,
                           times=times, reduce=False)).solution
    if not sol.success:
        raise RuntimeError(f"budget run failed ({params.cells_y}x{params.cells_z}, delta "
                           f"{params.delta:g}, rtol {rtol:g}): {sol.message}")
    return sol


def _err(a, b) -> dict:
    return {k: relative_errors(a[k], b[k])["max_rel"] for k in KEYS}


def time_part(params, times, reference) -> dict:
    """The default integrator's errors against the time reference over
    :data:`TIME_LADDER`; the setting for a target is the largest rtol of the
    ladder that meets it."""
    rows = []
    for rtol in TIME_LADDER:
        sol = mol.solve(GranularChannel(params), times, method=DEFAULT_BACKEND, rtol=rtol,
                        atol=rtol * 1e-4)
        rows.append({"rtol": rtol, "success": sol.success,
                     "error": _err(sol, reference) if sol.success else None,
                     "seconds": sol.stats.wall_time})
    need = {}
    for target in TARGETS:
        ok = [r["rtol"] for r in rows if r["success"] and max(r["error"].values()) <= target]
        need[f"{target:g}"] = f"rtol {max(ok):g}" if ok else "below the ladder"
    default = next((r for r in rows if r["rtol"] == DEFAULT_RTOL), None)
    return {"ladder": rows, "scene_error": default["error"] if default else None, "need": need}


def space_part(params, times) -> dict:
    """Spacings 2h, h, h/2; Richardson's estimate of the error at h.  Where
    the differences do not shrink (order below 0.5), the difference h - h/2
    is reported as a lower bound."""
    # the scene's grid coarsened and refined by 2 (every cell size, graded or
    # uniform: ChannelParams.refined)
    levels = [params.refined(0.5), params, params.refined(2.0)]
    sols = [_run(p, times) for p in levels]
    out = {"grids": [f"{p.cells_y}x{p.cells_z}" for p in levels],
           "seconds": [s.stats.wall_time for s in sols]}
    for k in KEYS:
        d_coarse = relative_errors(sols[0][k], sols[1][k])["max_rel"]
        d_fine = relative_errors(sols[1][k], sols[2][k])["max_rel"]
        order = math.log2(d_coarse / d_fine) if d_fine > 0 else math.inf
        if order >= 0.5:
            err, kind = d_fine / (1 - 2 ** -order), "Richardson"
        else:
            err, kind = d_fine, "lower bound (differences not shrinking)"
        end = [abs(a[k][-1] - b[k][-1]) / abs(b[k][-1]) for a, b in zip(sols, sols[1:])]
        out[k] = {"diff_2h_h": d_coarse, "diff_h_h2": d_fine, "order": order,
                  "scene_error": err, "estimate": kind,
                  "at_t_end": {"diff_2h_h": end[0], "diff_h_h2": end[1],
                               "order": math.log2(end[0] / end[1]) if end[1] > 0 else math.inf}}
    out["scene_error"] = {k: out[k]["scene_error"] for k in KEYS}
    out["need"] = {}
    asymptotic = all(out[k]["order"] >= 0.5 for k in KEYS)
    for target in TARGETS:
        if all(out[k]["scene_error"] <= target for k in KEYS):
            need = "the scene's grid"
        elif not asymptotic:
            need = "not extrapolable (an order < 0.5): finer grids needed to tell"
        else:
            # Refinement each observable needs at its observed order.
            factor = max((out[k]["scene_error"] / target) ** (1 / out[k]["order"]) for k in KEYS)
            need = f"--refine {factor:.2g} (extrapolated)"
        out["need"][f"{target:g}"] = need
    return out


def regularisation_part(params, times, scene_solution) -> dict:
    coarse = _run(params.with_(delta=params.delta * 10, eps=params.eps * 10), times)
    fine = _run(params.with_(delta=params.delta / 10, eps=params.eps / 10), times)
    d_coarse, d_fine = _err(coarse, scene_solution), _err(scene_solution, fine)
    out = {"delta": params.delta, "diff_10x": d_coarse, "diff_tenth": d_fine,
           "linear_ratio": {k: d_coarse[k] / d_fine[k] for k in KEYS},
           "scene_error": {k: d_fine[k] * 10 / 9 for k in KEYS}}
    worst = max(out["scene_error"].values())
    out["need"] = {f"{t:g}": f"delta = eps = {params.delta * min(1.0, t / worst):.1g}"
                   for t in TARGETS}
    return out


def depth_part(params, times, scene_solution) -> dict:
    deep = _run(params.with_(depth=2 * params.H, nz=None if params.nz is None else 2 * params.cells_z),
                times)
    err = _err(scene_solution, deep)
    worst = max(err.values())
    return {"H": params.H, "scene_error": err,
            "need": {f"{t:g}": (f"H = {params.H:g} d (the scene's)" if worst <= t else
                                f"H > {params.H:g} d") for t in TARGETS}}


def total_part(params, times, converged) -> dict:
    """The scene as a run makes it (the default integrator and tolerance)
    against the converged solution of the PDE: every source together, from
    t = 1 (:mod:`.converged`)."""
    from . import converged as pde

    sol = _run(params, times, rtol=DEFAULT_RTOL)
    err = pde.pde_errors({k: sol[k] for k in KEYS}, converged)
    return {"scene_error": err, "source": converged.source,
            "uncertainty": {k: converged.relative_uncertainty(k) for k in KEYS},
            "need": {f"{t:g}": ("the scene" if max(err.values()) <= t else
                                "finer: see the space part, or run --target-error")
                     for t in TARGETS}}


#: The parts of the budget in the order they are measured.
PARTS = ("scene", "time", "space", "regularisation", "depth", "total")


def error_budget(params: ChannelParams, times, reference, converged=None, out=None,
                 progress=None) -> dict:
    """Every part of the budget (:data:`PARTS`; ``total`` with ``converged``),
    measured in turn into ``out`` (a dict, so that the parts measured so far
    survive an interruption); ``progress(name)`` after each."""
    out = {} if out is None else out
    out["t_end"] = float(times[-1])
    scene = _run(params, times)
    steps = (("time", lambda: time_part(params, times, reference)),
             ("space", lambda: space_part(params, times)),
             ("regularisation", lambda: regularisation_part(params, times, scene)),
             ("depth", lambda: depth_part(params, times, scene)),
             ("total", lambda: total_part(params, times, converged)))
    if progress:
        progress("scene")
    for name, measure in steps:
        if name == "total" and converged is None:
            continue
        out[name] = measure()
        if progress:
            progress(name)
    return out


def markdown(budget: dict, params: ChannelParams) -> str:
    rows = ["| source | how measured | error Vs | error Q | setting for 1e-3 | setting for 1e-4 |",
            "|---|---|---|---|---|---|"]
    t, s, r, d = (budget.get(k) for k in ("time", "space", "regularisation", "depth"))
    desc = {}
    if t is not None:
        desc["time"] = (f"{DEFAULT_BACKEND.upper()} rtol {DEFAULT_RTOL:g} (the default) against "
                        "the same-grid reference (rtol 1e-11)")
    if s is not None:
        desc["space"] = (f"grids {', '.join(s['grids'])}; observed orders Vs {s['Vs']['order']:.2g}, "
                 f"Q {s['Q']['order']:.2g}: {s['Vs']['estimate']} (Vs), {s['Q']['estimate']} "
                 f"(Q); at t = {budget['t_end']:g}: differences h - h/2 Vs "
                 f"{s['Vs']['at_t_end']['diff_h_h2']:.1e}, Q {s['Q']['at_t_end']['diff_h_h2']:.1e}, "
                 f"orders {s['Vs']['at_t_end']['order']:.2g}, {s['Q']['at_t_end']['order']:.2g}")
    if r is not None:
        desc["regularisation"] = (f"delta = eps = {params.delta * 10:g}, {params.delta:g}, "
                                  f"{params.delta / 10:g}; ratio of differences Vs "
                                  f"{r['linear_ratio']['Vs']:.3g}, Q {r['linear_ratio']['Q']:.3g} "
                                  f"(10 = linear)")
    if d is not None:
        desc["depth"] = f"H = {d['H']:g} d against {2 * d['H']:g} d"
    parts = [(k, v) for k, v in (("time", t), ("space", s), ("regularisation", r), ("depth", d))
             if v is not None]
    if "total" in budget:
        u = budget["total"]["uncertainty"]
        desc["total"] = (f"{DEFAULT_BACKEND.upper()} rtol {DEFAULT_RTOL:g} against the converged "
                         f"solution of the PDE from t = 1 ({budget['total']['source']}; its "
                         f"uncertainty Vs {u['Vs']:.1e}, Q {u['Q']:.1e})")
        parts.append(("total", budget["total"]))
    for name, part in parts:
        err = part["scene_error"] or {"Vs": math.nan, "Q": math.nan}
        rows.append(f"| {name} | {desc[name]} | {err['Vs']:.1e} | {err['Q']:.1e} | "
                    f"{part['need']['0.001']} | {part['need']['0.0001']} |")
    return "\n".join(rows)
