"""The model side of a fit: the channel's runs at a parameter vector, on one
fixed grid, evaluated through an executor and remembered.

Units: angles in degrees, lengths in d, times in sqrt(d/g), Vs in sqrt(g d),
Q in d sqrt(g d).

One run per (theta, W) group of the data (:meth:`.fit_data.FitData.groups`):
the grid (depth, flowing layer, cells) is fixed once for the whole fit, at
the deepest flowing layer any parameter vector within the bounds can give,
so that a change of a parameter never changes the cells (the default depth
and the graded grid's layer follow mu_s and mu_w, and a grid that moved
with them would make the model discontinuous in its parameters).  The
steady stop is off: every run goes to ``t_end``, whose Q is the steady flow
rate (the run's verdict says whether it was steady there)."""
from __future__ import annotations

import dataclasses
import itertools
import json
import math
import time
from pathlib import Path

import numpy as np

from ..app.error_model import COARSENING, LOOSENING, atol_of, estimate, loose_atol
from ..model.params import default_depth, flowing_depth_estimate, flowing_layer_depth

#: The parameters a fit can estimate (names as in :class:`ChannelParams`).
FITTABLE = ("mu_w", "mu_s", "mu_2", "I0")
#: Evaluations log, one JSON object per run (the fit's ``--resume`` replays it).
EVALUATIONS_NAME = "evaluations.jsonl"
#: The ``refine`` of a sensitivity run in the cache and the log (its runs are
#: on the fit's grid; the word keeps them apart from the model's runs).
SENSITIVITY_KEY = "sensitivities"


def evaluate_run(task):
    """One run of the channel (``task``: a checked :class:`RunConfig` with its
    channel set and its output times, and the times to report): ``{"Vs",
    "Q"}`` at those times, the verdict, the steps and the seconds.  A
    module-level function, so that a process pool can pickle it."""
    from ..app.runner import run

    config, times = task
    start = time.perf_counter()
    result = run(config)
    sol = result.solution
    times = np.asarray(times, float)
    if sol is None:         # answered at rest without integrating (below the threshold)
        values = {k: [0.0] * times.size for k in ("Vs", "Q")}
        return {**values, "verdict": result.verdict, "success": True, "steps": 0,
                "seconds": time.perf_counter() - start, "message": ""}
    t = np.asarray(sol.t, float)
    values = {k: np.interp(times, t, np.asarray(sol[k], float)).tolist() for k in ("Vs", "Q")}
    reached = bool(sol.success) and bool(t[-1] >= times[-1] - 1e-9 * max(1.0, times[-1]))
    return {**values, "verdict": result.verdict, "success": reached,
            "steps": int(getattr(sol.stats, "n_steps", 0) or 0),
            "seconds": time.perf_counter() - start, "message": str(sol.message)}


def map_runs(executor, fn, items) -> list:
    """``fn`` over ``items``: one :class:`~..app.executor.Outcome` per item,
    in order.  Without an executor in this process, one after the other (an
    exception of ``fn`` is that run's ``failed`` outcome); else through
    :func:`~..app.executor.run_all` (any :class:`concurrent.futures.Executor`:
    the local pool, dask's or mpi4py.futures'; ``fn`` is a module-level
    function, so that each can pickle it), where a run whose worker was lost
    is tried once more, alone, before it is ``failed``."""
    from ..app.executor import Outcome, describe_exception, run_all

    if executor is not None:
        return run_all(executor, fn, items)
    outcomes = []
    for index, item in enumerate(items):
        outcome = Outcome(index, item, attempts=1)
        try:
            outcome.value, outcome.status = fn(item), "done"
        except Exception as exc:        # noqa: BLE001 - the run's own answer, as on a pool
            outcome.status, outcome.reason = "failed", describe_exception(exc)
        outcomes.append(outcome)
    return outcomes


def fixed_channel(channel, theta: float, bounds: dict, depth_given: bool):
    """The channel at ``theta`` with its depth and graded layer fixed at the
    deepest flowing-depth estimate over the corners of ``bounds`` (name ->
    (low, high) of the fitted parameters; module docstring)."""
    corners = itertools.product(*[bounds.get(k, (getattr(channel, k),) * 2)
                                  for k in ("mu_s", "mu_w")])
    zc = max(flowing_depth_estimate(theta, channel.width, mu_s, mu_w) for mu_s, mu_w in corners)
    changes = {}
    if not depth_given:
        changes["depth"] = max(default_depth(theta, channel.width, mu_s, mu_w)
                               for mu_s, mu_w in itertools.product(
                                   *[bounds.get(k, (getattr(channel, k),) * 2)
                                     for k in ("mu_s", "mu_w")]))
    fixed = channel.with_(**changes)
    if fixed.graded and fixed.layer is None:
        fixed = fixed.with_(layer=flowing_layer_depth(zc, fixed.H))
    return fixed


class FitModel:
    """The model values at the data's points for a parameter vector ``x``
    (in the order of ``names``), with every run remembered by (group, x,
    tolerances, refinement): a point is never run twice, and a log
    replayed (:meth:`load_log`) answers the runs it holds without running
    them.  ``groups``: per data group its checked configuration (channel
    fixed, :func:`fixed_channel`), its output times and, per data point of
    the group, (point index, observable, time index)."""

    def __init__(self, data, names, groups, rtol: float, atol: float, executor=None,
                 log_path: Path | None = None) -> None:
        self.data, self.names, self.groups = data, tuple(names), groups
        self.rtol, self.atol = rtol, atol
        self.executor = executor
        self.log_path = log_path
        self.cache: dict = {}
        self.grid_choice: dict | None = None     # how the grid was chosen (fit_grid)
        self.runs = 0               # runs made by this process
        self.replayed = 0           # runs answered from a replayed log

    # ------------------------------------------------------------- runs
    def _key(self, group: int, x, rtol, atol, refine) -> str:
        return json.dumps([group, [float(v) for v in x], rtol, atol, refine])

    def _task(self, group: int, x, rtol, atol, refine):
        config, times, _ = self.groups[group]
        channel = config.channel.with_(**dict(zip(self.names, map(float, x))))
        if refine != 1:
            channel = channel.refined(refine)
        run = dataclasses.replace(config.with_channel(channel),
                                  numerics=dataclasses.replace(config.numerics, rtol=rtol,
                                                               atol=atol))
        return run, times

    def runs_at(self, xs, rtol=None, atol=None, refine=1.0, kind="model") -> list[list[dict]]:
        """Every group's run at each vector of ``xs``, all of them not yet
        known in one batch through the executor: ``[x][group] -> run``."""
        rtol = self.rtol if rtol is None else rtol
        atol = self.atol if atol is None else atol
        wanted = [(g, tuple(map(float, x))) for x in xs for g in range(len(self.groups))]
        missing = []
        for g, x in wanted:
            key = self._key(g, x, rtol, atol, refine)
            if key not in self.cache and key not in [k for k, *_ in missing]:
                missing.append((key, g, x))
        if missing:
            outcomes = map_runs(self.executor, evaluate_run,
                                [self._task(g, x, rtol, atol, refine) for _, g, x in missing])
            self._remember(kind, missing, outcomes, rtol, atol, refine)
        n = len(self.groups)
        flat = [self.cache[self._key(g, x, rtol, atol, refine)] for g, x in wanted]
        return [flat[i * n:(i + 1) * n] for i in range(len(xs))]

    def _remember(self, kind, missing, outcomes, rtol, atol, refine, describe=None) -> None:
        """Every run of ``missing`` (``(key, group, x)`` each, with its
        executor outcome in ``outcomes``) that answered is remembered and
        logged, then the first failure is raised (:class:`FitRunLost` for a
        worker lost, :class:`FitRunFailed` for a run's own failure or one
        short of ``t_end``), named by ``describe(group, x)`` (default
        :meth:`describe_run`): a ``--resume`` replays what answered."""
        failed = []
        for (key, g, x), outcome in zip(missing, outcomes):
            if not outcome.ok:
                failed.append((g, x, outcome.reason,
                               FitRunLost if outcome.lost else FitRunFailed))
                continue
            out = outcome.value
            self.runs += 1
            self.cache[key] = out
            self._log(kind, g, x, rtol, atol, refine, out)
            if not out["success"]:
                failed.append((g, x, f"it did not reach t_end: {out['message']}",
                               FitRunFailed))
        if failed:
            g, x, reason, kind_of = failed[0]
            raise kind_of(f"{(describe or self.describe_run)(g, x)} failed: {reason}")

    def describe_run(self, group: int, x) -> str:
        """The run of data group ``group`` at the vector ``x`` in words: its
        angle (degrees), its width (d) when the data give one, and the
        fitted parameters."""
        theta, width = self.data.groups()[group]
        where = f"theta = {theta:g} deg" + ("" if width is None else f", W = {width:g} d")
        shown = ", ".join(f"{n} = {float(v):.6g}" for n, v in zip(self.names, x))
        return f"the run at {where} with {shown}"

    def values(self, runs) -> np.ndarray:
        """The model at every data point from one vector's runs (model units)."""
        out = np.empty(len(self.data.points))
        for g, (_, _, where) in enumerate(self.groups):
            for index, observable, j in where:
                out[index] = runs[g][observable][j]
        return out

    def predict(self, xs, **kw) -> list[np.ndarray]:
        return [self.values(r) for r in self.runs_at(xs, **kw)]

    def derivatives(self, x) -> np.ndarray:
        """d(model)/dp at every data point for the vector ``x``, shape
        ``(points, parameters)`` (model units per unit of each parameter),
        from one sensitivity run per group (:mod:`.fit_sensitivity`), all of
        them not yet known in one batch through the executor."""
        from .fit_sensitivity import evaluate_sensitivity_run

        x = tuple(map(float, x))
        keys = [self._key(g, x, self.rtol, self.atol, SENSITIVITY_KEY)
                for g in range(len(self.groups))]
        missing = [g for g, k in enumerate(keys) if k not in self.cache]
        if missing:
            tasks = []
            for g in missing:
                config, times = self._task(g, x, self.rtol, self.atol, 1.0)
                tasks.append((config, times, self.names))
            outcomes = map_runs(self.executor, evaluate_sensitivity_run, tasks)
            self._remember("sensitivity", [(keys[g], g, x) for g in missing], outcomes,
                           self.rtol, self.atol, SENSITIVITY_KEY,
                           describe=lambda g, x: "the sensitivity "
                           + self.describe_run(g, x).removeprefix("the "))
        jac = np.empty((len(self.data.points), len(self.names)))
        for g, (_, _, where) in enumerate(self.groups):
            run = self.cache[keys[g]]
            for index, observable, j in where:
                jac[index] = run["d" + observable][j]
        return jac

    # -------------------------------------------------------------- log
    def _log(self, kind, group, x, rtol, atol, refine, out) -> None:
        if self.log_path is None:
            return
        theta, width = self.data.groups()[group]
        record = {"kind": kind, "group": group, "theta": theta, "W": width,
                  "x": dict(zip(self.names, x)), "rtol": rtol, "atol": atol, "refine": refine,
                  **{k: out[k] for k in ("verdict", "success", "steps", "Vs", "Q", "dVs", "dQ")
                     if k in out},
                  "seconds": round(out["seconds"], 4)}
        with open(self.log_path, "a") as fh:
            fh.write(json.dumps(record) + "\n")

    def load_log(self, path: Path) -> int:
        """Remember the runs of an earlier fit's log (same data and options,
        checked by the caller); returns how many."""
        count = 0
        for line in Path(path).read_text().splitlines():
            try:
                r = json.loads(line)
            except ValueError:      # a line cut short by the interruption
                continue
            x = tuple(float(r["x"][k]) for k in self.names)
            key = self._key(r["group"], x, r["rtol"], r["atol"], r["refine"])
            self.cache[key] = {**r, "message": "", "seconds": r.get("seconds", 0.0)}
            count += 1
        self.replayed = count
        return count

    # ---------------------------------------------------- solver error
    def solver_error(self, x) -> dict:
        """The solver's error at every data point for the vector ``x``, by
        the run error estimate's own rule (:func:`.error_model.estimate`):
        the time part from a rerun at LOOSENING times rtol (its upper end,
        ``|f - f_loose|``: the error at the looser tolerance, so an upper
        bound at the run's own), the space part from the grid coarsened by
        COARSENING (how far the discrete model is from the PDE; the fit is
        of the discrete model).  Absolute values in model units per point;
        NaN where a part could not be run."""
        base = self.runs_at([x])[0]
        loose = self.runs_at([x], rtol=self.rtol * LOOSENING, atol=loose_atol(self.atol),
                             kind="error-time")[0]
        try:
            coarse = self.runs_at([x], refine=1 / COARSENING, kind="error-space")[0]
        except FitRunLost:
            raise
        except (ValueError, FitRunFailed):      # a grid too small to coarsen
            coarse = None
        time_err = np.full(len(self.data.points), np.nan)
        space_err = np.full(len(self.data.points), np.nan)
        for g, (_, times, where) in enumerate(self.groups):
            # the estimate is relative and nan at t = 0; t = 0 is the state at rest: no error
            est = estimate({k: np.asarray(base[g][k]) for k in ("Vs", "Q")},
                           None if coarse is None else {k: np.asarray(coarse[g][k])
                                                        for k in ("Vs", "Q")},
                           {k: np.asarray(loose[g][k]) for k in ("Vs", "Q")}, times)
            for index, observable, j in where:
                f = abs(base[g][observable][j])
                e = est[observable]
                time_err[index] = np.nan_to_num(e["time_high"][j]) * f
                space_err[index] = e["space_high"][j] * f if coarse is not None else np.nan
        return {"time": time_err, "space": space_err}

    def tighten(self, factor: float = 10.0) -> None:
        """rtol (and atol, by the error model's rule) ``factor`` times tighter."""
        self.rtol /= factor
        self.atol = min(self.atol, atol_of(self.rtol))


class FitRunFailed(RuntimeError):
    """A run of the fit did not reach its end time, or raised; the message
    names the run (:meth:`FitModel.describe_run`) and the reason."""


class FitRunLost(FitRunFailed):
    """A run of the fit whose worker was lost on each of its attempts
    (:func:`~..app.executor.run_all`: once, then once more alone)."""


def relative_steps(time_error, values, low: float = 1e-6, high: float = 1e-2) -> float:
    """The finite-difference step relative to each parameter (docs/fit.md
    "The Jacobian"): ``2 sqrt(e)``, ``e`` the largest relative solver error
    over the data points, within [``low``, ``high``].  For a forward
    difference the error of a derivative is about ``h |f''| / 2 + 2 e |f| /
    h``; with curvature on the scale of the parameter itself (``|f''| ~ |f|
    / x^2``) it is smallest at ``h = 2 sqrt(e) x``, where the change of f
    (``~ 2 sqrt(e) f``) is ``2 / sqrt(e)`` times the solver's error and the
    derivative is good to about ``2 sqrt(e)`` relative."""
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(np.asarray(time_error, float)) / np.abs(np.asarray(values, float))
    rel = rel[np.isfinite(rel)]
    e = float(np.max(rel)) if rel.size else 0.0
    return float(min(max(2.0 * math.sqrt(e), low), high))
