"""``granular-flow fit`` and ``problems.granular.fit(...)``: the model's
friction coefficients (mu_w, and any of mu_s, mu_2, I0) fitted to measured
steady flow rates Q(theta) or to time series Vs(t), Q(t), with their
uncertainty (docs/fit.md).

Weighted least squares, ``scipy.optimize.least_squares`` with the bounded
trust-region method ('trf'), ``x_scale`` the start values (parameters of
order one, each measured on its own scale).  The Jacobian of the residuals
is a forward finite difference (:func:`.fit_model.relative_steps`: step
``2 sqrt(e) x``, ``e`` the solver's largest relative error at the data's
points), its perturbed runs evaluated together through the executor, or
with ``jacobian="sensitivities"`` (petsc backend only) PETSc's forward
sensitivities, one run per (theta, W) (:mod:`.fit_sensitivity`).

Units: angles in degrees, lengths in d, times in sqrt(d/g), Vs in sqrt(g d),
Q in d sqrt(g d) (data in SI are converted on reading, :mod:`.fit_data`).
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..errors import InputError
from .fit_data import STEADY, check_against_model, read_data
from .fit_grid import choose_grid, describe as describe_grid
from .fit_report import FitResult
from .fit_model import EVALUATIONS_NAME, FITTABLE, FitModel, fixed_channel, relative_steps
from .fit_sensitivity import JACOBIANS

#: The solver's error must be at most this fraction of every point's sigma
#: (the time part; docs/fit.md "Solver accuracy"); rtol is tightened by 10
#: until it is, down to RTOL_MIN.
SOLVER_FRACTION = 0.1
RTOL_MIN = 1e-10
#: Without sigma, the accuracy the solver is held to is this fraction of each value.
UNWEIGHTED_SIGMA = 1e-2
#: Default bounds: the start value divided and multiplied by this.
DEFAULT_BOUND_FACTOR = 2.0
DEFAULT_MAX_EVALUATIONS = 60
#: Steady data: the runs also output at this fraction of t_end, so that their
#: verdict (steady or still evolving) compares the last fifth of the run.
STEADY_CHECK = 0.8


def parse_pairs(items, flag: str, convert) -> dict:
    """``NAME=VALUE`` words (``--start mu_w=0.25``, ``--bounds mu_w=0.1:0.5``)."""
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        if not sep or name not in FITTABLE:
            raise InputError(f"{flag} {item!r} is invalid: allowed NAME=VALUE with NAME one of "
                             f"{', '.join(FITTABLE)}")
        out[name] = convert(value, f"{flag} {item}")
    return out


def _float(text, where) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {text!r} is not a number: allowed a finite number > 0") \
            from None
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{where}: {text} is invalid: allowed a finite number > 0")
    return v


def _interval(text, where) -> tuple:
    low, sep, high = str(text).partition(":")
    if not sep:
        raise InputError(f"{where} is malformed: allowed LOW:HIGH, e.g. mu_w=0.1:0.5")
    lo, hi = _float(low, where), _float(high, where)
    if not lo < hi:
        raise InputError(f"{where}: allowed LOW < HIGH (got {lo:g}:{hi:g})")
    return lo, hi


def check_jacobian(jacobian: str, backend: str, form: str = "ode") -> None:
    """``--jacobian``: one of :data:`JACOBIANS`; ``sensitivities`` only on
    the petsc backend (the one whose TS integrates them), in the ODE form
    (the channel whose parameter derivatives are given)."""
    if jacobian not in JACOBIANS:
        raise InputError(f"--jacobian {jacobian!r} is invalid: allowed {', '.join(JACOBIANS)}")
    if jacobian == "sensitivities" and backend != "petsc":
        raise InputError(f"--jacobian sensitivities needs the PETSc TS backend's forward "
                         f"sensitivities: allowed with --backend petsc (got --backend {backend})")
    if jacobian == "sensitivities" and form != "ode":
        raise InputError(f"--jacobian sensitivities is for the ODE form: allowed --form ode "
                         f"(got --form {form})")


def prepare(data, names, *, scene=None, bounds=None, start=None, units="model",
            executor=None, log_path=None, jacobian="differences", **overrides):
    """Everything a fit needs, checked before anything is written: the data,
    the parameters' start values and bounds, and the model (one checked
    configuration per (theta, W) group, on a grid fixed for the fit).
    Raises :class:`InputError`."""
    from ..app.api import configure
    from ..app.validate import check_run

    names = tuple(names)
    if not names:
        raise InputError("--params is empty: allowed one or more of " + ", ".join(FITTABLE))
    for n in names:
        if n not in FITTABLE or names.count(n) > 1:
            raise InputError(f"--params {n!r} is invalid: allowed distinct names among "
                             f"{', '.join(FITTABLE)}")
    data = data if hasattr(data, "points") else read_data(data, units)
    for given, flag in ((bounds or {}, "--bounds"), (start or {}, "--start")):
        extra = sorted(set(given) - set(names))
        if extra:
            raise InputError(f"{flag} {extra[0]}: not fitted: allowed only parameters of "
                             f"--params ({', '.join(names)})")
    for key in ("stop_steady", "times", "target_error", "error_estimate", "initial"):
        if overrides.get(key) not in (None, False):
            raise InputError(f"{key.replace('_', '-')} is not for a fit: its runs go to t-end "
                             f"from rest, at the tolerance the fit chooses")
    base = configure(scene, **{**overrides, "angle": data.points[0].theta})
    grid_choice = choose_grid(base, data, accuracy_of(data), names)
    if grid_choice["refine"] not in (None, 1.0):
        base = configure(scene, **{**overrides, "angle": data.points[0].theta,
                                   "refine": grid_choice["refine"]})
    base = base.replace(stop_steady=None, observables=("Vs", "Q"), fields="none", plots=False)
    scene_channel = check_run(base).params[0]
    check_jacobian(jacobian, base.numerics.backend, base.numerics.solve_form)
    x0 = np.array([float((start or {}).get(n, getattr(scene_channel, n))) for n in names])
    lower = np.array([(bounds or {}).get(n, (x / DEFAULT_BOUND_FACTOR, 0))[0]
                      for n, x in zip(names, x0)])
    upper = np.array([(bounds or {}).get(n, (0, x * DEFAULT_BOUND_FACTOR))[1]
                      for n, x in zip(names, x0)])
    for n, lo, x, hi in zip(names, lower, x0, upper):
        if not lo <= x <= hi:
            raise InputError(f"--start {n}={x:g} is outside --bounds {n}={lo:g}:{hi:g}: "
                             f"allowed a start within the bounds")
    box = {n: (lo, hi) for n, lo, hi in zip(names, lower, upper)}
    if "mu_s" in box and "mu_2" not in box and box["mu_s"][1] >= scene_channel.mu_2:
        raise InputError(f"--bounds mu_s: the upper bound {box['mu_s'][1]:g} reaches mu_2 = "
                         f"{scene_channel.mu_2:.4g}: allowed below mu_2")
    if "mu_s" in box and "mu_2" in box and box["mu_s"][1] >= box["mu_2"][0]:
        raise InputError("--bounds mu_s and mu_2 overlap: allowed mu_s's upper bound below "
                         "mu_2's lower bound (mu_s < mu_2)")
    at_start = dict(zip(names, x0))
    check_against_model(data, lambda theta, width: scene_channel.with_(
        angle_deg=theta, **at_start, **({} if width is None else {"width": width})), box)
    groups = []
    t_end = base.output.t_end
    for theta, width in data.groups():
        where = [(i, p.observable, p.t) for i, p in enumerate(data.points)
                 if (p.theta, p.width) == (theta, width)]
        times = {t_end if t is None else t for _, _, t in where}
        if data.layout == STEADY:
            # an output at 0.8 t_end too: the run's verdict compares the last fifth
            times.add(STEADY_CHECK * t_end)
        times = sorted(times)
        if times[-1] > t_end:
            raise InputError(f"--data {data.path}: a time {times[-1]:g} after t-end "
                             f"({t_end:g}): allowed --t-end >= the data's last time")
        one = base.replace(angle=theta, times=tuple(times),
                           **({} if width is None else {"width": width}))
        checked = check_run(one)
        channel = fixed_channel(checked.params[0].with_(**at_start), theta, box,
                                depth_given=base.geometry.depth is not None)
        config = checked.config.with_channel(channel)
        index = {t: j for j, t in enumerate(times)}
        groups.append((config, np.array(times),
                       [(i, obs, index[t_end if t is None else t]) for i, obs, t in where]))
    n = groups[0][0].numerics
    model = FitModel(data, names, groups, n.rtol, n.atol, executor, log_path)
    model.grid_choice = grid_choice
    return data, model, x0, lower, upper


def accuracy_of(data) -> np.ndarray:
    """Per point, the accuracy the solver is held to (model units): its
    sigma, or without sigma UNWEIGHTED_SIGMA of its value."""
    if data.weighted:
        return data.sigmas
    return UNWEIGHTED_SIGMA * np.maximum(np.abs(data.values), 1e-12)


def choose_tolerance(model: FitModel, x0, sigmas, say=None) -> dict:
    """Tighten rtol by 10 until the solver's time error is at most
    SOLVER_FRACTION of every point's sigma (or RTOL_MIN is reached); the
    space part (grid) is reported.  Returns the choice for ``fit.json``."""
    tried = []
    while True:
        err = model.solver_error(x0)
        ratio = float(np.nanmax(err["time"] / sigmas)) if len(sigmas) else 0.0
        tried.append({"rtol": model.rtol, "atol": model.atol, "time_error_over_sigma": ratio})
        if ratio <= SOLVER_FRACTION or model.rtol / 10 < RTOL_MIN:
            break
        model.tighten()
    space = err["space"] / sigmas
    choice = {"rtol": model.rtol, "atol": model.atol, "tried": tried,
              "rule": f"rtol tightened by 10 from the run's own until the time error (a rerun "
                      f"at {10:g} x rtol) is at most {SOLVER_FRACTION:g} sigma at every point",
              "time_error_max": float(np.nanmax(err["time"])),
              "time_error_over_sigma_max": ratio,
              "space_error_over_sigma_max": (float(np.nanmax(space))
                                             if np.any(np.isfinite(space)) else None),
              "met": ratio <= SOLVER_FRACTION}
    space_max = choice["space_error_over_sigma_max"]
    choice["grid_within_sigma"] = None if space_max is None else bool(space_max <= 1.0)
    if say is not None:
        say(f"solver: rtol {model.rtol:g}, atol {model.atol:g}; time error <= "
            f"{ratio:.2g} sigma" + (f", the grid's distance to the PDE ~ {space_max:.2g} sigma"
                                    if space_max is not None else ""))
        if space_max is not None and space_max > 1.0:
            say(f"warning: the grid is ~ {space_max:.2g} sigma from the PDE at some point: the "
                f"fitted values are those of this grid's discrete model, not of the PDE "
                f"(a finer grid, --refine or --grid, brings it below sigma)")
    return choice, err


def fit(data, params=("mu_w",), *, scene=None, bounds=None, start=None, units="model",
        out=None, overwrite=False, resume=False, executor=None, progress=False,
        max_evaluations=DEFAULT_MAX_EVALUATIONS, command=None, default_out=None,
        jacobian="differences", **overrides) -> FitResult:
    """Fit the model's parameters ``params`` (any of mu_w, mu_s, mu_2, I0) to
    the data file ``data`` (:mod:`.fit_data`: steady ``theta,Q[,sigma]`` or
    time series ``theta,t,Vs,Q[,sigma]``, in ``units`` "model" or "si").

    ``bounds``: {name: (low, high)} (default start / 2 to start x 2);
    ``start``: {name: value} (default the scene's); ``scene`` and
    ``overrides``: the runs' scene and settings, as for
    :func:`problems.granular.run` (e.g. ``grid=(6, 16)``, ``t_end=100``,
    ``rtol=1e-5``).  ``executor``: a :class:`concurrent.futures.Executor`
    for the runs (``None``: one after the other in this process).  ``out``:
    a new folder for fit.json, residuals.csv, fit.png and the runs' log
    (``None``: nothing written); ``resume``: continue the interrupted fit in
    ``out`` (same data and options, checked).  Returns a :class:`FitResult`;
    raises :class:`InputError` on bad input, before anything is written.
    ``command``: how ``fit.json`` names the call that reruns the fit;
    ``default_out``: without ``out``, a new folder of this name (``-2``,
    ``-3``, ... if it exists), as the command line's default.  Interrupted
    (Ctrl-C, a signal), the iterations so far are in ``out`` and the
    exception carries the folder as ``fit_out``.  ``jacobian``:
    ``"differences"`` (forward differences of whole runs, the default) or
    ``"sensitivities"`` (PETSc's forward sensitivities; ``backend="petsc"``).
    """
    from .fit_report import FitFolder

    command = command or _api_command(data, params, bounds, start, units, out,
                                      {**overrides, **({"jacobian": jacobian}
                                                       if jacobian != "differences" else {})})
    data, model, x0, lower, upper = prepare(data, params, scene=scene, bounds=bounds,
                                            start=start, units=units, executor=executor,
                                            jacobian=jacobian, **overrides)
    inputs = _inputs_record(data, model, x0, lower, upper, overrides, scene, max_evaluations)
    if jacobian != "differences":        # a fit of the default Jacobian records what it did
        inputs["jacobian"] = jacobian
    folder = None
    if out is not None or default_out is not None or resume:
        from ..app.executor import describe_executor

        # where this invocation's runs go (a resumed fit may use another executor)
        folder = FitFolder.open(out, overwrite=overwrite, resume=resume, inputs=inputs,
                                command=command, default=default_out,
                                executor=describe_executor(executor))
    try:
        if folder is not None:
            model.log_path = folder.path / EVALUATIONS_NAME
            if resume:
                model.load_log(folder.path / EVALUATIONS_NAME)
        return _fit(data, model, x0, lower, upper, inputs, folder, progress, max_evaluations,
                    jacobian)
    except BaseException as exc:
        if folder is not None:
            exc.fit_out = folder.path
        raise
    finally:
        if folder is not None:
            folder.release()


def _fit(data, model, x0, lower, upper, inputs, folder, progress, max_evaluations,
         jacobian_kind="differences"):
    from scipy.optimize import least_squares

    from ..app.cost_model import duration
    from .fit_report import summarise

    from .fit_model import FitRunFailed

    started = time.perf_counter()
    say = (lambda text: print(text, file=sys.stderr, flush=True)) if progress else None
    values, sigmas = data.values, data.sigmas
    accuracy = accuracy_of(data)
    iterations, signal = [], []
    solver = None

    def kept(exc) -> None:
        """The iterations so far in fit.json: ``interrupted``, or ``failed``
        with the reason when a run failed (a --resume continues either)."""
        if folder is None:
            return
        if isinstance(exc, FitRunFailed):
            folder.write_progress(iterations, solver, status="failed", reason=str(exc))
        else:
            folder.write_progress(iterations, solver, status="interrupted")

    try:
        first = model.groups[0][0].channel
        if say is not None:
            say(describe_grid(model.grid_choice, (first.cells_y, first.cells_z)))
        solver, err = choose_tolerance(model, x0, accuracy, say)
        solver["grid"] = model.grid_choice
        base_values = model.predict([x0])[0]
    except BaseException as exc:
        kept(exc)
        raise
    h_rel = relative_steps(err["time"], base_values)
    if jacobian_kind == "sensitivities":
        solver["jacobian"] = ("forward sensitivities, PETSc TS cn with -ts_adapt_type basic "
                              "at the fit's rtol and atol (BDF has none)")
    else:
        solver["fd_relative_step"] = h_rel

    def residuals(x):
        return (model.predict([x])[0] - values) / sigmas

    def jacobian(x):
        if jacobian_kind == "sensitivities":
            f0 = model.predict([x])[0]
            jac = model.derivatives(x) / sigmas[:, None]
        else:
            f0, jac = differences(x)
        r = (f0 - values) / sigmas
        iterations.append({"iteration": len(iterations) + 1,
                           **{n: float(v) for n, v in zip(model.names, x)},
                           "chi2": float(r @ r), "runs": model.runs + model.replayed,
                           "seconds": round(time.perf_counter() - started, 3)})
        if say is not None:
            shown = ", ".join(f"{n} = {v:.6g}" for n, v in zip(model.names, x))
            say(f"  iteration {len(iterations)}: chi2 = {r @ r:.6g}, {shown}: elapsed "
                f"{duration(time.perf_counter() - started)}")
        if folder is not None:
            folder.write_progress(iterations, solver, status="running")
        return jac

    def differences(x):
        steps = np.array([h_rel * max(abs(v), 1e-12) for v in x])
        # forward, or backward where the forward step leaves the bounds
        steps = np.where(x + steps <= upper, steps, -steps)
        shifted = [x + np.eye(len(x))[j] * steps[j] for j in range(len(x))]
        f0, *fs = model.predict([x, *shifted])
        jac = np.column_stack([(f - f0) / s for f, s in zip(fs, steps)]) / sigmas[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = [float(np.nanmax(np.abs(f - f0) / err["time"])) for f in fs]
        signal.append(min(ratios))
        return f0, jac

    try:
        result = least_squares(residuals, x0, jac=jacobian, bounds=(lower, upper),
                               method="trf", x_scale=np.abs(x0), max_nfev=max_evaluations,
                               ftol=1e-8, xtol=1e-5, gtol=1e-8)
    except BaseException as exc:
        kept(exc)
        raise
    if jacobian_kind != "sensitivities":
        solver["fd_step_change_over_solver_error_min"] = min(signal) if signal else None
    model_values = model.predict([result.x])[0]
    verdicts = [r["verdict"] for r in model.runs_at([result.x])[0]]
    fitted = summarise(result, model, data, model_values, inputs, solver, iterations, verdicts)
    if folder is not None:
        folder.write_final(fitted, data)
        fitted.out = folder.path
    if say is not None:
        say(f"fit: {result.message.rstrip('.')}; {len(iterations)} iterations, "
            f"{model.runs} runs, {duration(time.perf_counter() - started)}")
    return fitted


def _inputs_record(data, model, x0, lower, upper, overrides, scene, max_evaluations) -> dict:
    """What a resumed fit must share with the interrupted one."""
    config = model.groups[0][0]
    return {"data": {"path": data.path, "sha256": data.sha256, "layout": data.layout,
                     "units": data.units, "points": len(data.points),
                     "weighted": data.weighted},
            "params": list(model.names), "start": x0.tolist(),
            "bounds": [lower.tolist(), upper.tolist()],
            "scene": None if scene is None else str(scene),
            "settings": {k: (list(v) if isinstance(v, tuple) else v)
                         for k, v in sorted(overrides.items()) if v is not None},
            "backend": config.numerics.backend, "t_end": config.output.t_end,
            "grids": [{"theta": c.inclination.angle, "width": c.channel.width,
                       "depth": c.channel.H, "cells": [c.channel.cells_y, c.channel.cells_z],
                       "layer": c.channel.layer} for c, _, _ in model.groups],
            "max_evaluations": max_evaluations}


def _api_command(data, params, bounds, start, units, out, overrides) -> list[str]:
    words = ["problems.granular.fit", repr(str(data) if not hasattr(data, "points")
                                          else data.path), f"params={tuple(params)!r}"]
    for name, value in (("bounds", bounds), ("start", start), ("units", units), ("out", out)):
        if value not in (None, {}, "model"):
            words.append(f"{name}={value!r}" if name != "out" else f"out={str(value)!r}")
    words += [f"{k}={v!r}" for k, v in overrides.items() if v is not None]
    return words
