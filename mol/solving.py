"""The front door: ``mol.solve(system, times, method=..., rtol=..., atol=..., **options)``,
and :class:`Recorder`, through which a solve reports its outputs to observers.

(The module is ``mol.solving``: the name ``mol.solve`` is the function.)
:data:`METHODS` names the backend module of each method; what a backend
module defines, receives and returns is :mod:`mol.backends.base`.  Its types
(:class:`BackendOutcome` and the errors) are importable from here too.  The
whole contract, with a comparison to scipy's ``solve_ivp``: docs/toolkit.md.
"""
from __future__ import annotations

import dataclasses
import importlib
import time as _time
from typing import Sequence

import numpy as np

from .backends.base import BackendOutcome, BackendUnavailableError, UnknownOptionError
from .solution import Solution, SolverFailure, SolverStats
from .system import CountingSystem, system_attribute

#: method name -> (backend module, fixed options that select the method)
METHODS: dict[str, tuple[str, dict]] = {
    "cvode": ("mol.backends.cvode", {}),
    "ida": ("mol.backends.ida", {}),
    "scipy-bdf": ("mol.backends.scipy_ivp", {"method": "BDF"}),
    "scipy-radau": ("mol.backends.scipy_ivp", {"method": "Radau"}),
    "scipy-lsoda": ("mol.backends.scipy_ivp", {"method": "LSODA"}),
    "petsc": ("mol.backends.petsc_ts", {}),
    # fixed-step methods (need the option dt)
    "euler": ("mol.backends.fixed_step", {"scheme": "euler"}),
    "rk4": ("mol.backends.fixed_step", {"scheme": "rk4"}),
    "beuler": ("mol.backends.fixed_step", {"scheme": "beuler"}),
    "bdf2": ("mol.backends.fixed_step", {"scheme": "bdf2"}),
    "cn": ("mol.backends.fixed_step", {"scheme": "cn"}),
    "trbdf2": ("mol.backends.fixed_step", {"scheme": "trbdf2"}),
}
#: The methods that take a fixed step ``dt`` instead of choosing their steps.
FIXED_STEP_METHODS = ("euler", "rk4", "beuler", "bdf2", "cn", "trbdf2")


class Recorder:
    """Collects observables (and optionally states) at output times and
    forwards them to observers (progress bars, steady-state stops, writers).

    The observer interface: an observer is any object with either or both of

    * ``on_output(t, u, observables) -> bool``, called at every output time
      in order, the initial one included: ``t`` (float, the system's time
      unit), ``u`` the state there (a copy, shape ``(n,)``), ``observables``
      the system's dict at ``(t, u)`` (``{}`` for a system without
      ``observables``).  A true return asks the integration to stop there:
      the solution then has ``status`` 1 and ``success`` true.
    * ``on_step(t)``, called by the backends that report their internal
      steps, after each one (``t`` the time reached).

    A backend receives the recorder and calls :meth:`record` (and
    :meth:`step`); :func:`solve` makes one per call from its ``observers``.
    """

    def __init__(self, system, keep_fields: bool, observers: Sequence = ()) -> None:
        self.system = system
        self.keep_fields = keep_fields
        self.observers = list(observers)
        self.t: list[float] = []
        self.obs: list[dict] = []
        self.fields: list[np.ndarray] = []
        self.last: np.ndarray | None = None  # the state at the latest output time
        self.observables_time = 0.0      # seconds inside system.observables

    def _observe(self, t: float, u: np.ndarray) -> dict:
        observables = getattr(self.system, "observables", None)
        if observables is None:          # optional in the contract: nothing to record
            return {}
        start = _time.perf_counter()
        try:
            return observables(t, u)
        finally:
            self.observables_time += _time.perf_counter() - start

    def record(self, t: float, u: np.ndarray, observables: dict | None = None) -> bool:
        """Keep the output at ``t``; ``observables``: already computed (a
        distributed solve, whose ``u`` is this rank's owned part only)."""
        u = np.array(u, dtype=float)
        if not np.all(np.isfinite(u)):
            raise FloatingPointError(f"non-finite state at t = {t:.6g}")
        obs = self._observe(t, u) if observables is None else observables
        self.t.append(float(t))
        self.obs.append(obs)
        self.last = u
        if self.keep_fields:
            self.fields.append(u)
        stop = False
        for ob in self.observers:
            fn = getattr(ob, "on_output", None)
            if fn is not None and fn(t, u, obs):
                stop = True
        return stop

    def amend_first(self, t: float, u: np.ndarray) -> None:
        """Replace the initial output by ``u`` (a backend that corrected the
        initial values, e.g. IDA's consistent initial conditions)."""
        u = np.array(u, dtype=float)
        self.t[0] = float(t)
        self.obs[0] = self._observe(t, u)
        if len(self.t) == 1:
            self.last = u
        if self.keep_fields:
            self.fields[0] = u

    def step(self, t: float) -> None:
        for ob in self.observers:
            fn = getattr(ob, "on_step", None)
            if fn is not None:
                fn(t)

    def stacked(self) -> dict:
        if not self.obs:
            return {}
        return {k: np.array([o[k] for o in self.obs]) for k in self.obs[0]}


def _check_tolerance(name: str, value, n: int):
    arr = np.asarray(value, dtype=float)
    if arr.ndim not in (0, 1) or (arr.ndim == 1 and arr.shape != (n,)):
        raise ValueError(f"{name} must be a scalar or an array of shape ({n},)")
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return float(arr) if arr.ndim == 0 else arr


#: What a system must have, and what each is (docs/toolkit.md).
REQUIRED_MEMBERS = {"n": "the number of unknowns, an int",
                    "pattern": "a mol.SparsityPattern of shape (n, n)",
                    "rhs": "rhs(t, u) returning du/dt of shape (n,)"}


def _check_system(system) -> None:
    """A system without a required member would fail deep inside a backend
    with a bare AttributeError; name the member and what it must be."""
    missing = [f"{name} ({what})" for name, what in REQUIRED_MEMBERS.items()
               if not hasattr(system, name)]
    if missing:
        raise TypeError(f"{type(system).__name__} is not a mol system: it lacks "
                        f"{'; '.join(missing)} (the contract: mol.system, docs/toolkit.md)")
def _takes_array_rtol(module, options) -> bool:
    """Whether the backend's library takes rtol per unknown (the backend's
    ``array_rtol(options)``; without it, a scalar rtol only)."""
    fn = getattr(module, "array_rtol", None)
    return bool(fn(options)) if fn is not None else False


def array_rtol_methods() -> list[str]:
    """The methods whose library takes an array rtol of shape ``(n,)``."""
    out = []
    for name in METHODS:
        module, fixed = _lookup(name)
        if _takes_array_rtol(module, {**module.OPTIONS, **fixed}):
            out.append(name)
    return out


def backend_options(method: str) -> dict:
    """The options (with defaults) that ``method`` accepts."""
    module, fixed = _lookup(method)
    return {k: v for k, v in module.OPTIONS.items() if k not in fixed}


def check_options(method: str, options, span: float | None = None) -> dict:
    """Raise :class:`UnknownOptionError` if ``method`` does not accept every
    name in ``options``, or a value is outside what its spec allows
    (``OPTION_SPECS`` of the backend, :mod:`mol.option_specs`), or the
    values contradict each other (the backend's ``validate``).  With
    ``span`` (the length of the whole run's time interval; a caller that
    knows it passes it) a ``min_step`` must lie below it and a
    ``first_step`` within it.  Returns the options with
    their values converted (``max_steps=1e6`` -> 1000000)."""
    from .option_specs import checked

    allowed = backend_options(method)
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise UnknownOptionError(f"unknown option(s) {', '.join(unknown)} for method "
                                 f"{method!r}; allowed: {', '.join(sorted(allowed)) or 'none'}")
    module, fixed = _lookup(method)
    options = checked(getattr(module, "OPTION_SPECS", {}), dict(options), UnknownOptionError)
    validate = getattr(module, "validate", None)
    if validate is not None:
        validate({**module.OPTIONS, **options, **fixed})
    if span is not None:
        _check_span(options, float(span))
    return options


def _check_span(options: dict, span: float) -> None:
    """A minimum step the interval cannot hold, or a first step past its
    end, would only fail inside the solver."""
    low, first = options.get("min_step"), options.get("first_step")
    if low is not None and low > 0 and not low < span:
        raise UnknownOptionError(f"min_step = {low:g} is invalid: allowed min_step < the "
                                 f"time span ({span:g})")
    if first is not None and first > span:
        raise UnknownOptionError(f"first_step = {first:g} is invalid: allowed first_step <= "
                                 f"the time span ({span:g})")


def _lookup(method: str):
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    module_name, fixed = METHODS[method]
    return importlib.import_module(module_name), fixed


def solve(system, times, method: str = "cvode", rtol: float = 1e-6, atol=1e-10, *,
          u0=None, keep_fields: bool = False, observers: Sequence = (),
          throw: bool = False, **options) -> Solution:
    """Integrate ``system`` and report its observables at ``times``.

    Parameters
    ----------
    system : SemiDiscreteSystem or any object meeting the contract
        Needs ``n``, ``pattern`` and ``rhs``; ``jacobian``,
        ``initial_state``, ``observables``, ``algebraic_mask``, ``grid`` and
        ``stencil_width`` are optional (:mod:`mol.system`, docs/toolkit.md).
    times : array_like, shape ``(m,)``, ``m >= 2``
        Strictly increasing output times in the system's time unit;
        ``times[0]`` is the initial time.
    method : str
        A key of :data:`METHODS`.
    rtol, atol : float, or an array of shape ``(n,)``
        Local error tolerances (``Solution.info["tolerance_meaning"]`` says
        what they mean to the backend that ran).  An array rtol only for the
        methods of :func:`array_rtol_methods` (SUNDIALS and scipy's BDF and
        Radau take one relative tolerance): elsewhere it is a
        :class:`ValueError`.
    u0 : array_like, shape ``(n,)``, optional
        Initial state.  Without it the system's ``initial_state()`` gives
        it, and a system that has none is refused (:class:`ValueError`
        naming both); with it ``initial_state`` is not called.
    keep_fields : bool
        Also return the full state at each output time, as
        ``Solution.fields`` of shape ``(m, n)``: time first, the transpose
        of ``solve_ivp``'s ``y``.
    observers : sequence
        See :class:`Recorder`.
    throw : bool
        Raise :class:`SolverFailure` (carrying the partial solution) on failure.
    **options
        Backend options; see :func:`backend_options`.  Unknown names raise
        :class:`UnknownOptionError`.
    """
    _check_system(system)
    module, fixed = _lookup(method)
    options = check_options(method, options)
    opts = {**module.OPTIONS, **options, **fixed}
    times = np.asarray(times, dtype=float)
    if times.ndim != 1 or times.size < 2 or not np.all(np.diff(times) > 0):
        raise ValueError("times must be a strictly increasing 1-D array of length >= 2")
    rtol = _check_tolerance("rtol", rtol, system.n)
    atol = _check_tolerance("atol", atol, system.n)
    if np.ndim(rtol) and not _takes_array_rtol(module, opts):
        raise ValueError(f"rtol must be a scalar for method {method!r} (its library takes one "
                         f"relative tolerance); an array of shape ({system.n},) is allowed for "
                         f"{', '.join(array_rtol_methods())}")
    if u0 is None:
        initial_state = getattr(system, "initial_state", None)
        if initial_state is None:
            raise ValueError("the system has no initial_state(): pass u0 (the initial state, "
                             f"shape ({system.n},)) to mol.solve, or give the system an "
                             "initial_state() method")
        u0 = np.array(initial_state(), dtype=float)
    else:
        u0 = np.array(u0, dtype=float)
    if u0.shape != (system.n,):
        raise ValueError(f"u0 must have shape ({system.n},), got {u0.shape}")

    counted = CountingSystem(system)
    recorder = Recorder(system, keep_fields, observers)
    recorder.record(times[0], u0)
    recorder.observables_time = 0.0      # count only what happens during the solve
    start = _time.perf_counter()
    try:
        outcome = module.run(counted, times, u0, rtol, atol, opts, recorder)
    except FloatingPointError as exc:
        outcome = BackendOutcome(-99, f"integration produced a non-finite state: {exc}",
                                 t_fail=recorder.t[-1])
    wall = _time.perf_counter() - start
    stats = SolverStats(**outcome.library_counters(), n_rhs=counted.n_rhs, n_jac=counted.n_jac,
                        wall_time=wall, rhs_time=counted.rhs_time, jac_time=counted.jac_time,
                        observables_time=recorder.observables_time)
    stats.not_reported = unreported_counters(stats, method)
    raw_sensitivities = outcome.extra.pop("sensitivities", None)
    info = {**outcome.extra, **counted.jacobian_note()}
    meaning = getattr(module, "tolerance_meaning", None)
    if meaning is not None:
        info["tolerance_meaning"] = meaning(opts, info)
    message = outcome.message
    if counted.n_failed_evaluations:
        info["failed_evaluations"] = counted.n_failed_evaluations
        if outcome.status < 0:
            message += counted.failure_note()
    sol = Solution(t=np.array(recorder.t), observables=recorder.stacked(),
                   fields=np.array(recorder.fields) if keep_fields else None,
                   success=outcome.status >= 0, status=outcome.status,
                   message=message, stats=stats, method=method,
                   options={k: v for k, v in opts.items()},
                   t_fail=outcome.t_fail, last_step=outcome.last_step, u_final=recorder.last,
                   info=info, grid=system_attribute(system, "grid"),
                   observable_dims=dict(getattr(system, "observable_dims", {}) or {}))
    if raw_sensitivities is not None:
        from .sensitivity import solution_sensitivities

        (sol.parameter_names, sol.sensitivities,
         sol.observable_sensitivities) = solution_sensitivities(system, raw_sensitivities, sol.t)
    if throw and not sol.success:
        raise SolverFailure(sol)
    return sol


def unreported_counters(stats, method: str) -> dict:
    """``{counter: why}`` for every library counter of ``stats`` that is
    ``None``: the backend's own reason where it gave one, else a general
    one naming the method."""
    reasons = dict(stats.not_reported)
    for name in ("n_steps", "n_lin_setups", "n_err_test_fails", "n_nonlin_fails",
                 "n_nonlin_iters", "n_lin_iters"):
        if getattr(stats, name) is None:
            reasons.setdefault(name, f"not reported by the {method} backend's library")
        else:
            reasons.pop(name, None)
    return reasons


def solve_piecewise(segments, times, method: str = "cvode", rtol: float = 1e-6, atol=1e-10, *,
                    u0=None, keep_fields: bool = False, observers: Sequence = (),
                    **options) -> Solution:
    """Integrate through parameters that jump in time: ``segments`` is a list
    of ``(system, t_stop)`` with increasing ``t_stop`` (the last one at
    ``times[-1]``), every system with the same unknowns.  Each segment is a
    :func:`solve` restarted from the state where the previous one stopped, so
    no integrator steps across a jump.  Returns one :class:`Solution` over
    ``times`` (plus each jump time) with the counters summed; it stops at the
    first segment that fails or that an observer stops, keeping what was
    computed."""
    times = np.asarray(times, dtype=float)
    if not segments or segments[-1][1] != times[-1]:
        raise ValueError("the last segment must stop at times[-1]")
    stops = [float(t) for _, t in segments]
    if any(b <= a for a, b in zip([times[0]] + stops, stops)):
        raise ValueError("segment stop times must increase from times[0]")
    state = u0
    parts, t0 = [], float(times[0])
    last = LastState()
    for system, t_stop in segments:
        inner = times[(times > t0) & (times < t_stop)]
        seg_times = np.concatenate([[t0], inner, [t_stop]])
        sol = solve(system, seg_times, method=method, rtol=rtol, atol=atol, u0=state,
                    keep_fields=keep_fields, observers=[*observers, last], **options)
        parts.append(sol)
        if sol.status != 0:               # failed, or stopped by an observer
            break
        state, t0 = last.u, float(t_stop)
    return _joined(parts, keep_fields)


class LastState:
    """Observer of :func:`solve` keeping the state of the latest output
    (``u``; the restart point of :func:`solve_piecewise`)."""

    u = None

    def on_output(self, t, u, observables) -> bool:
        self.u = np.array(u)
        return False


def _joined(parts, keep_fields: bool) -> Solution:
    """One solution from consecutive segments (each segment's first output is
    the previous one's last, and is kept once)."""
    first, last = parts[0], parts[-1]
    keys = first.observables.keys()
    cut = [slice(None)] + [slice(1, None)] * (len(parts) - 1)
    t = np.concatenate([p.t[c] for p, c in zip(parts, cut)])
    observables = {k: np.concatenate([np.asarray(p.observables[k])[c] for p, c in zip(parts, cut)])
                   for k in keys}
    fields = np.concatenate([p.fields[c] for p, c in zip(parts, cut)]) if keep_fields else None

    def total(name):
        values = [getattr(p.stats, name) for p in parts]
        return None if any(v is None for v in values) else sum(values)

    # every counter and time is summed over the segments; the reason is the last one's
    stats = SolverStats(**{f.name: total(f.name) for f in dataclasses.fields(SolverStats)
                           if f.name not in ("reason", "not_reported")},
                        reason=last.stats.reason,
                        not_reported={k: v for p in parts for k, v in p.stats.not_reported.items()})
    return Solution(t=t, observables=observables, fields=fields, success=last.success,
                    status=last.status, message=_joined_message(parts), stats=stats,
                    method=last.method,
                    options=last.options, t_fail=last.t_fail, last_step=last.last_step,
                    u_final=last.u_final, info={**last.info, "segments": len(parts), **_restarts(parts)},
                    grid=last.grid, observable_dims=last.observable_dims,
                    **_joined_sensitivities(parts))


def _joined_sensitivities(parts) -> dict:
    """One segment's sensitivities as they are; over several segments none
    (each segment's would start from zero at its restart)."""
    if len(parts) != 1 or parts[0].sensitivities is None:
        return {}
    p = parts[0]
    return {"parameter_names": p.parameter_names, "sensitivities": p.sensitivities,
            "observable_sensitivities": p.observable_sensitivities}


def _joined_message(parts) -> str:
    """The last segment's message, and the restarts of the segments before it
    (each segment's message names only its own)."""
    earlier = [t for p in parts[:-1] for t in p.info.get("restarts", [])]
    if not earlier:
        return parts[-1].message
    many = "s" * (len(earlier) > 1)
    at = ", ".join(f"{t:.4g}" for t in earlier)
    return (f"{parts[-1].message} (segments before the last: {len(earlier)} restart{many} "
            f"after failed steps, at t = {at})")


def _restarts(parts) -> dict:
    """The restart times of every segment (CVODE's ``info["restarts"]``), if any."""
    times = [t for p in parts for t in p.info.get("restarts", [])]
    return {"restarts": times} if times else {}
