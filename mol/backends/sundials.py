"""What the CVODE and IDA backends share: scikit-sundae's direct linear
solvers fed from the system's fixed CSC pattern, the solver settings both
take, and the driver that steps either solver to the output times.

The linear solver (option ``linear_solver``): ``band`` (SUNDIALS' band LU) or
``sparse`` (SuperLU_MT).  ``auto`` takes band when the pattern is narrow
(bandwidth at most a quarter of the unknowns) and there are at most
``band_max_unknowns`` unknowns, else sparse (IDA: sparse-gmres, below).
Band is measured faster per run on the grids of docs/performance.md
("Speed", with the figures and their dates): SuperLU_MT redoes its column
ordering at every factorisation.  The band solver's Jacobian goes to
SUNDIALS through compact band storage (:mod:`.band_template`; scikit-sundae
itself would allocate a dense ``n x n`` array for it), so band costs
:func:`direct_band_bytes`, ``8 n (3 l + 2 u + 2)`` bytes for bandwidths
``l`` and ``u`` (CVODE, which keeps a copy of its band matrix, ``8 n (5 l +
3 u + 3)``), bounded by ``band_max_bytes`` (1 GiB by default), and has
no limit on unknowns when asked for by name.

IDA has two choices without that array, SUNDIALS' GMRES preconditioned by an
exact LU of the iteration matrix itself, so that one or two Krylov
iterations solve it (:func:`lu_preconditioned`): ``band-gmres``, LAPACK's
band LU in compact band storage (:func:`band_preconditioned`, a byte bound
``band_max_bytes`` on that storage, :func:`band_bytes`), and
``sparse-gmres``, SuperLU in a fill-reducing ordering computed once for the
pattern (:func:`sparse_preconditioned`,
:class:`~.fixed_order_lu.FixedOrderLU`, a byte bound ``lu_max_bytes`` on its
factors).  Neither has a limit on unknowns.  On the default grid both are
slower than the direct band LU; above ``band_max_unknowns`` sparse-gmres is
measured the fastest of the four, and IDA's ``auto`` takes it there
(docs/performance.md, "IDA's linear algebra").  CVODE's own preconditioner
(:mod:`.cvode`) takes sparse-gmres's LU by the same name, and under
``auto`` above ``band_max_unknowns``.

The driver (:func:`drive`) takes one internal step at a time (``onestep``)
so that steps are counted and observers see them; each output time is then
reached by the solver's own interpolation (``normal`` mode to a time inside
the last step), which does not restrict the step size the way a stop time
would.  After a step that failed by repeated error-test or corrector
failures it restarts from the last accepted step (option ``max_restarts``).
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ..library_output import library_call
from ..option_specs import Choice, Integer, Real
from .base import BackendOutcome, UnknownOptionError

LINEAR_SOLVERS = ("auto", "band", "sparse")
#: IDA's choices: those and GMRES on the band LU (:func:`band_preconditioned`).
IDA_LINEAR_SOLVERS = (*LINEAR_SOLVERS, "band-gmres", "sparse-gmres")
#: Most unknowns for which ``auto`` takes the direct band LU (both
#: libraries' default ``band_max_unknowns``), a choice of speed: the band
#: LU's cost grows like ``n b^2`` (``b``, the bandwidth, grows with the cells
#: across), and above this size IDA's ``auto`` takes sparse-gmres, measured
#: faster from 10,000 unknowns on and slower at 5,960 (1.7 times band's CPU;
#: docs/performance.md "IDA's linear solvers against the grid").
BAND_MAX_UNKNOWNS = 6000
#: Default bound (bytes) on what a band LU allocates: the direct band
#: solver's band and its LU (:func:`direct_band_bytes`), the compact band
#: storage of IDA's band-gmres (:func:`band_bytes`).
BAND_MAX_BYTES = 2 ** 30
#: Default bound (bytes) on the LU factors of ``sparse-gmres``.
LU_MAX_BYTES = 2 ** 30
#: SUNDIALS flags after which a restart from the last accepted step is tried:
#: the error test (-3) or the corrector (-4) failed repeatedly in one step.
RESTARTABLE = (-3, -4)
#: SUNDIALS' own limit of internal steps per call.  :func:`drive` asks for
#: one step per call (or an interpolation), so it never binds; the option
#: ``max_steps`` is counted by :func:`drive` itself.
LIBRARY_MAX_STEPS = 1_000_000
#: One-step calls in a row that may return the time already reached (the
#: first after an interpolated output does, by SUNDIALS' design) before
#: :func:`drive` ends the run as making no progress.
STALLED_CALLS = 3


#: What rtol and atol mean to CVODE and IDA (``info["tolerance_meaning"]``).
TOLERANCE_MEANING = ("local error per step, weighted RMS norm with weights "
                     "1/(rtol |u| + atol) (SUNDIALS)")


def tolerance_meaning(options, info) -> str:
    """:data:`TOLERANCE_MEANING` (the same for CVODE and IDA)."""
    return TOLERANCE_MEANING


def option_specs(library: str) -> dict:
    """Allowed values of the options both backends take
    (:mod:`mol.option_specs`); times in the system's time unit.  ``library``
    names the solver in the note on ``first_step``."""
    return {
        "max_order": Integer(1, 5, "the BDF order limit"),
        "max_nonlin_iters": Integer(1),
        "max_conv_fails": Integer(1),
        "first_step": Real(0.0, note=f"0: {library} estimates it"),
        "max_step": Real(0.0, note="0: unbounded"),
        "min_step": Real(0.0),
        "max_steps": Integer(1),
        "nthreads": Integer(1, 1024),
        "linear_solver": Choice(*LINEAR_SOLVERS),
        "band_max_unknowns": Integer(1),
        "band_max_bytes": Integer(1),
        "lu_max_bytes": Integer(1, note="the LU factors of sparse-gmres"),
        "max_restarts": Integer(0, note="0: no restart after a failed step"),
    }


def validate(options) -> None:
    """The step controls against each other (each option's own range is
    :func:`option_specs`', checked by :func:`mol.check_options`)."""
    check_step_bounds(options)


def check_step_bounds(options) -> None:
    """The step controls against each other: SUNDIALS refuses a minimum
    step above the maximum only when the solver is built, after a run has
    started writing, so they are compared here.  ``max_step = 0`` means no
    upper bound, ``first_step = 0`` that the solver estimates it."""
    first, low, high = (float(options.get(k, 0.0)) for k in ("first_step", "min_step", "max_step"))
    if high > 0 and low > high:
        raise UnknownOptionError(f"min_step = {low:g} is invalid: allowed min_step <= max_step "
                                 f"({high:g}; max_step = 0 leaves it unbounded)")
    if first > 0 and (first < low or (high > 0 and first > high)):
        upper = f"{high:g}" if high > 0 else "inf"
        raise UnknownOptionError(f"first_step = {first:g} is invalid: allowed first_step in "
                                 f"[min_step, max_step] = [{low:g}, {upper}] (0: the solver "
                                 f"estimates it)")


def linear_solver(pattern, options, krylov: bool = False,
                  saved_copy: bool = False) -> tuple[str, int, int]:
    """``(kind, lower, upper)``: the linear solver for ``pattern`` under the
    ``linear_solver`` option, with the pattern's bandwidths.  ``auto`` takes
    the direct band LU where the pattern is narrow, has at most
    ``band_max_unknowns`` unknowns and its band and LU
    (:func:`direct_band_bytes`, with CVODE's copy of the band when
    ``saved_copy``) fit ``band_max_bytes``; else ``sparse-gmres`` when ``krylov`` (IDA: the
    caller falls back to ``sparse`` if its factors pass ``lu_max_bytes``),
    ``sparse`` otherwise."""
    choice = options["linear_solver"]          # one of LINEAR_SOLVERS (option_specs)
    lower, upper = pattern.bandwidths()
    limit = options["band_max_bytes"]
    if choice == "auto":
        narrow = lower + upper + 1 <= max(pattern.n // 4, 3)
        choice = ("band" if narrow and pattern.n <= options["band_max_unknowns"]
                  and direct_band_bytes(pattern.n, lower, upper, saved_copy) <= limit else
                  "sparse-gmres" if krylov else "sparse")
    elif choice == "band":
        size = direct_band_bytes(pattern.n, lower, upper, saved_copy)
        if size > limit:
            raise UnknownOptionError(
                f"linear_solver = band needs {size / 1e6:.4g} MB ({pattern.n} unknowns, "
                f"bandwidths {lower} and {upper}: the band and its LU"
                f"{', and the copy CVODE keeps' if saved_copy else ''}), above "
                f"band_max_bytes = {limit}: allowed linear_solver = sparse (or auto; "
                f"band-gmres or sparse-gmres with IDA), or a larger band_max_bytes")
    elif choice == "band-gmres":
        size = band_bytes(pattern.n, lower, upper)
        if size > options["band_max_bytes"]:
            raise UnknownOptionError(
                f"linear_solver = band-gmres needs {size / 1e6:.4g} MB of band storage "
                f"({pattern.n} unknowns, bandwidths {lower} and {upper}), above "
                f"band_max_bytes = {options['band_max_bytes']}: allowed linear_solver = "
                f"sparse (or auto), or a larger band_max_bytes")
    return choice, lower, upper


def direct_band_bytes(n: int, lower: int, upper: int, saved_copy: bool = False) -> int:
    """Bytes of SUNDIALS' direct band solver on an ``n x n`` matrix of
    bandwidths ``lower`` and ``upper``: its band matrix with room for the
    fill-in of pivoting (``2 l + u + 1`` values a column) and the compact
    band it is copied from (``l + u + 1``, :class:`.band_template.CompactBand`),
    ``8 n (3 l + 2 u + 2)``; with ``saved_copy`` (CVODE, which keeps a clone
    of its band matrix for the Jacobian it reuses; IDA keeps none) another
    ``2 l + u + 1`` a column, ``8 n (5 l + 3 u + 3)``."""
    per_column = 3 * lower + 2 * upper + 2
    if saved_copy:
        per_column += 2 * lower + upper + 1
    return 8 * n * per_column


def band_bytes(n: int, lower: int, upper: int) -> int:
    """Bytes of LAPACK's compact band storage of an ``n x n`` matrix of
    bandwidths ``lower`` and ``upper``, with the fill-in of pivoting."""
    return 8 * n * (2 * lower + upper + 1)


def band_preconditioned(sun, system, mass, lower: int, upper: int):
    """:func:`lu_preconditioned` on LAPACK's band LU (``band-gmres``)."""
    from .newton_matrix import NewtonMatrix

    # band where narrow; a wide pattern (within band_max_bytes) gets SuperLU
    args, words, setups = lu_preconditioned(sun, system, mass, NewtonMatrix(system))
    return args, f"band-gmres (bandwidths {lower}, {upper}): {words}", setups


def sparse_preconditioned(sun, system, mass, options):
    """:func:`lu_preconditioned` on SuperLU with its ordering computed once
    (:class:`~.fixed_order_lu.FixedOrderLU`, ``sparse-gmres``); refused
    with the bytes it needs when its LU factors would pass ``lu_max_bytes``
    (their fill is that of one factorisation with the ordering, at the
    start)."""
    from .newton_matrix import NewtonMatrix

    matrix = NewtonMatrix(system, "fixed-order")
    check_lu_bytes(matrix.fixed, options)
    args, words, setups = lu_preconditioned(sun, system, mass, matrix)
    return args, f"sparse-gmres (fill {matrix.fixed.fill / system.pattern.nnz:.3g}): {words}", setups


def check_lu_bytes(fixed, options) -> None:
    """Refuse ``sparse-gmres`` when the LU factors of ``fixed`` (a
    :class:`~.fixed_order_lu.FixedOrderLU`) take more than ``lu_max_bytes``."""
    limit = int(options["lu_max_bytes"])
    if fixed.bytes > limit:
        raise UnknownOptionError(
            f"linear_solver = sparse-gmres needs {fixed.bytes / 1e6:.4g} MB for its LU factors "
            f"({fixed.n} unknowns, {fixed.fill} entries), above lu_max_bytes = {limit}: "
            f"allowed linear_solver = sparse (or auto), or a larger lu_max_bytes")


def lu_preconditioned(sun, system, mass, matrix):
    """scikit-sundae's arguments for IDA's Krylov path on an exact LU:
    GMRES, preconditioned by the LU of the iteration matrix
    ``P = c_j M - J`` at each linear set-up (``J`` the system's analytic
    Jacobian, ``M`` the diagonal ``mass``), factorised as ``M - J / c_j`` by
    ``matrix`` (a :class:`~.newton_matrix.NewtonMatrix`: LAPACK's band LU
    for ``band-gmres``, SuperLU in an ordering computed once for
    ``sparse-gmres``), and Jacobian-vector products ``(c_j M - J) v`` with
    that same ``J``.  With the exact matrix as its preconditioner GMRES
    converges in one iteration (two when ``c_j`` has changed since the
    set-up).  No dense ``n x n`` array is made.  Returns the arguments, the
    solver in words and the set-up counter.

    GMRES applies the preconditioner to each product ``(c_j M - J) v`` it
    has just asked for; while ``c_j`` is that of the set-up, the product is
    ``P v`` and its solve is ``v`` itself, returned without a
    back-substitution (half of them: measured on the default grid)."""
    pattern = system.pattern
    setups = [0]
    # J in CSR for the products, its values taken from the pattern's order
    # by a permutation fixed once (no sparse matrix built per set-up)
    product = pattern.to_csc(np.arange(pattern.nnz, dtype=float)).tocsr()
    order = product.data.astype(np.int64)
    held = {}

    def psetup(t, y, yp, res, cj):
        setups[0] += 1
        values = np.asarray(system.jacobian(t, y), dtype=float)
        matrix.jac = values
        matrix.factor(1.0 / cj, diagonal=mass)
        product.data[:] = values[order]
        held.update(J=product, cj=float(cj), product=None)

    def psolve(t, y, yp, res, rv, zv, cj, delta):
        last = held.get("product")
        if last is not None and cj == held["cj"] and np.array_equal(rv, last[1]):
            zv[:] = last[0]
            return
        zv[:] = matrix.solve(np.asarray(rv, dtype=float)) / held["cj"]

    def jtimes(t, y, yp, res, v, jv, cj):
        jv[:] = cj * mass * v - held["J"] @ v
        held["product"] = (np.array(v), np.array(jv)) if cj == held["cj"] else None

    args = {"linsolver": "gmres", "krylov_dim": 5,
            "precond": sun.ida.IDAPrecond(psetup, psolve),
            "jactimes": sun.ida.IDAJacTimes(None, jtimes)}
    return args, f"GMRES preconditioned by the {matrix.kind} of c_j M - J", setups


def linear_solver_args(pattern, kind: str, lower: int, upper: int,
                       nthreads: int) -> tuple[dict, object, object]:
    """scikit-sundae's linear-solver arguments, ``fill(JJ, values)`` writing
    CSC values in ``pattern`` order into the solver's Jacobian array, and
    for band the :class:`~.band_template.CompactBand` the array is a view of
    (build the solver inside its ``handed_over``; None for sparse, whose
    array is the CSC value array)."""
    if kind == "band":
        from .band_template import CompactBand

        band = CompactBand(pattern, lower, upper)
        return {"linsolver": "band", "lband": lower, "uband": upper}, band.fill, band

    def fill(jj, values):
        jj[:] = values
    return {"linsolver": "sparse", "sparsity": pattern.to_csc(np.ones(pattern.nnz)),
            "nthreads": nthreads}, fill, None


def band_handover(band, library):
    """The context in which a solver fed from ``band`` (a
    :class:`~.band_template.CompactBand`, or None: nothing to do) is built
    and driven: ``band.handed_over(library)``, ``library`` scikit-sundae's
    extension module."""
    from contextlib import nullcontext

    return nullcontext() if band is None else band.handed_over(library)


def direct_solver(pattern, options) -> tuple[dict, object, object, str]:
    """:func:`linear_solver` and :func:`linear_solver_args` for ``pattern``:
    the solver's arguments, ``fill``, the compact band (or None) and the
    choice in words (the run's ``info["linear_solver"]``); CVODE's, whose
    band solver keeps a copy of its band matrix."""
    kind, lower, upper = linear_solver(pattern, options, saved_copy=True)
    solver_args, fill, band = linear_solver_args(pattern, kind, lower, upper,
                                                 int(options["nthreads"]))
    return solver_args, fill, band, f"{kind} (bandwidths {lower}, {upper})"


def settings(options, rtol, atol) -> dict:
    """The keyword arguments both solvers take from the options: the
    tolerances, the BDF order limit and the step controls (times in the
    system's time unit)."""
    order = int(options["max_order"])          # 1..5 (option_specs)
    min_step, max_step = float(options["min_step"]), float(options["max_step"])
    if max_step == 0 and min_step > 0:
        # scikit-sundae compares the two before SUNDIALS reads 0 as
        # unbounded; an infinite bound is the same to SUNDIALS (1/h = 0)
        max_step = math.inf
    return dict(rtol=rtol, atol=atol, max_order=order,
                max_nonlin_iters=int(options["max_nonlin_iters"]),
                max_conv_fails=int(options["max_conv_fails"]),
                first_step=float(options["first_step"]), max_step=max_step,
                min_step=min_step, max_num_steps=LIBRARY_MAX_STEPS)


#: Why the counters scikit-sundae 1.2 does not pass on are missing (it
#: returns only the RHS and Jacobian evaluation counts of SUNDIALS' many).
NOT_REPORTED = "scikit-sundae 1.2 does not pass SUNDIALS' {} on"
UNREPORTED = {"n_err_test_fails": "NumErrTestFails", "n_nonlin_fails": "NumNonlinSolvConvFails",
              "n_nonlin_iters": "NumNonlinSolvIters", "n_lin_iters": "NumLinIters"}


def not_reported(library: str, names=tuple(UNREPORTED)) -> dict:
    """``{counter: why}`` for the counters of ``names`` scikit-sundae does
    not report for ``library`` ("CVode" or "IDA")."""
    return {name: NOT_REPORTED.format(f"{library}Get{UNREPORTED[name]}") for name in names}


def built(make):
    """``make()``, the solver's constructor, without scikit-sundae's warning
    that its own sparse finite-difference Jacobian goes unused (intended:
    the analytic Jacobian is given)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Custom sparse Jacobian")
        return make()


def drive(solver, times, start, options, recorder, name: str, restart=None) -> BackendOutcome:
    """Step a scikit-sundae solver (CVODE or IDA) one internal step at a time
    and interpolate to each output time; ``start()`` initialises it.

    ``restart(t, y)``, when given, re-initialises the solver at an accepted
    state (order 1, no history).  A step that fails by repeated error-test
    or corrector-convergence failures (SUNDIALS status -3 or -4) is then
    retried once from the last accepted step, at most ``max_restarts`` times
    in the run; the restart times are returned in ``extra["restarts"]``.
    A restart that fails again before taking a step is the failure reported,
    and so is a re-initialisation that fails (its result is checked).  The
    message says how many restarts there were, and when.  One-step calls
    that return the time already reached are counted: after
    :data:`STALLED_CALLS` of them in a row the run ends (status -27) with a
    message giving the time, instead of looping."""
    # scikit-sundae prints SUNDIALS' error messages from its wrapper while the
    # solver runs: marked, so that an enclosing LibraryOutput logs them
    with library_call():
        return _drive(solver, times, start, options, recorder, name, restart)


def _drive(solver, times, start, options, recorder, name, restart) -> BackendOutcome:
    res = start()
    if not res.success:
        return BackendOutcome(res.status, f"{name} could not start: {res.message}",
                              n_steps=0, t_fail=float(times[0]))
    t_cur, t_prev = float(times[0]), float(times[0])
    y_cur = None
    steps = 0
    restarts: list[float] = []
    since_restart = 1
    stalled = 0
    t_end = float(times[-1])

    def outcome(status, message, **kw):
        if restarts:
            at = ", ".join(f"{t:.4g}" for t in restarts)
            many = "s" * (len(restarts) > 1)
            message += (f" ({len(restarts)} restart{many} after failed steps, at t = {at})"
                        if status >= 0 else
                        f"; it had restarted {len(restarts)} time{many} after failed steps, "
                        f"at t = {at}")
        out = BackendOutcome(status, message, n_steps=steps, **kw)
        if restarts:
            out.extra["restarts"] = restarts
        return out

    for t_out in times[1:]:
        while t_cur < t_out:
            if steps >= options["max_steps"]:
                return outcome(-1, f"{name} stopped at t = {t_cur:.6g} after "
                               f"max_steps = {steps} steps (last step "
                               f"{t_cur - t_prev:.3g})", t_fail=t_cur, last_step=t_cur - t_prev)
            res = solver.step(t_end, method="onestep", tstop=t_end)
            if not res.success:
                if (restart is not None and res.status in RESTARTABLE and since_restart > 0
                        and y_cur is not None and len(restarts) < options["max_restarts"]):
                    restarts.append(t_cur)
                    since_restart = 0
                    again = restart(t_cur, y_cur)
                    if again is not None and not getattr(again, "success", True):
                        # a solver that cannot be re-initialised must not be stepped on
                        return outcome(getattr(again, "status", -1),
                                       f"{name} could not restart at t = {t_cur:.6g} after a "
                                       f"failed step ({res.message}): "
                                       f"{getattr(again, 'message', '')}",
                                       t_fail=t_cur, last_step=t_cur - t_prev)
                    continue
                return outcome(res.status, f"{name} failed after t = {t_cur:.6g} "
                               f"(last accepted step {t_cur - t_prev:.3g}, "
                               f"{steps} steps): {res.message}",
                               t_fail=t_cur, last_step=t_cur - t_prev)
            if float(res.t) == t_cur:
                # After a normal-mode (interpolated) return, SUNDIALS' next
                # one-step call hands back the step it had already taken
                # instead of taking a new one: not a step.  More than once in
                # a row, the step has fallen below the round-off of t (t + h
                # == t, which SUNDIALS only warns about): no progress is
                # possible, and the run ends there instead of looping.
                stalled += 1
                if stalled > STALLED_CALLS:
                    return outcome(-27, f"{name} made no progress at t = {t_cur:.6g}: its "
                                   f"step fell below the round-off of t after {steps} steps",
                                   t_fail=t_cur, last_step=t_cur - t_prev)
                continue
            stalled = 0
            steps += 1
            since_restart += 1
            t_prev, t_cur = t_cur, float(res.t)
            y_cur = res.y
            recorder.step(t_cur)
        out = solver.step(float(t_out), method="normal")
        if not out.success:
            return outcome(out.status, f"{name} interpolation to t = {t_out:.6g} "
                           f"failed: {out.message}", t_fail=t_cur)
        if recorder.record(float(t_out), out.y):
            return outcome(1, f"stopped by an observer at t = {t_out:.6g}")
    return outcome(0, "reached the final time", last_step=t_cur - t_prev)
