"""``granular-flow stress``: the stiff and extreme cases where method-of-lines
solvers break, run on every available backend, each in a fresh process so
that its peak memory is its own.

A case is a named scene (angle, regularisation, walls, grid, a piecewise-
constant inclination schedule, a start state) with a check of its own
physics; every (case, backend) gives one row: finished or failed (and why),
the error of ``Vs`` against a tight reference of the same case where one is
made, steps, failures, wall time, peak memory, and what the case's check
found.
"""
from __future__ import annotations

import math
import resource
import time as _time
from dataclasses import dataclass, field

import numpy as np

import mol

from ..model.channel import GranularChannel
from ..app.config import RunConfig
from ..model.params import ChannelParams
from ..app.runner import build_system, run
from ..app.solver_tuning import default_tolerances

ADAPTIVE = ("cvode", "ida", "petsc", "scipy-bdf")
#: Step limit per run: a backend crawling at tiny steps fails instead of hanging.
MAX_STEPS = 50_000


@dataclass(frozen=True)
class Case:
    """One stress case.

    ``schedule``: ``((t1, angle1), (t2, angle2), ...)``: the inclination
    jumps to ``angle_k`` at ``t_k`` (``params.angle_deg`` holds before
    ``t1``).  ``start``: ``None`` (rest) or the name of a start field
    (:func:`start_state`).  ``check``: the name of the physics check
    (:data:`CHECKS`).  ``reference``: integrate the case once more with IDA
    at rtol 1e-9 and report each backend's error against it.
    """

    name: str
    group: str
    params: ChannelParams
    t_end: float
    check: str
    schedule: tuple = ()
    start: str | None = None
    reference: bool = True
    methods: tuple = ADAPTIVE
    tolerance: float | None = None   # the check's bound, where it has one
    options: dict = field(default_factory=dict, hash=False, compare=False)


def start_state(case: Case, system: GranularChannel) -> np.ndarray:
    """The case's initial field: rest, or ``"discontinuous"``: 1 sqrt(g d)
    above z = 5 d in the outer half of the channel, 0 elsewhere (a jump in
    both directions)."""
    if case.start is None:
        return system.initial_state()
    if case.start == "discontinuous":
        g = system.grid
        zz, yy = np.meshgrid(g.z_centres, g.y_centres, indexing="ij")
        return np.where((zz < 5.0) & (yy > 0.25 * case.params.width), 1.0, 0.0).ravel()
    raise ValueError(f"unknown start {case.start!r}")


def integrate(case: Case, method: str, rtol: float, atol: float, **options) -> dict:
    """Integrate ``case`` with ``method`` through the run path
    (:func:`~.runner.run`: each jump of the schedule restarts the solve from
    the state reached, so it is not smoothed over), from its start state, on
    the 2-D grid.  Returns the series of Vs, Q, h and the stats."""
    # A fixed-step method's max_steps refuses a grid; only the adaptive ones
    # get the crawl limit.
    limit = {} if method in mol.FIXED_STEP_METHODS else {"max_steps": MAX_STEPS}
    config = RunConfig.of(case.params, backend=method, rtol=rtol, atol=atol, t_end=case.t_end,
                          schedule=case.schedule, reduce=False, options={**limit, **options})
    first = build_system(case.params, reduce=False)
    last = mol.LastState()
    result = run(config, first_system=first, u0=start_state(case, first), observers=[last])
    sol, st = result.solution, result.solution.stats
    failures = None if st.n_err_test_fails is None and st.n_nonlin_fails is None else \
        (st.n_err_test_fails or 0) + (st.n_nonlin_fails or 0)
    return {"t": sol.t, **{k: np.asarray(sol[k]) for k in ("Vs", "Q", "h")},
            "success": sol.success, "message": sol.message, "t_fail": sol.t_fail,
            "last_state": last.u, "last_system": result.system,
            "steps": st.n_steps, "failures": failures, "rhs": st.n_rhs, "jac": st.n_jac,
            "seconds": st.wall_time, "reason": st.reason, "info": sol.info}


# ------------------------------------------------------------------- checks
def check_no_flow(case, run) -> tuple[bool | None, str]:
    creep = GranularChannel(case.params).flow_threshold
    vmax = float(np.max(run["Vs"]))
    return vmax <= creep, f"max Vs = {vmax:.2e} against the creep level {creep:.2e}"


def check_slow_flow(case, run) -> tuple[bool, str]:
    """Just above the threshold a layer of depth about z_c flows below the
    surface (z = 0); the rows that hold it decide whether the grid carries it
    (a graded grid's bed rows, 20 times higher, have no say).  Where z_c lies
    within the surface row the grid cannot, and the case is unresolved."""
    system = GranularChannel(case.params)
    grid, creep = system.grid, system.flow_threshold
    zc = case.params.flowing_depth_estimate
    rows = grid.row_heights(grid.z_lo, grid.z_lo + zc)
    vs = run["Vs"]
    half = vs[np.searchsorted(run["t"], run["t"][-1] / 2)]
    text = (f"Vs(t_end = {run['t'][-1]:g}) = {vs[-1]:.3e}, Vs(t_end/2) = {half:.3e} (creep "
            f"level {creep:.1e}); z_c = {zc:.2g} d over {rows.size} row"
            f"{'s' * (rows.size != 1)} of {rows.min():.2g}"
            f"{f' to {rows.max():.2g}' if rows.size > 1 else ''} d")
    if rows.size < 2:
        return None, text + ": the flowing layer lies within one row, unresolved here"
    return bool(vs[-1] > creep), text


def check_accelerating(case, run) -> tuple[bool, str]:
    """Above mu_2: no steady state; Vs keeps growing to the end."""
    t, vs = run["t"], run["Vs"]
    j = int(np.searchsorted(t, 0.8 * t[-1]))
    growth = (vs[-1] - vs[j]) / vs[-1]
    final_angle = case.schedule[-1][1] if case.schedule else case.params.angle_deg
    steady = case.params.with_(angle_deg=final_angle).has_steady_state
    return (not steady) and growth > 2e-3, (f"Vs grew by {100 * growth:.1f} % over the last fifth "
                                            f"(to {vs[-1]:.3g}); tan(theta) > mu_2: no steady "
                                            f"state exists")


def check_bagnold(case, run) -> tuple[bool, str]:
    """The steady centre-line profile against Bagnold's (2-D -> 1-D as the
    walls vanish).  The steady state comes from Newton from the last state."""
    from ..model.bagnold import bagnold_profile

    system = run["last_system"]
    steady = mol.steady_state(system, run["last_state"])
    if not steady.converged:
        return False, f"the steady-state Newton did not converge (residual {steady.residual:.1e})"
    p = case.params
    z = system.grid.z_centres
    exact = bagnold_profile(z, p.H, p.angle_deg, p.mu_s, p.mu_2, p.I0, p.phi)
    centre = system.observables(0.0, steady.u)["V_centre"]
    err = float(np.max(np.abs(centre - exact)) / np.max(exact))
    text = (f"steady centre-line profile differs from Bagnold's by {100 * err:.2f} % "
            f"(max over z / max V); z_c = {p.flowing_depth_estimate:.3g} d against H = {p.H:g} d")
    if case.tolerance is None:
        return None, text + " (measured, no bound: the walls still reach the centre)"
    return err < case.tolerance, text + f" (bound {100 * case.tolerance:g} %)"


def check_stops(case, run) -> tuple[bool, str]:
    """After the step down below the threshold the flow must stop."""
    t_step = case.schedule[-1][0]
    creep = GranularChannel(case.params).flow_threshold
    after = run["t"] > t_step
    stopped = np.flatnonzero(after & (run["Vs"] <= creep))
    if stopped.size == 0:
        return False, f"Vs still {run['Vs'][-1]:.3e} at t = {run['t'][-1]:g} (creep level {creep:.1e})"
    t_stop = float(run["t"][stopped[0]])
    return True, f"stopped (Vs <= {creep:.1e}) at t = {t_stop:.4g}, {t_stop - t_step:.4g} after the step"


def check_decelerates(case, run) -> tuple[bool, str]:
    t_step = case.schedule[-1][0]
    j = int(np.searchsorted(run["t"], t_step))
    before, end = run["Vs"][j], run["Vs"][-1]
    creep = GranularChannel(case.params).flow_threshold
    return bool(creep < end < before), (f"Vs from {before:.3g} at the step to {end:.3g} at "
                                        f"t = {run['t'][-1]:g}: still flowing, slower")


def check_finishes(case, run) -> tuple[bool, str]:
    return run["success"], f"Vs(t_end) = {run['Vs'][-1]:.4g}, Q(t_end) = {run['Q'][-1]:.4g}"


def check_unstable_detected(case, run) -> tuple[bool, str]:
    limit = run["info"].get("stability_limit_dt")
    detected = (not run["success"]) and run["reason"] in ("unstable", "blow-up")
    return detected, (f"stopped as {run['reason']}; estimated limit dt = {limit:.2g}"
                      if limit else run["message"])


CHECKS = {"no_flow": check_no_flow, "slow_flow": check_slow_flow,
          "accelerating": check_accelerating, "bagnold": check_bagnold, "stops": check_stops,
          "decelerates": check_decelerates, "finishes": check_finishes,
          "unstable_detected": check_unstable_detected}


# -------------------------------------------------------------------- cases
def _coarse(angle, **kw) -> ChannelParams:
    p = ChannelParams(angle, **kw)
    return p.with_(ny=10, nz=max(3, math.ceil(p.H)))


def cases(quick: bool = False) -> list[Case]:
    """Every stress case; ``quick`` gives the fast ones on coarse grids."""
    out = []
    deltas = (1e-3, 1e-5, 1e-7) if quick else tuple(10.0 ** -k for k in range(3, 11))
    for d in deltas:
        p = ChannelParams(28.0, delta=d, eps=d)
        out.append(Case(f"delta=eps={d:.0e}", "regularisation", _coarse(28.0, delta=d, eps=d)
                        if quick else p, 200.0, "finishes"))
    for angle, check in ((20.5, "no_flow"), (20.9, "no_flow"), (21.0, "slow_flow"),
                         (21.5, "slow_flow")):
        t_end = 500.0 if quick else 5000.0
        p = _coarse(angle) if quick else ChannelParams(angle)
        out.append(Case(f"{angle:g} deg", "near the threshold", p, t_end, check,
                        reference=check == "slow_flow"))
    for angle in (33.0, 36.0, 40.0):
        out.append(Case(f"{angle:g} deg", "above mu_2", _coarse(angle) if quick else
                        ChannelParams(angle), 200.0, "accelerating"))
    for label, kw, tol in (("mu_w = 0, H = 20 d", dict(mu_w=0.0, depth=20.0), 0.01),
                           ("W = 100 d, H = 20 d", dict(width=100.0, depth=20.0, ny=20), None),
                           ("W = 1000 d, H = 20 d", dict(width=1000.0, depth=20.0, ny=20), 0.01)):
        p = ChannelParams(28.0, **kw)
        p = p.with_(nz=20 if quick else 40, ny=kw.get("ny", 4 if quick else 10))
        out.append(Case(label, "walls vanish", p, 200.0, "bagnold", reference=False,
                        tolerance=tol))
    if not quick:
        fine = ChannelParams(28.0)
        # No reference: one more run at rtol 1e-9 on 33,250 unknowns would cost
        # more than the four backends together; the backends are compared instead.
        out.append(Case("spacing 0.1 d", "fine grid and long time",
                        fine.with_(ny=95, nz=350), 200.0, "finishes", reference=False))
        out.append(Case("t = 5000", "fine grid and long time", ChannelParams(28.0), 5000.0,
                        "finishes"))
    for method, dt in (("euler", 1e-3), ("rk4", 1e-3)):
        out.append(Case(f"{method} dt = {dt:g}", "explicit past its limit", _coarse(28.0), 10.0,
                        "unstable_detected", reference=False, methods=(method,),
                        options={"dt": dt}))
    base = _coarse(28.0, depth=84.0) if quick else ChannelParams(28.0, depth=84.0)
    out += [Case("28 -> 22 deg at t = 200", "inclination steps", base, 400.0, "decelerates",
                 schedule=((200.0, 22.0),)),
            Case("28 -> 20 deg at t = 200", "inclination steps", base, 400.0, "stops",
                 schedule=((200.0, 20.0),)),
            Case("rest -> 40 deg at t = 10", "inclination steps", base.with_(angle_deg=20.0),
                 210.0, "accelerating", schedule=((10.0, 40.0),))]
    out.append(Case("discontinuous start", "non-smooth start",
                    _coarse(28.0) if quick else ChannelParams(28.0), 50.0, "finishes",
                    start="discontinuous"))
    return out


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far, in MB (Linux: KB units)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_case(case: Case, method: str, reference: dict | None = None) -> dict:
    """One row of the report.  Never raises for a solver failure."""
    start = _time.perf_counter()
    try:
        rtol, atol = default_tolerances(method)
        run = integrate(case, method, rtol=rtol, atol=atol, **case.options)
    except mol.BackendUnavailableError as exc:
        return {"case": case.name, "group": case.group, "backend": method,
                "status": f"unavailable: {exc}", "check": "", "check_ok": None}
    wall = _time.perf_counter() - start
    ok, finding = CHECKS[case.check](case, run)
    err = None
    if reference is not None and run["success"]:
        m = reference["t"] > 0
        rt, rv = reference["t"][m], reference["Vs"][m]
        vs = np.interp(rt, run["t"], run["Vs"])
        err = float(np.max(np.abs(vs - rv) / np.maximum(np.abs(rv), 1e-300)))
    status = "finished" if run["success"] else f"failed: {run['message']}"
    return {"case": case.name, "group": case.group, "backend": method, "status": status,
            "rtol": rtol, "atol": atol, "error_Vs": err, "steps": run["steps"], "failures": run["failures"],
            "restarts": len(run["info"]["restarts"]) if "restarts" in run["info"] else None,
            "rhs": run["rhs"], "jac": run["jac"], "seconds": run["seconds"],
            "wall_seconds": wall, "peak_mb": peak_rss_mb(), "check": finding, "check_ok": ok}


def reference_run(case: Case) -> dict | None:
    if not case.reference:
        return None
    run = integrate(case, "ida", rtol=1e-9, atol=1e-13)
    return run if run["success"] else None
