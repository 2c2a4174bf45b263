"""One run of the channel model at one angle: output times, the solve, the
verdict on flow and steady state, and the output files."""
from __future__ import annotations

import csv
import json
import math
import platform
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mol

from .channel import GranularChannel
from .channel_dae import GranularChannelDAE
from .params import TIME_UNIT_S, VELOCITY_UNIT_M_S, ChannelParams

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


def run(params: ChannelParams, *, backend: str = "cvode", rtol: float = 1e-6,
        atol: float = 1e-10, t_end: float = 200.0, options: dict | None = None,
        progress: bool = False, times=None, form: str | None = None,
        schedule=(), stop_steady: tuple[float, float] | None = None) -> RunResult:
    """Integrate the channel from rest and return solution and verdict.

    ``form`` is ``"ode"`` (wall-face velocities from the closure inside the
    RHS) or ``"dae"`` (wall-face velocities as algebraic unknowns); the
    default is ``"dae"`` for IDA and ``"ode"`` for every other backend.
    ``schedule``: ``((t1, angle1), ...)``, the inclination jumps to
    ``angle_k`` (degrees) at ``t_k``; each jump restarts the integration from
    the state reached (:func:`mol.solve_piecewise`).  The depth (if not
    given) is then the default depth of the steepest angle, for every
    segment.  ``stop_steady = (rel_rate, window)`` stops the run once Vs and
    Q change at relative rates below ``rel_rate`` per time unit over the last
    ``window`` (:class:`mol.SteadyStop`)."""
    form = form or default_form(backend)
    if form not in FORMS:
        raise ValueError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
    build = GranularChannelDAE if form == "dae" else GranularChannel
    times = output_times(t_end) if times is None else np.asarray(times, float)
    angles = [params.angle_deg] + [a for _, a in schedule]
    if schedule and params.depth is None:
        params = params.with_(depth=max(params.with_(angle_deg=a).H for a in angles))
    stops = [float(t) for t, _ in schedule if t < times[-1]] + [float(times[-1])]
    segments = [(build(params.with_(angle_deg=a)), t) for a, t in zip(angles, stops)]
    times = np.unique(np.concatenate([times, stops]))
    bar = Progress(float(times[-1]), f"theta={params.angle_deg:g}", progress)
    stopper = mol.SteadyStop(("Vs", "Q"), *stop_steady) if stop_steady else None
    try:
        sol = mol.solve_piecewise(segments, times, method=backend, rtol=rtol, atol=atol,
                                  observers=[bar] + ([stopper] if stopper else []),
                                  **(options or {}))
    finally:
        bar.close()
    final = params.with_(angle_deg=angles[len(segments) - 1])
    system = segments[-1][0]
    said = verdict(final, system, sol)
    if len(segments) > 1 and final.below_threshold:
        said = stopping_verdict(final, stops[-2], system, sol)
    if stopper is not None and stopper.t_steady is not None:
        said = (f"steady state reached at t = {stopper.t_steady:.4g}: Vs and Q changed at "
                f"relative rates below {stopper.rel_rate:g} per time unit over the last "
                f"{stopper.window:g}; the run stopped there")
    return RunResult(final, system, sol, said, tuple(schedule))


def stopping_verdict(params: ChannelParams, t_step: float, system, sol) -> str:
    """After a step down below the threshold: when the flow stopped (Vs back
    at the creep level), or that it has not yet."""
    after = np.flatnonzero((sol.t > t_step) & (sol["Vs"] <= system.flow_threshold))
    if after.size:
        t_stop = float(sol.t[after[0]])
        return (f"the flow stopped at t = {t_stop:.4g} ({t_stop - t_step:.4g} after the step to "
                f"{params.angle_deg:g} deg, below the threshold tan(theta) <= mu_s)")
    return (f"the flow has not stopped by t = {sol.t[-1]:.4g} after the step to "
            f"{params.angle_deg:g} deg (below the threshold): Vs = {sol['Vs'][-1]:.3g}")


FORMS = ("ode", "dae")


def default_form(backend: str) -> str:
    """IDA integrates the DAE form by default, every other backend the ODE."""
    return "dae" if backend == "ida" else "ode"


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "scikit-sundae", "matplotlib", "tqdm", "petsc", "petsc4py"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def write_outputs(result: RunResult, out: Path, *, backend: str, rtol: float, atol: float,
                  command: list[str], plots: bool = True) -> None:
    """timeseries.csv, profiles.csv/.npz, run.json and the PNG plots into ``out``."""
    sol, system = result.solution, result.system
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "timeseries.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["t", "Vs", "Q", "h", "lambda"])
        for j, t in enumerate(sol.t):
            wr.writerow([f"{t:.10g}"] + [f"{sol[k][j]:.10g}" for k in ("Vs", "Q", "h", "lambda")])
    z = system.grid.z_centres
    np.savez_compressed(out / "profiles.npz", t=sol.t, z=z, V_wall=sol["V_wall"],
                        V_centre=sol["V_centre"], y=system.grid.y_centres,
                        z_front=sol["z_front"])
    with open(out / "profiles.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["t", "z", "V_wall", "V_centre"])
        for j, t in enumerate(sol.t):
            for k in range(z.size):
                wr.writerow([f"{t:.10g}", f"{z[k]:.10g}", f"{sol['V_wall'][j, k]:.10g}",
                             f"{sol['V_centre'][j, k]:.10g}"])
    record = {
        "command": command, "backend": backend, "backend_options": _jsonable(sol.options),
        "form": "dae" if isinstance(system, GranularChannelDAE) else "ode",
        "rtol": rtol, "atol": atol, "system": _jsonable(system.describe()),
        "success": sol.success, "status": sol.status, "message": sol.message,
        "t_reached": float(sol.t[-1]), "t_fail": sol.t_fail, "last_step": sol.last_step,
        "verdict": result.verdict, "stats": sol.stats.as_dict(),
        "angle_schedule": [[t, a] for t, a in result.schedule],
        "backend_info": _jsonable(sol.info),
        "wall_time_s": sol.stats.wall_time, "versions": _versions(),
        "units": {"length": "d", "time": "sqrt(d/g)", "velocity": "sqrt(g d)",
                  "time_unit_s": TIME_UNIT_S, "velocity_unit_m_s": VELOCITY_UNIT_M_S},
    }
    (out / "run.json").write_text(json.dumps(record, indent=2, allow_nan=False, default=str) + "\n")
    if plots:
        from .plots import plot_run

        plot_run(sol, z, out, result.params.angle_deg)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else str(v)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
