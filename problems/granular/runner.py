"""One run of the channel model at one angle: output times, the solve, the
verdict on flow and steady state, and the output files."""
from __future__ import annotations

import math
import platform
import sys
from dataclasses import dataclass

import numpy as np

import mol

from .channel import GranularChannel
from .channel_dae import GranularChannelDAE
from .column import GranularColumn
from .inclination import AngleRamp
from .outputs import _jsonable
from .params import (DEFAULT_BACKEND, TIME_UNIT_S, VELOCITY_UNIT_M_S, ChannelParams,
                     default_tolerances)

#: Output times the paper's figures need (t in sqrt(d/g)).
KEY_TIMES = (0.5, 1, 2, 3, 5, 7.5, 10, 15, 20, 30, 40, 60, 80, 100, 125, 150, 175, 200)
#: Extra output times per run for smooth plots.
DENSE_POINTS = 120
#: A run counts as steady when Vs and Q changed by less than this (relative)
#: over the last fifth of the run.
STEADY_REL_CHANGE = 2e-3


def output_times(t_end: float) -> np.ndarray:
    """0, the key times up to ``t_end``, a log-spaced dense set, and ``t_end``."""
    dense = np.geomspace(min(0.05, t_end / 10), t_end, DENSE_POINTS)
    t = np.concatenate([[0.0], [k for k in KEY_TIMES if k <= t_end], dense, [t_end]])
    return np.unique(np.round(t, 12))


class Progress:
    """tqdm progress bar over simulated time (an observer of the solve)."""

    def __init__(self, t_end: float, label: str, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=t_end, desc=label, unit="t", disable=not enabled,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| t={n:.3g}/{total:g} [{elapsed}<{remaining}]",
                        file=sys.stderr)
        self.t = 0.0

    def on_step(self, t: float) -> None:
        self.bar.update(t - self.t)
        self.t = t

    def close(self) -> None:
        self.bar.close()


@dataclass
class RunResult:
    params: ChannelParams
    system: GranularChannel | GranularChannelDAE
    solution: mol.Solution
    verdict: str
    schedule: tuple = ()
    t_steady: float | None = None


def verdict(params: ChannelParams, system: GranularChannel, sol: mol.Solution) -> str:
    """What the run shows: no flow, steady, still evolving, or no steady state."""
    if params.below_threshold:
        return ("no flow develops: tan(theta) <= mu_s; the surface velocity stays at the "
                f"creep level set by the regularisation (max Vs = {np.max(sol['Vs']):.2e})")
    if not params.has_steady_state:
        zacc = params.width * (math.tan(params.theta) - params.mu_2) / params.mu_w if params.mu_w else math.inf
        return ("no steady state exists: tan(theta) > mu_2, the layer z < "
                f"{zacc:.3g} d keeps accelerating")
    t, vs, q = sol.t, sol["Vs"], sol["Q"]
    if t[-1] <= 0 or vs[-1] <= system.flow_threshold:
        return "no flow reached"
    j = int(np.searchsorted(t, 0.8 * t[-1]))
    change = max(abs(vs[-1] - vs[j]) / vs[-1], abs(q[-1] - q[j]) / q[-1])
    if change < STEADY_REL_CHANGE:
        return (f"steady state reached: Vs and Q changed by {change:.1e} over "
                f"t in [{t[j]:.3g}, {t[-1]:.3g}]")
    return f"still evolving at t = {t[-1]:.3g}: Vs or Q changed by {change:.1e} over the last fifth"


def run(params: ChannelParams, *, backend: str = DEFAULT_BACKEND, rtol: float | None = None,
        atol: float | None = None, t_end: float = 200.0, options: dict | None = None,
        progress: bool = False, times=None, form: str | None = None,
        schedule=(), stop_steady: tuple[float, float] | None = None,
        observables=None, reduce: bool = True, observers=(), ramp=(),
        first_system=None) -> RunResult:
    """Integrate the channel from rest and return solution and verdict.

    ``form`` is ``"ode"`` (wall-face velocities from the closure inside the
    RHS) or ``"dae"`` (wall-face velocities as algebraic unknowns, for IDA
    and PETSc); the default is ``"ode"`` (:func:`default_form`).
    ``schedule``: ``((t1, angle1), ...)``, the inclination jumps to
    ``angle_k`` (degrees) at ``t_k``; each jump restarts the integration from
    the state reached (:func:`mol.solve_piecewise`).  The depth (if not
    given) is then the default depth of the steepest angle, for every
    segment.  ``stop_steady = (rel_rate, window)`` stops the run once Vs and
    Q change at relative rates below ``rel_rate`` per time unit over the last
    ``window`` (:class:`mol.SteadyStop`).  ``observables``: the names to
    compute and keep (``None``: all; ``Vs`` and ``Q`` always).  ``reduce``:
    build the 1-D column when the walls carry no friction (``mu_w = 0``);
    ``False`` keeps the 2-D grid (to check the reduction).  ``observers`` are
    passed on to the solve (e.g. an output writer).  ``ramp``: ``((t1,
    angle1), ...)``, the inclination goes linearly from ``params.angle_deg``
    at t = 0 through ``angle_k`` at ``t_k`` and stays at the last one
    (:class:`~problems.granular.inclination.AngleRamp`); the solve restarts
    at each knot.  ``schedule`` and ``ramp`` exclude each other.
    ``first_system``: the system of the first segment when the caller has
    already built it with :func:`build_system` from the same arguments (the
    CLI builds it for its output writer); ignored with a ramp, whose system
    carries theta(t)."""
    if rtol is None or atol is None:        # the backend's own defaults
        r, a = default_tolerances(backend, form or default_form(backend))
        rtol = r if rtol is None else rtol
        atol = a if atol is None else atol
    form = form or default_form(backend)
    if form not in FORMS:
        raise ValueError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
    if schedule and ramp:
        raise ValueError("an inclination schedule has steps or a ramp, not both")

    def build(p, theta_of_t=None):
        return build_system(p, form, observables=observables, reduce=reduce, ramp=theta_of_t)

    times = output_times(t_end) if times is None else np.asarray(times, float)
    changes = schedule or ramp
    angles = [params.angle_deg] + [a for _, a in changes]
    params = with_schedule_depth(params, changes)
    stops = [float(t) for t, _ in changes if t < times[-1]] + [float(times[-1])]
    if ramp:
        theta_of_t = AngleRamp([(0.0, params.angle_deg), *ramp])
        system = build(params, theta_of_t)
        segments = [(system, t) for t in stops]
    else:
        segments = [(first_system if k == 0 and first_system is not None
                     else build(params.with_(angle_deg=a)), t)
                    for k, (a, t) in enumerate(zip(angles, stops))]
    times = np.unique(np.concatenate([times, stops]))
    bar = Progress(float(times[-1]), f"theta={params.angle_deg:g}", progress)
    stopper = mol.SteadyStop(("Vs", "Q"), *stop_steady) if stop_steady else None
    try:
        sol = mol.solve_piecewise(segments, times, method=backend, rtol=rtol, atol=atol,
                                  observers=[bar] + ([stopper] if stopper else []) + list(observers),
                                  **(options or {}))
    finally:
        bar.close()
    reached = min(int(np.searchsorted(stops, sol.t[-1])), len(segments) - 1)
    if ramp:
        final = params.with_(angle_deg=theta_of_t.degrees(float(sol.t[-1])))
        t_below = theta_of_t.last_fall_below(math.degrees(math.atan(params.mu_s)),
                                             float(sol.t[-1]))
    else:
        final = params.with_(angle_deg=angles[reached])
        t_below = stops[reached - 1] if reached > 0 else None
    system = segments[reached][0]
    said = verdict(final, system, sol)
    flowed = any(not params.with_(angle_deg=a).below_threshold for a in angles)
    if flowed and final.below_threshold and t_below is not None:
        said = stopping_verdict(final, t_below, system, sol,
                                cause="theta(t) fell to the threshold" if ramp else None)
    if stopper is not None and stopper.t_steady is not None:
        said = (f"steady state reached at t = {stopper.t_steady:.4g}: Vs and Q changed at "
                f"relative rates below {stopper.rel_rate:g} per time unit over the last "
                f"{stopper.window:g}; the run stopped there")
    return RunResult(final, system, sol, said, tuple(schedule),
                     stopper.t_steady if stopper is not None else None)


def stopping_verdict(params: ChannelParams, t_step: float, system, sol,
                     cause: str | None = None) -> str:
    """After a step down below the threshold: when the flow stopped (Vs back
    at the creep level), or that it has not yet."""
    after = np.flatnonzero((sol.t > t_step) & (sol["Vs"] <= system.flow_threshold))
    if after.size:
        t_stop = float(sol.t[after[0]])
        cause = cause or f"the step to {params.angle_deg:g} deg"
        return (f"the flow stopped at t = {t_stop:.4g} ({t_stop - t_step:.4g} after {cause} at "
                f"t = {t_step:.4g}; below the threshold tan(theta) <= mu_s)")
    return (f"the flow has not stopped by t = {sol.t[-1]:.4g} after the step to "
            f"{params.angle_deg:g} deg (below the threshold): Vs = {sol['Vs'][-1]:.3g}")


FORMS = ("ode", "dae")


def with_schedule_depth(params: ChannelParams, changes) -> ChannelParams:
    """With a schedule or ramp ``((t, degrees), ...)`` and no explicit depth:
    the default depth of the steepest angle, for the whole run."""
    if not changes or params.depth is not None:
        return params
    angles = [params.angle_deg] + [a for _, a in changes]
    return params.with_(depth=max(params.with_(angle_deg=a).H for a in angles))


def build_system(params: ChannelParams, form: str = "ode", *, observables=None,
                 reduce: bool = True, ramp=None):
    """The smallest system that represents the scene: the 1-D column when the
    walls carry no friction and ``reduce`` is set (there is nothing algebraic
    then, so ``form`` does not apply), else the 2-D channel in ``form``."""
    if reduce and params.mu_w == 0:
        return GranularColumn(params, observables=observables, ramp=ramp)
    build = GranularChannelDAE if form == "dae" else GranularChannel
    return build(params, observables=observables, ramp=ramp)


def default_form(backend: str) -> str:
    """Every backend integrates the ODE form unless asked for the DAE form.
    With the compiled wall closure and the band LU, the ODE form under IDA
    is 1.9 times faster than the DAE form on the 0.5 d grid at the same error, and finishes at every rtol from
    1e-3 to 1e-8 where the DAE form fails at 1e-3 to 1e-5 (README "DAE
    form")."""
    return "ode"


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "scikit-sundae", "matplotlib", "tqdm", "petsc", "petsc4py"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def run_header(system, *, backend: str, rtol: float, atol: float, command: list[str]) -> dict:
    """What ``run.json`` records before the first step: how the run is set up."""
    return {
        "command": command, "backend": backend, "rtol": rtol, "atol": atol,
        "form": "dae" if isinstance(system, GranularChannelDAE) else "ode",
        "build": build_name(system), "system": _jsonable(system.describe()),
        "observables": list(system.observable_names), "versions": _versions(),
        "units": {"length": "d", "time": "sqrt(d/g)", "velocity": "sqrt(g d)",
                  "time_unit_s": TIME_UNIT_S, "velocity_unit_m_s": VELOCITY_UNIT_M_S},
    }


def run_record(result: RunResult) -> dict:
    """What ``run.json`` adds at the end: the outcome, the verdict, the counters."""
    sol = result.solution
    return {
        "state": "finished" if sol.success else "failed",
        "integrated": True, "backend_options": _jsonable(sol.options),
        "success": sol.success, "status": sol.status, "message": sol.message,
        "t_reached": float(sol.t[-1]), "t_fail": sol.t_fail, "last_step": sol.last_step,
        "verdict": result.verdict, "t_steady": result.t_steady, "stats": sol.stats.as_dict(),
        "angle_schedule": [[t, a] for t, a in result.schedule],
        "system": _jsonable(result.system.describe()),
        "backend_info": _jsonable(sol.info), "wall_time_s": sol.stats.wall_time,
    }


def build_name(system) -> str:
    """``column`` (1-D, no wall friction), ``half channel`` or ``full channel``."""
    if isinstance(system, GranularColumn):
        return "column"
    return "full channel" if system.params.full_channel else "half channel"
