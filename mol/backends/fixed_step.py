"""Fixed-step integrators: forward Euler and classical RK4 (explicit, one
tableau stepper), backward Euler, BDF2, the trapezoidal rule (``cn``) and
TR-BDF2 (implicit, Newton on a reused LU).

They exist to be compared with the adaptive backends at equal work, so they do
exactly what their names say: every step has the same size ``h``, the largest
``(t_end - t0) / N <= dt`` (so the grid ends on ``t_end``), and no error is
estimated.  Output times between grid points are filled by cubic Hermite
interpolation from the states and derivatives at both ends of the step, whose
error (``O(h^4)``) is below that of every method here.

* Explicit methods estimate the stability limit before stepping: the spectral
  radius ``rho`` of ``df/du`` at the initial state by power iteration (and
  Gershgorin's bound, an upper bound on ``rho``), giving ``h_max = r / rho``
  with ``r`` the method's stability interval on the negative real axis (2 for
  Euler, 2.785 for RK4).  A run past the limit is *detected*: a non-finite
  state, or ``max|u|`` above ``blowup_factor`` times the scale
  ``max(max|u0|, (t_end - t0) max|f(t0, u0)|)``, stops it with a failure that
  states the limit.  Where the stiffness depends on the state the instability
  can saturate instead of growing (a right-hand side with a regularised
  threshold does that: an unstable Euler run stays bounded and wrong), so
  ``h`` is also checked against the limit of ``df/du`` at the current state
  after the first step and every ``stability_check_every`` steps.  Numbers
  from an unstable run are never returned.
* Implicit methods solve ``u - psi - h gamma f(t1, u) = 0`` per step (and
  stage) by Newton on ``I - h gamma J`` (:mod:`.fixed_step_newton`: band LU
  when the pattern is narrow, the Jacobian and its factorisation kept across
  steps while Newton converges, a new Jacobian when it does not, then full
  Newton with a line search).  BDF2 starts with one backward-Euler step; the
  trapezoidal schemes start with ``startup_steps`` of them (Rannacher),
  because the trapezoidal rule does not damp the stiff part of an initial
  state that is out of equilibrium.
* Newton's stopping rule follows the method's own error: Newton stops when
  its remaining error is below ``newton_fraction`` (0.1) of the step's local
  truncation error, estimated from the difference of the corrector and an
  explicit predictor of the step's order (see :mod:`.fixed_step_newton` for
  the constants); rtol and atol only weight the components of that norm,
  and set a floor (``newton_tol``, 0.01 in the weighted norm) that ends
  Newton where the truncation error vanishes.  ``Solution.info`` reports the
  largest ratio of Newton's remaining error to the estimate
  (``newton_error_over_lte_max``).
* Start procedure: a step on which Newton fails (in practice one of the
  first steps from rest) is taken instead as ``start_substeps + 1``
  backward-Euler sub-steps ``h/2^k, h/2^k, h/2^(k-1), ..., h/2`` (``k =
  start_substeps``, 6), each solved from the state before it; the grid
  stays, and ``Solution.info["substepped_steps"]`` lists such steps.
  Leaving an initial state at rest is the hardest solve of such a run (a
  regularised threshold crossed in every cell at once), and it is no easier
  at small steps than at large ones: the first step's guess is the initial
  state at every dt.  A failure says which way to go: for the first step,
  more iterations or sub-steps; for a later one, whose guess is
  extrapolated from the last steps (``O(h^2)`` off or less), a smaller dt.
* There is no error test: ``n_err_test_fails`` is 0 by construction.
"""
from __future__ import annotations

import math

import numpy as np

from ..option_specs import Choice, Integer, Real
from . import fixed_step_newton as newton
from .newton_matrix import NewtonMatrix
from .base import BackendOutcome, UnknownOptionError

OPTIONS = {
    "scheme": "beuler",
    "dt": None,               # the step size (required); the grid uses (t_end - t0)/N <= dt
    "max_newton": 8,          # Newton iterations per modified-Newton stage (implicit)
    "max_newton_full": 150,   # then full-Newton iterations before giving up (implicit)
    "newton_fraction": 0.1,   # Newton's error below this fraction of the truncation error
    "newton_tol": 0.01,       # and a correction below this (weighted RMS norm) ends it too
    "start_substeps": 6,      # first step by sub-steps down to h/2^k if Newton fails (0: never)
    "max_steps": 5_000_000,   # refuse a grid with more steps than this
    "startup_steps": 2,       # cn, trbdf2: backward-Euler steps first (Rannacher)
    "blowup_factor": 1e6,     # explicit: max|u| above this times the scale is a blow-up
    "power_iterations": 40,   # explicit: iterations of the spectral-radius estimate at t0
    "stability_check_every": 10,  # explicit: re-check h against the limit every N steps (0: never)
}
#: Power iterations of each later stability check (warm-started).
POWER_ITERATIONS_WARM = 8

#: Butcher tableaux (A, b, c) of the explicit schemes and the half-length of
#: their stability interval on the negative real axis.
TABLEAUX = {
    "euler": (np.zeros((1, 1)), np.array([1.0]), np.array([0.0]), 2.0),
    "rk4": (np.array([[0, 0, 0, 0], [0.5, 0, 0, 0], [0, 0.5, 0, 0], [0, 0, 1.0, 0]]),
            np.array([1, 2, 2, 1]) / 6.0, np.array([0, 0.5, 0.5, 1.0]), 2.785293563405282),
}
IMPLICIT = ("beuler", "bdf2", "cn", "trbdf2")
#: TR-BDF2's stage fraction, 2 - sqrt(2): both stages then share ``h gamma / 2``.
TRBDF2_GAMMA = newton.TRBDF2_GAMMA
SCHEMES = tuple(TABLEAUX) + IMPLICIT
#: Allowed values of every option (:mod:`mol.option_specs`); ``dt`` in the
#: system's time unit.
OPTION_SPECS = {
    "scheme": Choice(*SCHEMES),
    "dt": Real(0.0, open_low=True, note="the step size"),
    "max_newton": Integer(1),
    "max_newton_full": Integer(1),
    "newton_fraction": Real(0.0, open_low=True, high=1.0, note="of the truncation error"),
    "newton_tol": Real(0.0, open_low=True),
    "start_substeps": Integer(0, 30, "0: no start procedure"),
    "max_steps": Integer(1),
    "startup_steps": Integer(0),
    "blowup_factor": Real(0.0, open_low=True),
    "power_iterations": Integer(1),
    "stability_check_every": Integer(0, note="0: never"),
}
#: Observed order of each scheme (what the convergence tests check).
ORDER = {"euler": 1, "rk4": 4, "beuler": 1, "bdf2": 2, "cn": 2, "trbdf2": 2}


def array_rtol(options) -> bool:
    """rtol per unknown weights Newton's norm as a scalar does."""
    return True


def tolerance_meaning(options, info) -> str:
    """No error control: rtol and atol weight Newton's test only."""
    if options["scheme"] in TABLEAUX:
        return "unused: explicit fixed steps of dt, no error control"
    return "Newton tolerance only (fixed steps of dt, no error control)"


def validate(options) -> None:
    """What the specs cannot say: a fixed-step method needs ``dt`` (its
    range, and every other option's, is :data:`OPTION_SPECS`')."""
    if options["dt"] is None:
        raise UnknownOptionError(f"the fixed-step method {options['scheme']} needs a step "
                                 f"size: dt, {OPTION_SPECS['dt'].allowed}")


def step_grid(t0: float, t_end: float, dt: float) -> tuple[int, float]:
    """Number of steps ``N`` and step ``h = (t_end - t0)/N``, the largest
    such step not above ``dt`` (a relative slack of 1e-12 keeps ``dt = T/N``
    from becoming ``N + 1`` steps by round-off)."""
    n = max(1, math.ceil((t_end - t0) / dt * (1 - 1e-12)))
    return n, (t_end - t0) / n


def spectral_radius(jac_csc, iterations: int) -> tuple[float, float]:
    """Power-iteration estimate of the spectral radius of ``jac_csc`` and
    Gershgorin's upper bound on it (largest absolute row sum)."""
    gershgorin = float(np.max(np.abs(jac_csc).sum(axis=1))) if jac_csc.nnz else 0.0
    return _power(jac_csc, iterations, None)[0], gershgorin


def _power(jac_csc, iterations: int, start) -> tuple[float, np.ndarray]:
    """``iterations`` power iterations from ``start`` (a fixed pseudo-random
    vector if None); returns the estimate ``|J v|`` and the last vector."""
    if start is None:
        start = np.random.default_rng(0).standard_normal(jac_csc.shape[0])
    v = start / np.linalg.norm(start)
    rho = 0.0
    for _ in range(iterations):
        w = jac_csc @ v
        norm = float(np.linalg.norm(w))
        if norm == 0.0:
            return 0.0, v
        rho, v = norm, w / norm
    return rho, v


def _hermite(t, t0, h, u0, f0, u1, f1):
    s = (t - t0) / h
    s2, s3 = s * s, s * s * s
    return ((2 * s3 - 3 * s2 + 1) * u0 + (s3 - 2 * s2 + s) * h * f0
            + (3 * s2 - 2 * s3) * u1 + (s3 - s2) * h * f1)


class _Outputs:
    """Feeds the recorder every output time inside each step."""

    def __init__(self, times, recorder) -> None:
        self.times, self.recorder, self.j = times, recorder, 1

    def emit(self, t0, h, u0, f0, u1, f1) -> bool:
        """Record the outputs in ``(t0, t0 + h]``; ``True`` if an observer stops."""
        t1 = t0 + h
        while self.j < self.times.size and self.times[self.j] <= t1 * (1 + 1e-14):
            t_out = float(self.times[self.j])
            u_out = u1 if abs(t_out - t1) <= 1e-14 * max(1.0, abs(t1)) else \
                _hermite(t_out, t0, h, u0, f0, u1, f1)
            self.j += 1
            if self.recorder.record(t_out, u_out):
                return True
        return False


def run(system, times, u0, rtol, atol, options, recorder) -> BackendOutcome:
    scheme = options["scheme"]
    mask = system.algebraic_mask
    if mask is not None and np.any(mask):
        raise ValueError(f"the fixed-step method {scheme} integrates ODE systems only; this "
                         f"system has {int(np.sum(mask))} algebraic unknowns (use the ODE form)")
    t0, t_end = float(times[0]), float(times[-1])
    n_steps, h = step_grid(t0, t_end, float(options["dt"]))
    if n_steps > options["max_steps"]:
        return BackendOutcome(-1, f"{scheme} with dt = {options['dt']:.3g} needs {n_steps} steps "
                              f"to reach t = {t_end:.6g}, more than max_steps = "
                              f"{options['max_steps']}", n_steps=0, t_fail=t0, last_step=h,
                              extra={"dt": h, "n_grid_steps": n_steps})
    if scheme in TABLEAUX:
        return _explicit(system, times, np.array(u0, float), h, n_steps, options, recorder)
    return _implicit(system, times, np.array(u0, float), h, n_steps, rtol, atol, options,
                     recorder)


def _explicit(system, times, u, h, n_steps, options, recorder) -> BackendOutcome:
    scheme = options["scheme"]
    a, b, c, interval = TABLEAUX[scheme]
    pattern = system.pattern
    t = float(times[0])
    f = system.rhs(t, u)
    rho, gersh = spectral_radius(pattern.to_csc(system.jacobian(t, u)),
                                 int(options["power_iterations"]))
    limit = interval / rho if rho > 0 else math.inf
    info = {"dt": h, "n_grid_steps": n_steps, "spectral_radius": rho,
            "spectral_radius_gershgorin": gersh, "stability_limit_dt": limit,
            "stability_limit_dt_gershgorin": interval / gersh if gersh > 0 else math.inf}
    every = int(options["stability_check_every"])
    vector = None
    scale = max(float(np.max(np.abs(u), initial=0.0)),
                (float(times[-1]) - t) * float(np.max(np.abs(f), initial=0.0)), 1e-300)
    bound = float(options["blowup_factor"]) * scale
    outputs = _Outputs(times, recorder)
    k = np.empty((b.size, u.size))
    for step in range(n_steps):
        k[0] = f
        for i in range(1, b.size):
            k[i] = system.rhs(t + c[i] * h, u + h * (a[i, :i] @ k[:i]))
        u_new = u + h * (b @ k)
        size = float(np.max(np.abs(u_new))) if np.all(np.isfinite(u_new)) else math.inf
        if size > bound:
            what = "a non-finite state" if math.isinf(size) else \
                f"max|u| = {size:.3g} > {bound:.3g} (blowup_factor x scale)"
            return BackendOutcome(
                -4, f"{scheme} blew up at t = {t + h:.6g} (step {step + 1} of {n_steps}, "
                f"h = {h:.3g}): {what}; the estimated stability limit is h <= {limit:.3g} "
                f"(spectral radius {rho:.3g} of df/du at t0; Gershgorin {gersh:.3g})",
                n_steps=step, reason="blow-up", t_fail=t, last_step=h, extra=info)
        if every and (step + 1) % every == 1 % every:
            # The stiffness depends on the state (a regularised threshold
            # saturates), so an unstable run can stay bounded and wrong
            # instead of blowing up: check h against the limit of df/du here.
            # Power iteration approaches rho from below, so h rho_est > r
            # proves h rho > r.
            rho_here, vector = _power(pattern.to_csc(system.jacobian(t + h, u_new)),
                                      POWER_ITERATIONS_WARM, vector)
            if h * rho_here > interval:
                return BackendOutcome(
                    -4, f"{scheme} is unstable at t = {t + h:.6g} (step {step + 1} of "
                    f"{n_steps}): h = {h:.3g} is {h * rho_here / interval:.3g} times the "
                    f"stability limit {interval / rho_here:.3g} there (spectral radius "
                    f"{rho_here:.3g} of df/du; at t0 the limit was {limit:.3g}); the run "
                    f"is stopped, not returned", n_steps=step, reason="unstable",
                    t_fail=t, last_step=h, extra=info)
        f_new = system.rhs(t + h, u_new)
        if outputs.emit(t, h, u, f, u_new, f_new):
            return BackendOutcome(1, f"stopped by an observer at t = {t + h:.6g}",
                                  n_steps=step + 1, extra=info)
        t, u, f = float(times[0]) + (step + 1) * h, u_new, f_new
        recorder.step(t)
    return BackendOutcome(0, "reached the final time", n_steps=n_steps, reason="done",
                          last_step=h, extra=info)


def _implicit(system, times, u, h, n_steps, rtol, atol, options, recorder) -> BackendOutcome:
    scheme = options["scheme"]
    max_newton, max_full = int(options["max_newton"]), int(options["max_newton_full"])
    fraction, floor = float(options["newton_fraction"]), float(options["newton_tol"])
    t_start = float(times[0])
    t = t_start
    f = system.rhs(t, u)
    u_prev = u_prev2 = None
    matrix = NewtonMatrix(system)
    matrix.new_jacobian(t, u)
    outputs = _Outputs(times, recorder)
    count = {"iters": 0, "fails": 0, "ratio": 0.0, "substepped": []}
    info = {"dt": h, "n_grid_steps": n_steps, "linear_solver": matrix.kind,
            "error_test": "none (fixed step)"}

    def stats(status, message, steps, **kw):
        return BackendOutcome(
            status, message, n_steps=steps, n_lin_setups=matrix.n_factor,
            n_nonlin_fails=count["fails"], n_nonlin_iters=count["iters"], n_err_test_fails=0,
            extra={**info, "lu_factorisations": matrix.n_factor,
                   "substepped_steps": count["substepped"],
                   "newton_error_over_lte_max": count["ratio"]}, **kw)

    def implicit(t_stage, guess, psi, hg, pred, factor, fallback=None):
        weights = 1.0 / (rtol * np.abs(guess) + atol)
        tol = newton.Tolerance(matrix, pred, factor, weights, fraction, floor)
        res, failed = newton.solve(system, matrix, t_stage, guess, psi, hg, weights, tol,
                                   max_newton, max_full, fallback)
        count["iters"] += res.iterations
        count["fails"] += failed
        if res.ok and fraction * res.lte > floor:    # where the floor does not decide
            count["ratio"] = max(count["ratio"], res.newton_error / res.lte)
        return res

    def euler(t0, u0, f0, s, guess):
        """One backward-Euler step of size ``s`` from ``(t0, u0)``."""
        return implicit(t0 + s, guess, u0, s, u0 + s * f0, BE_FACTOR, u0)

    def substeps(t1):
        """The step from ``(t, u)`` as backward-Euler sub-steps ``h/2^k, h/2^k,
        h/2^(k-1), ..., h/2``: each starts close to the state before it."""
        k = int(options["start_substeps"])
        sizes = [h / 2 ** k] + [h / 2 ** j for j in range(k, 0, -1)]
        ts, us, fs = t, u, f
        for i, s in enumerate(sizes):
            res = euler(ts, us, fs, s, us)
            if not res.ok:
                return res, ts + s, s
            ts, us, fs = (t1 if i == len(sizes) - 1 else ts + s), res.u, res.f
        return res, t1, sizes[-1]

    def failed(res, t_stage, step, size=None):
        k = int(options["start_substeps"])
        retaken = ("" if size is None else
                   f"; retaken as {k + 1} backward-Euler sub-steps (the smallest h/2^{k}), it "
                   f"failed at one of size {size:.3g}")
        if step == 0:
            advice = ("the first step starts from the initial state at every dt, so a smaller "
                      "dt does not bring Newton's guess closer: allow more iterations "
                      "(max_newton_full)" + ("" if size is not None else
                                             " or the start procedure (start_substeps > 0)"))
        else:
            advice = ("the guess is extrapolated from the last steps, off by O(h^2) or "
                      "less, so a smaller dt brings it closer" +
                      (", as do more sub-steps (start_substeps)" if size is not None else "") +
                      "; or allow more iterations (max_newton_full)")
        return stats(-3, f"{scheme}: Newton did not converge at t = {t_stage:.6g} (step "
                     f"{step + 1} of {n_steps}, h = {h:.3g}) even with a new Jacobian at "
                     f"every iteration and a line search (rate {res.rate:.2f} after "
                     f"{res.iterations} iterations){retaken}: {advice}",
                     step, reason="newton-failure", t_fail=t, last_step=h)

    # Rannacher's start for the trapezoidal schemes: backward-Euler steps damp
    # the stiff part of an initial state out of equilibrium, which the
    # trapezoidal rule (|R(-inf)| = 1) would carry along; a fixed number of
    # them keeps the order two.
    startup = int(options["startup_steps"]) if scheme in ("cn", "trbdf2") else 0
    g = TRBDF2_GAMMA
    for step in range(n_steps):
        t1 = t_start + (step + 1) * h
        # Newton's guess: the polynomial through the last states, quadratic
        # (O(h^3) off) for the second-order schemes once there are three
        if u_prev is None:
            guess = u
        elif u_prev2 is None or scheme == "beuler":
            guess = 2.0 * u - u_prev
        else:
            guess = 3.0 * (u - u_prev) + u_prev2
        # the order-2 predictor of the error estimate: the explicit midpoint
        # rule (first step: none, the estimate is first-order)
        pred2 = None if u_prev is None else u_prev + 2.0 * h * f
        if scheme == "beuler" or step < startup or (scheme == "bdf2" and u_prev is None):
            res = euler(t, u, f, h, guess)
        elif scheme == "bdf2":
            res = implicit(t1, guess, (4.0 * u - u_prev) / 3.0, 2.0 * h / 3.0, pred2,
                           newton.predictor_factor(newton.ERROR_CONSTANT["bdf2"], -1 / 3), u)
        elif scheme == "cn":
            pred, factor = (u + h * f, BE_FACTOR) if pred2 is None else \
                (pred2, newton.predictor_factor(newton.ERROR_CONSTANT["cn"], -1 / 3))
            res = implicit(t1, guess, u + 0.5 * h * f, 0.5 * h, pred, factor, u)
        else:   # TR-BDF2: a trapezoidal stage to t + g h, then BDF2 through it
            hg = 0.5 * g * h
            if u_prev is None:
                pred, factor = u + g * h * f, BE_FACTOR
            else:   # the quadratic through u_prev, u and f, at t + g h
                pred = u + g * h * f + g * g * (u_prev - u + h * f)
                factor = newton.predictor_factor(g ** 3 / 12, -g * g * (1 + g) / 6)
            if u_prev2 is None:
                stage_guess = u + g * (guess - u)
            else:   # the quadratic through the last three states, at t + g h
                stage_guess = (u + 0.5 * g * (3.0 * u - 4.0 * u_prev + u_prev2)
                               + 0.5 * g * g * (u - 2.0 * u_prev + u_prev2))
            res = implicit(t + g * h, stage_guess, u + hg * f, hg, pred, factor, u)
            t_stage = t + g * h
            if res.ok:
                stage = res.u
                pred, factor = (u + h * f, BE_FACTOR) if pred2 is None else \
                    (pred2, newton.predictor_factor(newton.ERROR_CONSTANT["trbdf2"], -1 / 3))
                # the guess extrapolated through u and the stage: closer than the
                # one from the last steps
                psi = (stage - (1 - g) ** 2 * u) / (g * (2 - g))
                res = implicit(t1, u + (stage - u) / g, psi, hg, pred, factor, stage)
                t_stage = t1
        if not res.ok and int(options["start_substeps"]) > 0:
            count["substepped"].append(step)
            res, t_stage, size = substeps(t1)
            if not res.ok:
                return failed(res, t_stage, step, size)
        if not res.ok:
            return failed(res, t_stage if scheme == "trbdf2" and step >= startup else t1, step)
        u_new, f_new = res.u, res.f
        if outputs.emit(t, h, u, f, u_new, f_new):
            return stats(1, f"stopped by an observer at t = {t1:.6g}", step + 1)
        u_prev2, u_prev, u, f, t = u_prev, u, u_new, f_new, t1
        recorder.step(t)
    return stats(0, "reached the final time", n_steps, reason="done", last_step=h)


#: The truncation error of a backward-Euler step per unit of its difference
#: from the explicit Euler predictor: C / (C - c) with C = 1/2, c = -1/2.
BE_FACTOR = newton.predictor_factor(newton.ERROR_CONSTANT["beuler"], -0.5)
