"""The estimated duration of each long command, from what it is about to run
(grids, methods, settings, t_end) and the cost model
(:mod:`~problems.granular.app.cost_model`).  Every function returns the
command's :class:`~problems.granular.app.cost_model.Estimate` and the
estimated seconds of each row in the order the rows run (for the progress
lines).  Times in sqrt(d/g), durations in seconds."""
from __future__ import annotations

from ..app import cost_model as cm
from ..app.cost_model import unknowns
from ..app.solver_tuning import default_tolerances
from . import converged as pde
from ..model.params import ChannelParams

#: Computing the converged solution of a scene outside the package's table:
#: three runs of the reference family, about 3 minutes at 28 deg on 2 cores.
CONVERGED_SECONDS = 180.0
#: ``work_point`` repeats a run while it takes under this many seconds.
REPEAT_BELOW = 2.0


def _converged_seconds(params: ChannelParams, times) -> float:
    if pde._default_scene(params) and pde.from_table(params.angle_deg, times) is not None:
        return 0.0
    return CONVERGED_SECONDS


def _reference_cached(params: ChannelParams, times, cache, rtol: float) -> bool:
    from . import study

    atol = rtol * study.REFERENCE_ATOL / study.REFERENCE_RTOL
    key = cache.key(study._definition(params, times, "time", rtol=rtol, atol=atol))
    return (cache.directory / f"{key}.npz").exists()


def _time_reference_seconds(n: int, t_end: float, rtol: float) -> float:
    """The time reference: CVODE at ``rtol`` and at ``10 rtol``."""
    return (cm.solve_seconds("cvode", n, t_end, rtol=rtol)
            + cm.solve_seconds("cvode", n, t_end, rtol=10 * rtol))


def study(params: ChannelParams, specs, times, cache, *, adaptive, fixed, tolerances, dts,
          repeats: int, ref_rtol: float):
    """``granular-flow study`` (:func:`~.study.run_study`'s rows: the grids
    from the fewest unknowns up, the adaptive settings, then the fixed-step
    ones)."""
    from . import study as st

    t_end = float(times[-1])
    grids = sorted(((spec, st.grid_of(params, spec)) for spec in specs),
                   key=lambda g: unknowns(g[1]))
    before = _converged_seconds(params, times)
    rows = []
    for spec, p in grids:
        n = unknowns(p)
        if not _reference_cached(p, times, cache, ref_rtol):
            before += _time_reference_seconds(n, t_end, ref_rtol)
        for method in adaptive:
            for rtol in tolerances:
                if not st.available(method):
                    rows.append(0.0)
                    continue
                # a run stops at the study's step limit
                est = cm.steps(method, t_end, rtol=rtol)
                one = (cm.solve_seconds(method, n, t_end, rtol=rtol)
                       * min(est, st.ADAPTIVE_MAX_STEPS) / max(est, 1.0))
                rows.append(one * (repeats if one < REPEAT_BELOW else 1))
        for method in fixed:
            for dt in dts:
                one = cm.solve_seconds(method, n, t_end, dt=dt)
                rows.append(one * (repeats if one < REPEAT_BELOW else 1))
    extra = "time references and the converged solution: " + cm.duration(before) \
        if before else "references cached"
    total = cm.process_seconds() + before + sum(rows)
    return (cm.Estimate(total, len(rows), max(unknowns(p) for _, p in grids), t_end, extra),
            rows, before)


def budget(params: ChannelParams, times, cache):
    """``granular-flow budget``: per part of :data:`~.budget.PARTS`, the
    scene at rtol 1e-8, the time ladder, the space part's three grids (a
    quarter, once and four times the unknowns), the regularisation's two
    runs, the doubled depth, the total at the default rtol."""
    from . import budget as bg
    from . import study as st

    t_end, n = float(times[-1]), unknowns(params)
    before = _converged_seconds(params, times)
    if not _reference_cached(params, times, cache, st.REFERENCE_RTOL):
        before += _time_reference_seconds(n, t_end, st.REFERENCE_RTOL)

    def ida(scale, rtol=bg.BUDGET_RTOL):
        return cm.solve_seconds("ida", n * scale, t_end, rtol=rtol)

    parts = [ida(1), sum(ida(1, r) for r in bg.TIME_LADDER), ida(0.25) + ida(1) + ida(4),
             2 * ida(1), ida(2), ida(1, bg.DEFAULT_RTOL)]
    extra = ("time reference and converged solution: " + cm.duration(before)) if before else ""
    total = cm.process_seconds() + before + sum(parts)
    runs = 1 + len(bg.TIME_LADDER) + 3 + 2 + 1 + 1
    return cm.Estimate(total, runs, 4 * n, t_end, extra), parts, before


def reproduce(spacing, backend: str):
    """``granular-flow reproduce``: one run per angle to :data:`~.reproduce.T_END`
    at rtol 1e-6, then the steady state by Newton (a few Jacobian solves)."""
    from . import reproduce as rp

    rows, largest = [], 0
    for angle in rp.ANGLES:
        n = unknowns(rp.scene(angle, spacing))
        largest = max(largest, n)
        rows.append(cm.solve_seconds(backend, n, rp.T_END, rtol=1e-6))
    extra = cm.model().get("reproduce_extra_seconds", 0.0)
    total = cm.process_seconds() + sum(rows) + extra
    return (cm.Estimate(total, len(rows), largest, rp.T_END,
                        f"figures and steady states about {cm.duration(extra)}"), rows)


def stress(cases, methods, jobs: int):
    """``granular-flow stress``: every case's reference (IDA at rtol 1e-9),
    then every (case, backend) at its default tolerances, each in a fresh process,
    ``jobs`` at a time."""
    from . import stress as sm
    from . import study as st

    proc = cm.process_seconds()
    refs, rows = [], []
    for case in cases:
        n = unknowns(case.params)
        refs.append(proc + cm.solve_seconds("ida", n, case.t_end, rtol=1e-9)
                    if case.reference else 0.0)
        for m in case.methods:
            if methods and m not in methods and m not in ("euler", "rk4"):
                continue
            dt = case.options.get("dt")
            if not st.available(m):       # its process starts and reports it unavailable
                one = 0.0
            elif dt is not None:
                one = cm.solve_seconds(m, n, case.t_end, dt=dt)
            else:
                rtol = default_tolerances(m)[0]
                est = cm.steps(m, case.t_end, rtol=rtol)
                one = cm.solve_seconds(m, n, case.t_end, rtol=rtol) * min(
                    est, sm.MAX_STEPS) / max(est, 1.0)
            rows.append(proc + one)
    total = proc + (sum(refs) + sum(rows)) / max(1, min(jobs, 2))
    largest = max(unknowns(c.params) for c in cases)
    t_end = max(c.t_end for c in cases)
    return (cm.Estimate(total, len(rows), largest, t_end,
                        f"{sum(r > 0 for r in refs)} references first; {jobs} process"
                        f"{'es' if jobs > 1 else ''} at a time"),
            rows, sum(refs))
