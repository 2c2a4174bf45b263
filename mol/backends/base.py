"""The contract between :func:`mol.solve` and a backend module, and the types
a backend returns and raises.  This module imports nothing of :mod:`mol`, so
that the front door can load backends and backends can load this without a
cycle.

What a backend module defines
-----------------------------
``OPTIONS``
    A dict of every option the backend accepts and its default.
    :func:`mol.solve` rejects any other option before the backend runs.
``OPTION_SPECS`` (optional)
    The allowed values of each option (:mod:`mol.option_specs`).
``validate(options)`` (optional)
    Raises :class:`UnknownOptionError` for option values the library would
    reject; :func:`mol.check_options` calls it, so that bad input fails
    before a run.
``array_rtol(options) -> bool`` (optional)
    Whether the library takes rtol as an array of shape ``(n,)`` under
    ``options``; without it :func:`mol.solve` refuses an array rtol.
``tolerance_meaning(options, info) -> str`` (optional)
    What rtol and atol meant to the run, in words (``info`` is the run's
    :attr:`mol.Solution.info`); :func:`mol.solve` puts it in
    ``info["tolerance_meaning"]``.
``run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome``
    The integration.  The library is imported inside ``run`` (and
    ``validate``), so that a missing optional backend fails only when chosen,
    with :class:`BackendUnavailableError`.

What ``run`` receives
---------------------
``system``
    A :class:`mol.system.CountingSystem`: the attributes of the system
    contract (:mod:`mol.system`: ``n``, ``pattern``, ``algebraic_mask``,
    ``grid``, ``stencil_width``) and ``rhs``/``jacobian``, whose calls it
    counts and times for :class:`mol.SolverStats`.  Nothing else of the
    system is there.
``times``
    The output times, a strictly increasing float array of length >= 2 in
    the system's time unit; ``times[0]`` is the initial time, whose output is
    already recorded.
``u0``
    The initial state, a float array of shape ``(n,)``.
``rtol``, ``atol``
    Positive local error tolerances: a float, or an array of shape ``(n,)``
    (``atol`` in the units of the unknowns; ``rtol`` only where
    ``array_rtol`` allows it).
``options``
    Complete: the defaults of ``OPTIONS`` with the caller's values and the
    method's fixed ones (e.g. ``scheme`` of a fixed-step method) on top.
``recorder``
    :class:`mol.Recorder`.  ``run`` calls ``recorder.record(t, u)``
    at every output time after the first, in order, with the state at
    exactly that time, and stops early with status 1 when it returns
    ``True`` (an observer asked to stop); ``recorder.amend_first(t0, u)``
    if it corrected the initial state; ``recorder.step(t)`` after each
    accepted internal step, when the library exposes them.

What ``run`` returns
--------------------
A :class:`BackendOutcome`.  An integration failure is never raised: it is a
negative status with a message saying where (time, last step) and why, and
``t_fail`` and ``last_step`` set.  Programming errors do raise.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields


class UnknownOptionError(ValueError):
    """An option that the chosen backend does not accept, or a value of one
    outside what it allows."""


class BackendUnavailableError(RuntimeError):
    """The chosen backend's library is not installed."""


@dataclass(kw_only=True)
class LibraryCounters:
    """The counters a backend takes from its library, with the same names
    for every backend; :class:`mol.SolverStats` adds the ones counted
    around the system.  A counter a library does not expose is ``None``
    (never a guessed number).

    ``n_steps`` counts accepted internal steps, ``n_lin_setups`` the
    set-ups (factorisations) of the linear solver, ``n_err_test_fails``
    steps rejected by the error test, ``n_nonlin_fails`` failed nonlinear
    solves, ``n_nonlin_iters``/``n_lin_iters`` Newton and Krylov
    iterations; ``reason`` is the library's own name for how the run ended.
    ``not_reported`` maps each counter left ``None`` to why the library does
    not give it (:func:`mol.solve` fills in a general reason for any the
    backend left unexplained), so that no counter is silently empty.
    """

    n_steps: int | None = None
    n_lin_setups: int | None = None
    n_err_test_fails: int | None = None
    n_nonlin_fails: int | None = None
    n_nonlin_iters: int | None = None
    n_lin_iters: int | None = None
    reason: str | None = None
    not_reported: dict = field(default_factory=dict)

    def library_counters(self) -> dict:
        """The fields of :class:`LibraryCounters` by name."""
        return {f.name: getattr(self, f.name) for f in fields(LibraryCounters)}


@dataclass
class BackendOutcome(LibraryCounters):
    """How a backend's run ended, and the counters its library reports
    (:class:`LibraryCounters`, given by keyword).

    ``status``: 0 reached the final time, 1 stopped by an observer, negative
    a failure (the library's own code where it has one).  ``t_fail`` (the
    time reached) and ``last_step`` (the last accepted step size) are in the
    system's time unit.  ``extra`` is what else the backend reports about
    the run; it becomes :attr:`mol.Solution.info`.
    """

    status: int
    message: str
    t_fail: float | None = None
    last_step: float | None = None
    extra: dict = field(default_factory=dict)
