"""Fixed-step against adaptive at equal error: the time ratio and the step
ratio, told apart.

A curve is one (method, grid) of the study over its ladder of settings
(loosest first: rtol or dt descending).  Along a curve the error is taken
as a power of the cost between neighbouring runs (straight in log-log), and
the cost at which the curve reaches a target is the least cost on that
polyline where the error is at most the target: a run within the target, or
a crossing interpolated between two neighbouring runs on either side of it.
A family's cost (adaptive or fixed-step) is its cheapest curve's.

The cost is either the solve time or the accepted steps, each on its own
curve, so a target has a *time ratio* (fixed-step / adaptive, what a user
waits) and a *step ratio* (what the methods need).  Their quotient is the
part of the time ratio that is the implementations' cost per step (their
linear algebra, Newton iterations, glue), not the method.

When the loosest run of the winning curve is already within the target,
the curve reaches it at most at that cost (``bound``): a ratio over such a
denominator is a lower bound, over such a numerator an upper bound.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .study import KEYS

#: The two costs of a run: solve time (seconds) and accepted steps.
MEASURES = ("seconds", "steps")


@dataclass(frozen=True)
class Reach:
    """Where a family reaches a target: the cost, the winning curve
    (method, grid spec) and whether the cost is an upper bound."""

    cost: float
    method: str
    grid: str
    bound: bool

    def cost_text(self, measure: str) -> str:
        cost = f"{self.cost:.3g} s" if measure == "seconds" else f"{self.cost:.0f} steps"
        return f"{'<= ' if self.bound else ''}{cost}"

    def text(self, measure: str) -> str:
        return f"{self.cost_text(measure)} ({self.method} on {self.grid})"


def error_of(row, key: str | None, kind: str = "total") -> float:
    """The row's error of ``key`` (None: the worse of Vs and Q)."""
    if key is None:
        return max(row.error(kind, k) for k in KEYS)
    return row.error(kind, key)


def cost_of(row, measure: str) -> float:
    value = row.point.seconds if measure == "seconds" else row.point.steps
    return math.nan if value is None else float(value)


def _setting_value(setting: str) -> float:
    try:
        return float(setting.partition("=")[2])
    except ValueError:
        return math.nan


def curves(rows, fixed: bool, key: str | None, measure: str, kind: str = "total") -> dict:
    """``{(method, grid): [(cost, error), ...]}`` of the successful runs of
    one family, loosest setting first; runs without a positive finite cost or
    error are left out (log-log needs both)."""
    out: dict = {}
    for r in rows:
        if not r.point.ok or r.fixed != fixed:
            continue
        cost, err = cost_of(r, measure), error_of(r, key, kind)
        if cost > 0 and err > 0 and math.isfinite(cost) and math.isfinite(err):
            out.setdefault((r.point.method, r.grid.spec), []).append(
                (_setting_value(r.point.setting), cost, err))
    return {name: [(c, e) for _, c, e in sorted(points, key=lambda p: -p[0])]
            for name, points in out.items()}


def reach(points, target: float) -> tuple[float, bool] | None:
    """The least cost at which the polyline ``points`` [(cost, error), ...]
    (ladder order, log-log straight between neighbours) has error <= target,
    and whether it is the first point's (an upper bound); None if never."""
    best = None
    for i, (cost, err) in enumerate(points):
        if err <= target and (best is None or cost < best[0]):
            best = (cost, i == 0)
    lt = math.log(target)
    for (c0, e0), (c1, e1) in zip(points, points[1:]):
        if (e0 - target) * (e1 - target) < 0:
            s = (lt - math.log(e0)) / (math.log(e1) - math.log(e0))
            cost = math.exp(math.log(c0) + s * (math.log(c1) - math.log(c0)))
            if best is None or cost < best[0]:
                best = (cost, False)
    return best


def cheapest_reach(rows, target: float, key: str | None, fixed: bool, measure: str,
                   kind: str = "total") -> Reach | None:
    """The family's cheapest curve at ``target`` in ``measure``."""
    found = None
    for (method, grid), points in curves(rows, fixed, key, measure, kind).items():
        got = reach(points, target)
        if got and (found is None or got[0] < found.cost):
            found = Reach(cost=got[0], method=method, grid=grid, bound=got[1])
    return found


def _ratio(fixed: Reach | None, adaptive: Reach | None) -> dict | None:
    """fixed / adaptive, with what the bounds make of it: ``"at least"``
    (only the adaptive cost is a bound), ``"at most"`` (only the fixed-step
    one), ``"bounds"`` (both: neither way is known) or ``"about"``."""
    if fixed is None or adaptive is None:
        return None
    how = {(False, False): "about", (False, True): "at least", (True, False): "at most",
           (True, True): "bounds"}[fixed.bound, adaptive.bound]
    return {"value": fixed.cost / adaptive.cost, "how": how}


def _steps_on(rows, target: float, key: str | None, fixed: bool, won: Reach | None,
              kind: str) -> Reach | None:
    """The steps at ``target`` along the curve that won in time (``won``)."""
    if won is None:
        return None
    points = curves(rows, fixed, key, "steps", kind).get((won.method, won.grid))
    got = reach(points, target) if points else None
    return Reach(cost=got[0], method=won.method, grid=won.grid, bound=got[1]) if got else None


def equal_error(rows, target: float, key: str | None, kind: str = "total") -> dict:
    """At ``target``: each family's reach in time and in steps (each its own
    cheapest curve) with the time ratio and the step ratio; and
    ``per_step``: on the fastest curve of each family, the steps it takes to
    the target and the seconds per step there, whose ratio is the
    implementations' part of the time ratio (time ratio = that curve's step
    ratio x the cost-per-step ratio)."""
    out = {}
    for measure in MEASURES:
        a = cheapest_reach(rows, target, key, False, measure, kind)
        f = cheapest_reach(rows, target, key, True, measure, kind)
        out[measure] = {"adaptive": a, "fixed-step": f, "ratio": _ratio(f, a)}
    per = {}
    for name, fixed in (("adaptive", False), ("fixed-step", True)):
        won = out["seconds"][name]
        steps = _steps_on(rows, target, key, fixed, won, kind)
        per[name] = won.cost / steps.cost if won and steps else None
    per["ratio"] = (per["fixed-step"] / per["adaptive"]
                    if per["adaptive"] and per["fixed-step"] else None)
    out["per_step"] = per
    return out


def ratio_text(ratio: dict | None) -> str:
    if ratio is None:
        return "—"
    sign = {"about": "", "at least": ">= ", "at most": "<= ", "bounds": "~"}[ratio["how"]]
    return f"{sign}{ratio['value']:.3g}"


def per_step_text(result: dict) -> str:
    """Seconds per step on the fastest curves, adaptive and fixed-step, and
    their ratio (fixed-step / adaptive)."""
    per = result["per_step"]
    if per["ratio"] is None:
        return "—"
    return (f"{1e3 * per['adaptive']:.3g} / {1e3 * per['fixed-step']:.3g} ms "
            f"({per['ratio']:.3g})")


def as_record(result: dict) -> dict:
    """``result`` of :func:`equal_error` as plain data (the JSON summary)."""
    def reach_of(r):
        return None if r is None else {"cost": r.cost, "method": r.method, "grid": r.grid,
                                       "upper_bound": r.bound}
    return {**{m: {"adaptive": reach_of(result[m]["adaptive"]),
                   "fixed-step": reach_of(result[m]["fixed-step"]),
                   "ratio_fixed_over_adaptive": result[m]["ratio"]} for m in MEASURES},
            "seconds_per_step_on_fastest": result["per_step"]}


def verdict(result: dict, what: str) -> str:
    """One sentence: the time ratio and the step ratio at ``what`` (e.g.
    "total error 0.001 in both Vs and Q"), and the cost-per-step part."""
    t, s = result["seconds"], result["steps"]
    if t["ratio"] is None and s["ratio"] is None:
        missing = [name for name in ("adaptive", "fixed-step") if t[name] is None]
        who = f"{missing[0]} run" if len(missing) == 1 else "run"
        return f"At equal {what}: no {who} reaches it."
    parts = []
    for label, m, r in (("the time", "seconds", t), ("the steps", "steps", s)):
        if r["ratio"] is not None:
            f, a = r["fixed-step"], r["adaptive"]
            parts.append(f"{ratio_text(r['ratio'])} times {label} ({f.method} on {f.grid}, "
                         f"{f.cost_text(m)}, against {a.method} on {a.grid}, {a.cost_text(m)})")
    per = result["per_step"]
    tail = (f"; a step costs {1e3 * per['fixed-step']:.3g} ms on the fastest fixed-step curve "
            f"and {1e3 * per['adaptive']:.3g} ms on the fastest adaptive one (ratio "
            f"{per['ratio']:.3g}): the implementations' part, not the methods'"
            if per["ratio"] else "")
    return f"At equal {what}, fixed-step takes " + " and ".join(parts) + tail + "."


@dataclass(frozen=True)
class _Point:
    method: str
    setting: str
    seconds: float
    steps: int | None
    status: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"


@dataclass(frozen=True)
class _Grid:
    spec: str


@dataclass(frozen=True)
class CsvRow:
    """A row of a study's ``work_precision.csv``, with what :func:`equal_error`
    reads of a :class:`.study.StudyRow`."""

    point: _Point
    grid: _Grid
    total: dict
    time: dict

    @property
    def fixed(self) -> bool:
        import mol

        return self.point.method.split(":")[0] in mol.FIXED_STEP_METHODS

    def error(self, kind: str, key: str) -> float:
        return (self.total if kind == "total" else self.time)[key] if self.point.ok else math.nan


def rows_of_csv(path) -> list:
    """The rows of a study's ``work_precision.csv`` (:class:`CsvRow`)."""
    import csv

    def num(text):
        return float(text) if text else math.nan

    with open(path, newline="") as fh:
        return [CsvRow(point=_Point(r["method"], r["setting"], num(r["seconds"]),
                                    int(r["steps"]) if r["steps"] else None, r["status"]),
                       grid=_Grid(r["grid"]),
                       total={k: num(r[f"error_total_{k}"]) for k in KEYS},
                       time={k: num(r[f"error_{k}"]) for k in KEYS})
                for r in csv.DictReader(fh)]

