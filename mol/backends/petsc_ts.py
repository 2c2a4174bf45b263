"""PETSc TS through petsc4py: every TS method on the same semi-discrete system,
chosen by PETSc options (``petsc="-ts_type rosw"``) with no code change.

Layout.  A system that carries a structured ``grid`` (``grid.ny * grid.nz ==
system.n``) gets a DMDA of that shape with a box stencil of width
``system.stencil_width`` (default 1): its vectors and its AIJ matrix, whose
layout the DMDA fixes.  Other systems get a plain sequential AIJ matrix.  In one
process the system evaluates its right-hand side on the whole natural-ordered
vector, which there is the DMDA's global vector; with a ``comm`` of several
ranks the solve is distributed (:mod:`.petsc_mpi`).

Jacobian.  The matrix is preallocated once from the system's own pattern with
COO (``setPreallocationCOO``) and filled per call with ``setValuesCOO`` from
the analytic CSC values, so there is no per-entry Python loop and no
allocation during the run (new nonzeros are errors).  ``-snes_fd_color``
replaces it by PETSc's coloured finite differences, as a check.

Forms.  ``form="implicit"`` (what ``form="auto"``, the default, picks for
every implicit or IMEX type) gives TS the residual
``F(t, u, u') = M u' - f(t, u)``, with ``M`` the identity except zeros on the
system's algebraic components, and ``dF/du + shift dF/du' = shift M - df/du``;
every implicit or IMEX method then treats the whole system implicitly, and a
semi-explicit index-1 DAE goes through unchanged.  ``form="rhs"`` gives TS the
right-hand side and its Jacobian (``RHSFunction``/``RHSJacobian``); explicit
methods (``euler``, ``rk``, ``ssp``) need it and get it under ``form="auto"``.

With no ``-ts_type`` the method is BDF at PETSc's default order, 2 (:data:`DEFAULT_METHOD`).
Defaults set before ``setFromOptions`` (so options override them): a direct
LU solve (``-ksp_type preonly -pc_type lu``), no limit on nonlinear-solve
failures (each one halves the step), at most 50 rejections per step, and a
first step from a weighted norm of ``f(t0, u0)``.  rtol and atol, both
multiplied by the factor of :mod:`.petsc_tolerances` so that rtol means what
it means to IDA (error per unit rtol within a factor 3 of IDA's, measured; atol
only where the factor is below 1), go to ``TSSetTolerances``; Newton stops by the test of :mod:`.petsc_newton` (the
correction small in the error test's weighted norm).  :data:`LAGGED_JACOBIAN` is a measured speed option, not a
default.  Options are checked before a run by :func:`validate`; their
parsing and scoping is :mod:`.petsc_options`.
"""
from __future__ import annotations

import sys

import numpy as np

from ..distributed import comm_size
from ..option_specs import Boolean, Choice, Communicator, Integer, Ownership, Real, Text
from . import petsc_newton, petsc_sensitivity, petsc_tolerances
from .petsc_tolerances import array_rtol, tolerance_meaning  # noqa: F401  (the backend's)
from .base import BackendOutcome, BackendUnavailableError
from .petsc_counters import SetupCounter, outcome as counted_outcome, reason_name as _reason_name
from .petsc_options import (DEFAULT_METHOD, FORMS, STEP_OPTIONS, OptionScope, PetscOptionError,
                            effective_options, parse_options, petsc_reason, rejected_message,
                            resolve_form)
from .petsc_tiny import TinySystem, stdout_discarded

OPTIONS = {
    "petsc": "",             # PETSc options, e.g. "-ts_type arkimex -ts_arkimex_type 4"
    "form": "auto",          # "implicit", "rhs", or "auto" (rhs for explicit TS types)
    "first_step": 0.0,       # 0: estimated from f(t0, u0)
    "max_steps": 500_000,    # accepted steps before giving up
    "comm": None,            # an MPI communicator: one solve over its ranks (mol.distributed)
    "ownership": None,       # over several ranks: (cells per rank along y, along z)
    "tolerance_map": "ida",  # "ida": TS tolerances chosen so that rtol means IDA's; "none": as given
    "sensitivities": False,  # True: du/dp alongside u (mol.backends.petsc_sensitivity)
}

#: Options that keep the Jacobian and its LU for 5 Newton iterations across
#: steps (modified Newton, as CVODE does).  Not a default: measured 2.4x faster
#: on the default run of docs/numerics.md (521 -> 190 factorisations, the same error),
#: but a measured DAE then fails (the stale shift; step size down to 1e-45).
LAGGED_JACOBIAN = ("-snes_lag_jacobian 5 -snes_lag_jacobian_persists "
                   "-snes_lag_preconditioner 5 -snes_lag_preconditioner_persists")
#: TS types refused before a run, with why.
CRASHING_TYPES = {"glle": "this PETSc's general linear method stops the process with a "
                          "segmentation fault after its first output times (it cannot interpolate, so "
                          "the run goes output time to output time); "
                          "allowed: bdf, arkimex, rosw, theta, beuler, rk, ... "
                          "(docs/numerics.md)"}
#: Allowed values of every option (:mod:`mol.option_specs`); the PETSc
#: options themselves are checked by :func:`validate`.
OPTION_SPECS = {
    "petsc": Text(),
    "form": Choice(*FORMS),
    "first_step": Real(0.0, note="0: estimated from f(t0, u0)"),
    "max_steps": Integer(1),
    "comm": Communicator(),
    "ownership": Ownership(),
    "tolerance_map": Choice(*petsc_tolerances.MAPS),
    "sensitivities": Boolean(),
}


def _petsc():
    try:
        import petsc4py
    except ImportError:
        raise BackendUnavailableError(
            "petsc4py is not installed; install the petsc extra with "
            "scripts/setup-venv petsc (builds PETSc, about 14 minutes the first time)") from None

    if "petsc4py.PETSc" not in sys.modules:
        # Initialise without sys.argv: our own command line is not PETSc's.
        # PETSc's own signal handlers would turn SIGTERM or SIGINT into an
        # MPI_Abort; the command's handlers stop the run at an output instead
        petsc4py.init(["mol", "-no_signal_handler"])
    from petsc4py import PETSc

    return PETSc


# --------------------------------------------------------------------- solver
class _Callbacks:
    """The functions TS calls, wrapping the (counting) system.  A Python
    exception raised inside is kept so that it can be re-raised as itself
    rather than as a PETSc error."""

    def __init__(self, system, pattern, mass_diag, events) -> None:
        self.system = system
        self.mass = mass_diag
        self.diag_slots = pattern.slots(np.arange(pattern.n), np.arange(pattern.n))
        self.error: BaseException | None = None
        self.rhs_event, self.jac_event = events

    def _guard(self, fn, *args):
        try:
            return fn(*args)
        except BaseException as exc:  # handed back to PETSc as an error code
            if self.error is None:
                self.error = exc
            raise

    @staticmethod
    def _timed(event, fn, t, u):
        event.begin()
        try:
            return fn(t, u)
        finally:
            event.end()

    def _rhs(self, t, u):
        return self._timed(self.rhs_event, self.system.rhs, t, u)

    def _jac(self, t, u):
        return self._timed(self.jac_event, self.system.jacobian, t, u)

    # TS is always handed the one matrix J as both operator and preconditioner.
    # RHS form: u' = f(t, u)
    def rhs_function(self, ts, t, U, F):
        self._guard(lambda: F.setArray(self._rhs(t, U.getArray(readonly=True))))

    def rhs_jacobian(self, ts, t, U, J, P):
        self._guard(lambda: P.setValuesCOO(self._jac(t, U.getArray(readonly=True))))

    # Implicit form: F(t, u, u') = M u' - f(t, u)
    def ifunction(self, ts, t, U, Udot, F):
        def fill():
            f = self._rhs(t, U.getArray(readonly=True))
            F.setArray(self.mass * Udot.getArray(readonly=True) - f)
        self._guard(fill)

    def ijacobian(self, ts, t, U, Udot, shift, J, P):
        def fill():
            vals = -self._jac(t, U.getArray(readonly=True))
            vals[self.diag_slots] += shift * self.mass
            P.setValuesCOO(vals)
        self._guard(fill)


def _layout(PETSc, system, prefix: str):
    """A DMDA and its matrix for a grid system, else a plain AIJ matrix."""
    pattern = system.pattern
    grid = system.grid
    comm = PETSc.COMM_SELF
    dm = None
    if grid is not None and getattr(grid, "ny", 0) * getattr(grid, "nz", 0) == system.n:
        dm = PETSc.DMDA().create(dim=2, sizes=(grid.ny, grid.nz), dof=1,
                                 stencil_width=int(system.stencil_width),
                                 stencil_type=PETSc.DMDA.StencilType.BOX, comm=comm)
        dm.setUp()
        J = dm.createMat()
    else:
        J = PETSc.Mat().create(comm=comm)
        J.setSizes((system.n, system.n))
        J.setType(PETSc.Mat.Type.AIJ)
    # The matrix shares the solver's prefix: the FD colouring takes its
    # options (-mat_fd_coloring_err, ...) from the matrix's prefix.
    J.setOptionsPrefix(prefix)
    J.setPreallocationCOO(pattern.indices.astype(PETSc.IntType),
                          pattern.cols.astype(PETSc.IntType))
    J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
    J.setOption(PETSc.Mat.Option.NEW_NONZERO_LOCATION_ERR, True)
    # Assembled from the start: PETSc's FD colouring reads the structure
    # before anything has filled the matrix.
    J.setValuesCOO(np.zeros(pattern.nnz))
    return dm, J


def configure_ts(PETSc, ts, u, cb, J, form: str, t0: float, rtol, atol, *, dae: bool,
                 as_vec) -> None:
    """What every run of this backend sets on its TS, in one process or over
    several ranks: the solution vector ``u``, BDF as the default method, the
    callbacks of ``cb`` in ``form`` with the matrix ``J``, the start time,
    no limit on nonlinear-solve failures, at most 50 rejections per step, the
    steps matching the final time, the Newton test of :mod:`.petsc_newton`,
    and the tolerances (when either is an
    array of shape ``(n,)``, ``as_vec`` makes each a vector of ``u``'s
    layout)."""
    ts.setSolution(u)
    ts.setType(PETSc.TS.Type.BDF)
    ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
    if form == "rhs":
        ts.setRHSFunction(cb.rhs_function, u.duplicate())
        ts.setRHSJacobian(cb.rhs_jacobian, J, J)
    else:
        ts.setIFunction(cb.ifunction, u.duplicate())
        ts.setIJacobian(cb.ijacobian, J, J)
    ts.setEquationType(PETSc.TS.EquationType.DAE_SEMI_EXPLICIT_INDEX1 if dae else
                       PETSc.TS.EquationType.ODE_EXPLICIT if form == "rhs" else
                       PETSc.TS.EquationType.ODE_IMPLICIT)
    ts.setTime(t0)
    ts.setMaxSNESFailures(-1)
    ts.setMaxStepRejections(50)
    ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
    if np.ndim(atol) == 0 and np.ndim(rtol) == 0:
        rtol, atol = float(rtol), float(atol)
    else:
        rtol, atol = as_vec(rtol), as_vec(atol)
    ts.setTolerances(rtol=rtol, atol=atol)
    # Newton stops when its correction is small in the error test's norm
    petsc_newton.install(PETSc, ts, rtol, atol)


def build_ts(PETSc, system, pairs, form: str, rtol, atol, t0: float, scope: OptionScope,
             events=None):
    """A TS set up for ``system`` with the options of ``scope``; returns
    ``(ts, u, callbacks, J)``.  Raises :class:`PetscOptionError` for an option
    PETSc rejects or that nothing read."""
    form = resolve_form(form, pairs)
    dm, J = _layout(PETSc, system, scope.prefix)
    n = system.n
    mask = system.algebraic_mask
    mass = np.ones(n) if mask is None else (~np.asarray(mask, dtype=bool)).astype(float)
    if form == "rhs" and mask is not None and np.any(mask):
        raise ValueError("form='rhs' cannot integrate a DAE (the system has algebraic "
                         "components); use form='implicit'")
    if events is None:
        events = (_NullEvent(), _NullEvent())
    cb = _Callbacks(system, system.pattern, mass, events)

    ts = PETSc.TS().create(comm=PETSc.COMM_SELF)
    ts.setOptionsPrefix(scope.prefix)
    if dm is not None:
        dm.setOptionsPrefix(scope.prefix)
        ts.setDM(dm)
    u = dm.createGlobalVec() if dm is not None else J.createVecRight()
    # without a DMDA, TS has no other way to its vector layout than the solution
    def as_vec(x):
        arr = np.broadcast_to(np.asarray(x, float), (n,)).copy()
        return PETSc.Vec().createWithArray(arr, comm=PETSc.COMM_SELF)

    configure_ts(PETSc, ts, u, cb, J, form, t0, rtol, atol, dae=not mass.all(), as_vec=as_vec)
    ksp = ts.getSNES().getKSP()
    ksp.setType(PETSc.KSP.Type.PREONLY)
    ksp.getPC().setType(PETSc.PC.Type.LU)
    try:
        ts.setFromOptions()
    except PETSc.Error as exc:
        raise PetscOptionError(rejected_message(PETSc, exc, pairs)) from None
    return ts, u, cb, J, form


class _NullEvent:
    def begin(self):
        pass

    def end(self):
        pass


def validate(options: dict) -> None:
    """Check the PETSc options of ``options`` on a tiny system, so that bad
    options fail before a run writes anything.

    The tiny system takes a few steps, because some options are read only
    when first needed (e.g. the FD colouring's at the first Jacobian); an
    option still unread after that was misspelt or does not apply to the
    chosen method.  What PETSc prints meanwhile (monitors) is discarded.
    """
    pairs = effective_options(options.get("petsc", ""))
    if options.get("sensitivities"):
        if comm_size(options.get("comm")) > 1:
            raise PetscOptionError("sensitivities=True runs in one process (comm of one rank)")
        try:
            pairs = petsc_sensitivity.sensitivity_pairs(parse_options(options.get("petsc", "")))
        except ValueError as exc:
            raise PetscOptionError(str(exc)) from None
    resolve_form(options.get("form", "auto"), pairs)
    ts_type = dict(pairs).get("ts_type")
    if ts_type in CRASHING_TYPES:
        raise PetscOptionError(f"PETSc option -ts_type {ts_type}: {CRASHING_TYPES[ts_type]}")
    from .petsc_mpi import PARTITION_OPTIONS

    shaping = [n for n, _ in pairs if n in PARTITION_OPTIONS]
    if shaping and comm_size(options.get("comm")) == 1:
        raise PetscOptionError(f"PETSc option -{shaping[0]} shapes the partition of a run "
                               f"over several MPI ranks; this run has one")
    if comm_size(options.get("comm")) > 1:
        from .petsc_mpi import check_parallel_solver

        check_parallel_solver(pairs, comm_size(options["comm"]))
    pairs = [(n, v) for n, v in pairs if n not in PARTITION_OPTIONS]
    PETSc = _petsc()
    if shaping:
        from .petsc_mpi import check_partition_options

        check_partition_options(PETSc, options["comm"], effective_options(options["petsc"]))
    with OptionScope(PETSc, pairs) as scope, stdout_discarded():
        ts, u, *_ = build_ts(PETSc, TinySystem(), pairs, options.get("form", "auto"),
                             1e-6, 1e-10, 0.0, scope)
        try:
            u.set(1.0)
            ts.setMaxTime(1.0)
            ts.setTimeStep(1e-3)
            ts.setMaxSteps(3)
            ts.setErrorIfStepFails(False)
            ts.solve(u)
        except PETSc.Error as exc:
            raise PetscOptionError(rejected_message(PETSc, exc, pairs)) from None
        finally:
            method = ts.getType()
            # petsc4py has no TSAdapt binding: a step that stayed exactly
            # as set over three steps of u' = -u means no error control.
            fixed_step = ts.getStepNumber() == 3 and ts.getTimeStep() == 1e-3
            ts.destroy()
        unused = scope.unused()
    names = {n for n, _ in pairs}
    if fixed_step and not names & STEP_OPTIONS and not options.get("first_step"):
        raise PetscOptionError(
            f"PETSc TS type {method!r} runs here without error control (TSAdapt 'none'), "
            f"so its step must be given: add -ts_time_step DT for fixed steps, or "
            f"-ts_adapt_type basic for steps chosen from rtol/atol")
    if unused:
        hint = " (this PETSc spells -ts_dt as -ts_time_step)" if "-ts_dt" in unused else ""
        raise PetscOptionError(
            f"PETSc option(s) {', '.join(unused)} were not used by TS type {method!r} "
            f"or its solvers: misspelt, or not valid for this method{hint}")


# ------------------------------------------------------------------------ run
def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    PETSc = _petsc()
    pairs = effective_options(options["petsc"])
    if options["sensitivities"]:
        pairs = petsc_sensitivity.sensitivity_pairs(parse_options(options["petsc"]))
    log = "log_view" in {n for n, _ in pairs}
    if log:
        PETSc.Log.begin()
        events = (PETSc.Log.Event("mol: Python RHS"), PETSc.Log.Event("mol: Python Jacobian"))
    else:
        events = None
    t0, t_end = float(times[0]), float(times[-1])
    # what TS is given, so that rtol means what it means to IDA (petsc_tolerances)
    tol_scale = petsc_tolerances.scale(pairs, rtol, options["tolerance_map"])
    # atol is tightened with rtol, never loosened: above the scale of the
    # regularisation (1e-7 here) a looser atol loses the onset (ROSW at
    # atol 4e-8 cycled at t ~ 13 with steps ~1e-7)
    rtol, atol = np.asarray(rtol) * tol_scale, np.asarray(atol) * min(tol_scale, 1.0)
    rtol, atol = (float(rtol) if rtol.ndim == 0 else rtol), (float(atol) if atol.ndim == 0 else atol)
    if comm_size(options["comm"]) > 1:
        from . import petsc_mpi

        outcome = petsc_mpi.run(PETSc, system, times, u0, rtol, atol, options, recorder,
                                pairs, options["comm"], _drive, _first_step,
                                lambda p: OptionScope(PETSc, p), configure_ts)
        outcome.extra.setdefault("tolerance_scale", tol_scale)
        if log:
            PETSc.Log.view()         # collective; rank 0 prints
        return outcome
    with OptionScope(PETSc, pairs) as scope:
        ts, u, cb, J, form = build_ts(PETSc, system, pairs, options["form"], rtol, atol, t0,
                                      scope, events)
    sens = None
    try:
        if options["sensitivities"]:
            sens = petsc_sensitivity.ForwardSensitivities(PETSc, ts, system, cb, form)
            sens.keep(t0, u0)
        u.setArray(u0)
        ts.setMaxTime(t_end)
        ts.setMaxSteps(int(options["max_steps"]))
        if not {n for n, _ in pairs} & STEP_OPTIONS:
            ts.setTimeStep(float(options["first_step"]) or
                           _first_step(system.uncounted, t0, u0, rtol, atol, t_end - t0))
        outcome = _drive(PETSc, ts, u, cb, times, recorder, sens)
        if sens is not None:
            outcome.extra["sensitivities"] = sens.result()
        outcome.extra.update(form=form, ts_type=ts.getType(), tolerance_scale=tol_scale,
                             petsc_options=" ".join(
                                 "-" + n + ("" if v is None else " " + v) for n, v in pairs),
                             mallocs=int(J.getInfo()["mallocs"]))
        if log:
            PETSc.Log.view()
        return outcome
    finally:
        if sens is not None:
            sens.destroy()
        ts.destroy()
        J.destroy()
        u.destroy()


def _first_step(system, t0, u0, rtol, atol, span) -> float:
    """A first step from the weighted RMS norm of ``f(t0, u0)``: ``h0 =
    ||f||_w^(-1/2)``, between ``1e-12`` and ``1e-3`` of the span.  TSAdapt
    grows or shrinks it from there (up to 10x per step)."""
    f = system.rhs(t0, u0)
    w = np.asarray(atol) + np.asarray(rtol) * np.abs(u0)
    norm = float(np.sqrt(np.mean((f / w) ** 2)))
    h = norm ** -0.5 if norm > 0 else span
    return float(np.clip(h, 1e-12 * span, 1e-3 * span))


def _drive(PETSc, ts, u, cb, times, recorder, sens=None) -> BackendOutcome:
    """Run TSSolve once to the final time; after each accepted step
    (TSPostStep) each output time that the step passed is interpolated
    (TSInterpolate), or, for methods without interpolation, the run goes
    output time to output time.  With forward sensitivities (``sens``, which
    TS does not interpolate) it always goes output time to output time, and
    ``sens`` keeps them at each."""
    work = u.duplicate()
    state = {"k": 1, "stopped": False, "t_prev": float(times[0]), "t": float(times[0])}
    end = float(times[-1])
    scale = max(abs(end), 1.0)

    def record_passed_outputs(ts_, step, t, U):
        state["t_prev"], state["t"] = state["t"], float(t)
        if step == 0:
            return
        recorder.step(float(t))
        while state["k"] < len(times) and times[state["k"]] <= t + 1e-12 * scale:
            t_out = float(times[state["k"]])
            if abs(t_out - t) <= 1e-12 * scale:
                value = U.getArray(readonly=True)
            else:
                ts_.interpolate(t_out, work)
                value = work.getArray(readonly=True)
            state["k"] += 1
            if recorder.record(t_out, value):
                state["stopped"] = True
                ts_.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
                return

    def post_step(ts_):
        # after each accepted step: a reason set here ends TSSolve before the
        # next step (one set in a monitor is reset by the step that follows)
        cb._guard(record_passed_outputs, ts_, ts_.getStepNumber(), ts_.getTime(),
                  ts_.getSolution())

    ts.setPostStep(post_step)
    ts.setErrorIfStepFails(False)
    setups = SetupCounter(PETSc)     # linear set-ups from PETSc's log, from here on

    def finish(status, message):
        return counted_outcome(PETSc, ts, status, message, state, setups)

    segments = ([end] if _interpolates(PETSc, ts, u, work) and sens is None
                else [float(t) for t in times[1:]])
    reason = None
    for seg_end in segments:
        ts.setMaxTime(seg_end)
        try:
            ts.solve(u)
        except PETSc.Error as exc:
            if cb.error is not None:
                raise cb.error from None
            if isinstance(exc.__cause__, KeyboardInterrupt):
                # a signal's exception raised between callbacks (a second Ctrl-C),
                # which petsc4py hands back as the cause of its error 101
                raise exc.__cause__ from None
            return finish(-90, f"PETSc TS raised an error after t = {state['t']:.6g} "
                          f"(last step {state['t'] - state['t_prev']:.3g}): {petsc_reason(exc)}")
        reason = ts.getConvergedReason()
        if sens is not None and abs(ts.getTime() - seg_end) <= 1e-12 * scale:
            sens.keep(seg_end, u.getArray(readonly=True))
        if state["stopped"]:
            return finish(1, f"stopped by an observer at t = {times[state['k'] - 1]:.6g}")
        if reason < 0 or ts.getTime() < seg_end - 1e-12 * scale:
            name = _reason_name(PETSc, reason)
            if name == "CONVERGED_ITS":     # PETSc's name for "the step limit was reached"
                name = (f"the step limit max_steps = {ts.getMaxSteps()} was reached "
                        f"(CONVERGED_ITS)")
            steps = ts.getStepNumber()
            last = (f"last accepted step {state['t'] - state['t_prev']:.3g}" if steps
                    else "no step accepted")
            return finish(min(int(reason), -1),
                          f"PETSc TS {ts.getType()} stopped at t = {ts.getTime():.6g} "
                          f"({last}, step size tried {ts.getTimeStep():.3g}, {steps} steps): "
                          f"{name}")
    return finish(0, "reached the final time")


def _interpolates(PETSc, ts, u, work) -> bool:
    """Whether this TS type implements TSInterpolate (tried at the start time,
    where every implementation that exists returns the initial state)."""
    ts.setUp()
    try:
        ts.interpolate(ts.getTime(), work)
    except PETSc.Error:
        return False
    return True
