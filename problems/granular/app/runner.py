"""One run of the channel model at one angle: output times, the solve, the
verdict on flow and steady state, and the output files."""
from __future__ import annotations

import math
import platform
import sys
from dataclasses import dataclass

import numpy as np

import mol

from ..model.channel import GranularChannel
from ..model.channel_dae import GranularChannelDAE
from ..model.column import GranularColumn
from .config import RunConfig
from ..model.inclination import initial_theta, segments
from .outputs import _jsonable
from ..model.params import TIME_UNIT_S, VELOCITY_UNIT_M_S, ChannelParams

#: Output times the paper's figures need (t in sqrt(d/g)).
KEY_TIMES = (0.5, 1, 2, 3, 5, 7.5, 10, 15, 20, 30, 40, 60, 80, 100, 125, 150, 175, 200)
#: Extra output times per run for smooth plots.
DENSE_POINTS = 120
#: After the inclination falls below the threshold, outputs this far apart
#: (sqrt(d/g)), at most this many: the time the flow stops is resolved to it.
STOP_SPACING = 0.1
STOP_OUTPUTS = 3000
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
class RunOutputs:
    """What a run's ``run.nc`` is built from (:func:`.run_cf.dataset`): the
    output times ``t`` (sqrt(d/g)), the observables (and end series) at
    them, the grid, the fields ``V(y, z)`` kept at ``field_t``, and the
    record ``run.json`` holds."""

    t: np.ndarray
    arrays: dict
    grid: object
    field_t: np.ndarray
    fields: list
    record: dict


@dataclass
class RunResult:
    """How a run ended: the channel at its last angle, the last segment's
    system, the solution (``None`` when the run was answered without
    integrating, below the threshold: ``integrated`` false, the rest state
    at ``times``), the verdict, the steps and the steady-stop time.

    A run through :func:`problems.granular.run` also carries its checked
    configuration, its output folder (``out``, ``None``: nothing written)
    and what its ``run.nc`` holds (``outputs``, :meth:`to_xarray`)."""

    params: ChannelParams
    system: GranularChannel | GranularChannelDAE
    solution: mol.Solution | None
    verdict: str
    schedule: tuple = ()
    t_steady: float | None = None
    integrated: bool = True
    times: np.ndarray | None = None
    config: RunConfig | None = None
    out: object = None
    outputs: RunOutputs | None = None

    def to_xarray(self):
        """The run as the :class:`xarray.Dataset` its ``run.nc`` holds.

        Returns
        -------
        xarray.Dataset
            Coordinates ``time`` (sqrt(d/g)), ``z`` and ``y`` (cell centres,
            d; ``field_time`` with fields), the observables (``Vs``, ``Q``,
            ``h``, ``lambda`` over ``time``; the profiles over ``time, z``;
            ``z_front`` over ``time, y``), the cell faces, ``V`` when fields
            were kept. The values are in the model's units (d, sqrt(d/g),
            sqrt(g d)); each variable's ``units`` attribute is the SI unit
            and its ``scale_factor`` the model unit in it (so that a reader
            of ``run.nc`` that applies CF scaling gets SI values), with
            ``long_name`` and a ``comment`` saying so; the scene and
            provenance as global attributes.
            A result of :func:`run` alone (not through
            :func:`problems.granular.run`) has no scene: the dataset is then
            built from the solution, without the scene's attributes.
        """
        from .run_cf import dataset

        o = self.outputs
        if o is None:
            o = self._outputs_of_solution()
        return dataset(o.t, o.arrays, o.grid, o.field_t, o.fields, o.record)

    def _outputs_of_solution(self) -> RunOutputs:
        if self.solution is None:
            raise ValueError("a run answered without integrating holds no solution: run it "
                             "through problems.granular.run to keep its outputs")
        sol = self.solution
        record = {**run_record(self), "backend": sol.method}
        arrays = {k: np.asarray(v, float) for k, v in sol.observables.items()}
        return RunOutputs(np.asarray(sol.t, float), arrays, self.system.grid, np.array([]), [],
                          record)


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


def output_times_of(config: RunConfig, t0: float = 0.0) -> np.ndarray:
    """The run's output times (sqrt(d/g)) from its start ``t0``: the listed
    ones or the default set, with t0, t_end and any field times added."""
    o = config.output
    times = output_times(o.t_end) if o.times is None else np.asarray(o.times, float)
    extra = [t0, o.t_end] + (list(o.fields) if isinstance(o.fields, (list, tuple)) else [])
    times = np.unique(np.concatenate([times, extra]))
    return times[times >= t0]


def run_params(config: RunConfig) -> ChannelParams:
    """The channel the run integrates at its initial angle.  With steps or a
    ramp, one grid serves the whole history: unless given, the depth is the
    default depth of the steepest angle and the graded grid's flowing layer
    the deepest of the history's angles, so every segment is built on the
    same cells and the state passes from one to the next unchanged."""
    params = config.params()
    angles = config.inclination.angles()
    if len(angles) == 1:
        return params
    if params.depth is None:
        params = params.with_(depth=max(params.with_(angle_deg=a).H for a in angles))
    if params.layer is None and params.graded:
        params = params.with_(layer=max(params.with_(angle_deg=a).layer_depth for a in angles))
    return params


def run(config: RunConfig | ChannelParams, *, progress: bool = False, observers=(),
        on_built=None, first_system=None, u0=None, comm=None, **settings) -> RunResult:
    """Integrate the channel from rest and return solution and verdict.

    ``config``: the run (:class:`~.config.RunConfig`), or a channel's
    parameters with the settings of :meth:`RunConfig.of` as keywords.  The
    run owns its inclination history (constant, steps: each jump restarts the
    integration from the state reached; a ramp: one system following theta(t),
    restarted at the knots), its depth (:func:`run_params`), the answer below
    the threshold (unless ``force``: the rest state at every output time, not
    integrated), the system (the 1-D column when the walls carry no friction
    and ``reduce`` is set), the solve, and its observers: a progress bar, the
    steady stop, ``observers``, and those ``on_built(system, params, static)``
    returns once the first system is built (the CLI's writer; ``static``:
    the run is answered without integrating).  ``first_system``: the first
    segment's system, already built by the caller from the same
    configuration; ``u0``: the start state (default rest); ``comm``: an MPI
    communicator of more than one rank, over which the PETSc backend
    distributes the solve (:mod:`mol.backends.petsc_mpi`)."""
    if not isinstance(config, RunConfig):
        config = RunConfig.of(config, **settings)
    elif settings:
        raise TypeError(f"run(config) takes no settings: {', '.join(settings)}")
    n, o, inc = config.numerics, config.output, config.inclination
    params = run_params(config)
    t0 = 0.0
    if n.initial is not None and u0 is None:
        from .initial import load_initial

        t0, u0 = load_initial(config, params, config.label)
    times = output_times_of(config, t0)
    # below the threshold a pile at rest stays at rest; one that starts from a
    # stored flowing state must be integrated to see it stop
    static = (not o.force and u0 is None
              and all(params.with_(angle_deg=a).below_threshold for a in inc.angles()))

    def build(p, theta=None):
        return build_system(p, n.solve_form, observables=o.observables, reduce=n.reduce,
                            theta=theta)

    theta = initial_theta(params.angle_deg, inc.ramp)
    first = first_system or build(params, theta)
    extra = list(on_built(first, params, static) or ()) if on_built is not None else []
    observers = [*observers, *extra]
    if static:
        return _answer_no_flow(params, first, times, observers)
    segs, stops = segments(params, build, float(times[-1]), steps=inc.steps, ramp=inc.ramp,
                           first=first)
    times = np.unique(np.concatenate([times, stops,
                                      stop_outputs(params, inc, theta, float(times[-1]))]))
    bar = Progress(float(times[-1]), f"theta={params.angle_deg:g}", progress)
    _import_backend_library(n.backend)
    stopper = mol.SteadyStop(("Vs", "Q"), o.stop_steady, o.steady_window) \
        if o.stop_steady is not None else None
    try:
        sol = mol.solve_piecewise(segs, times, method=n.backend, rtol=n.rtol, atol=n.atol,
                                  u0=u0, observers=[bar, *([stopper] if stopper else []),
                                                    *observers],
                                  **(n.solver_options or {}),
                                  **({} if comm is None else {"comm": comm}))
    finally:
        bar.close()
    reached = min(int(np.searchsorted(stops, sol.t[-1])), len(segs) - 1)
    angles = inc.angles()
    if inc.ramp:
        final = params.with_(angle_deg=theta.degrees(float(sol.t[-1])))
        t_below = theta.last_fall_below(math.degrees(math.atan(params.mu_s)),
                                        float(sol.t[-1]))
    else:
        final = params.with_(angle_deg=angles[reached])
        t_below = stops[reached - 1] if reached > 0 else None
    system = segs[reached][0]
    said = verdict(final, system, sol)
    flowed = any(not params.with_(angle_deg=a).below_threshold for a in angles)
    if flowed and final.below_threshold and t_below is not None:
        said = stopping_verdict(final, t_below, system, sol,
                                cause="theta(t) fell to the threshold" if inc.ramp else None)
    if stopper is not None and stopper.t_steady is not None:
        said = (f"steady state reached at t = {stopper.t_steady:.4g}: Vs and Q changed at "
                f"relative rates below {stopper.rel_rate:g} per time unit over the last "
                f"{stopper.window:g}; the run stopped there")
    return RunResult(final, system, sol, said, tuple(inc.steps),
                     stopper.t_steady if stopper is not None else None)


#: The library a backend imports when its solve starts (scikit-sundae takes
#: scipy.optimize with it: 0.25 s measured).
_BACKEND_LIBRARY = {"ida": "sksundae", "cvode": "sksundae"}


def _import_backend_library(backend: str) -> None:
    """The backend's library imported before the solve, so that the solve's
    ``wall_time`` in ``run.json`` is the integration's own, as in a process
    that has solved before.  (The model's kernels are compiled at install
    time and came with the model's import.)"""
    import importlib

    if backend in _BACKEND_LIBRARY:
        importlib.import_module(_BACKEND_LIBRARY[backend])


def _answer_no_flow(params: ChannelParams, system, times, observers) -> RunResult:
    """Below the threshold the pile stays at rest: the rest state at the
    output times, given to the observers, not integrated."""
    rest = np.zeros(system.n)
    for t in times:
        obs = system.observables(float(t), rest)
        for observer in observers:
            observer.on_output(float(t), rest, obs)
    said = (f"no flow: tan(theta) = {math.tan(params.theta):.4f} <= mu_s = {params.mu_s:.4f}, "
            f"so the pile stays at rest; answered without integrating (--force integrates "
            f"the regularised model, which creeps at the scale delta H + eps)")
    return RunResult(params, system, None, said, integrated=False, times=np.asarray(times))


def stop_time(t, vs, k: int, t_step: float) -> tuple[float, float]:
    """When Vs fell to the creep level: ``(after, before)``, the first output
    at or below it (``k``) and the last one above it (``before == after``
    when there is none after the change); the time lies between them.  The
    run puts outputs :data:`STOP_SPACING` apart after a change below the
    threshold (:func:`stop_outputs`), so the two are that close."""
    t1 = float(t[k])
    if k == 0 or t[k - 1] < t_step:
        return t1, t1
    return t1, float(t[k - 1])


def stop_outputs(params: ChannelParams, inc, theta, t_end: float) -> np.ndarray:
    """Output times every :data:`STOP_SPACING` (at most :data:`STOP_OUTPUTS`
    of them) after each time the inclination falls below the threshold (a
    step from a flowing angle to one below it, or the ramp's last crossing),
    so that the time the flow stops is resolved to that spacing."""
    starts = []
    if inc.ramp:
        t_below = theta.last_fall_below(math.degrees(math.atan(params.mu_s)), t_end)
        starts = [] if t_below is None else [t_below]
    else:
        angles = [params.angle_deg, *(a for _, a in inc.steps)]
        for k, (t, a) in enumerate(inc.steps):
            before, after = (params.with_(angle_deg=x).below_threshold for x in (angles[k], a))
            if after and not before and t < t_end:
                starts.append(float(t))
    extra = [t0 + STOP_SPACING * np.arange(1, STOP_OUTPUTS + 1) for t0 in starts]
    extra = np.concatenate(extra) if extra else np.array([])
    return np.round(extra[extra < t_end], 12)


def stopping_verdict(params: ChannelParams, t_step: float, system, sol,
                     cause: str | None = None) -> str:
    """After a step down below the threshold: when the flow stopped (Vs back
    at the creep level), or that it has not yet."""
    after = np.flatnonzero((sol.t > t_step) & (sol["Vs"] <= system.flow_threshold))
    if after.size:
        t_stop, t_before = stop_time(sol.t, sol["Vs"], after[0], t_step)
        cause = cause or f"the step to {params.angle_deg:g} deg"
        between = ("" if t_stop == t_before else
                   f"; Vs reached the creep level between the outputs at t = {t_before:.5g} "
                   f"and {t_stop:.5g}")
        return (f"the flow stopped at t = {t_stop:.4g} ({t_stop - t_step:.4g} after {cause} at "
                f"t = {t_step:.4g}; below the threshold tan(theta) <= mu_s{between})")
    return (f"the flow has not stopped by t = {sol.t[-1]:.4g} after the step to "
            f"{params.angle_deg:g} deg (below the threshold): Vs = {sol['Vs'][-1]:.3g}")


def build_system(params: ChannelParams, form: str = "ode", *, observables=None,
                 reduce: bool = True, theta=None):
    """The smallest system that represents the scene: the 1-D column when the
    walls carry no friction and ``reduce`` is set (there is nothing algebraic
    then, so ``form`` does not apply), else the 2-D channel in ``form``.
    ``theta``: the inclination, degrees or an :class:`~.inclination.AngleRamp` (default
    ``params.angle_deg``)."""
    if reduce and params.mu_w == 0:
        return GranularColumn(params, observables=observables, theta=theta)
    build = GranularChannelDAE if form == "dae" else GranularChannel
    return build(params, observables=observables, theta=theta)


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
    from .provenance import provenance

    return {
        **provenance(),         # version, git_commit (None outside a checkout)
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
    message = sol.message
    if result.t_steady is not None and sol.success and message.startswith("stopped by"):
        # the solve was ended by the steady-state stop, not by a failure or a signal
        message = f"stopped at the steady state at t = {sol.t[-1]:.6g}"
    return {
        "state": "finished" if sol.success else "failed",
        "integrated": True,
        "backend_options": _jsonable({k: v for k, v in sol.options.items() if k != "comm"}),
        "mpi_ranks": int(sol.info.get("mpi_ranks", 1)), "partition": sol.info.get("partition"),
        "success": sol.success, "status": sol.status, "message": message,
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
