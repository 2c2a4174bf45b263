"""The work-precision study's summary, table, CSV and figures
(:func:`.study.run_study`'s rows).

Errors are the largest relative errors of the study (``StudyRow.error``):
*total* against the converged solution of the PDE from t = 1, *space* the
grid's time reference against it, *time* against the grid's time reference.
"""
from __future__ import annotations

import csv
import math

from mol.accuracy import csv_columns

from . import equal_error as eq
from .study import KEYS

#: Targets of the summary (largest relative total error, per observable).
TARGETS = (1e-2, 3e-3, 1e-3, 3e-4)
#: Target of the headline: both Vs and Q within it.
HEADLINE_TARGET = 1e-3
#: Targets of the time-integration-alone comparison on the scene's own grid.
TIME_TARGETS = (1e-3, 1e-4)
NEW_COLUMNS = ("grid", "unknowns", "error_total_Vs", "error_total_Q", "error_space_Vs",
               "error_space_Q")
#: Columns after :data:`NEW_COLUMNS`: solve time per step and the counters
#: :func:`mol.accuracy.csv_columns` does not have.
COUNTER_COLUMNS = ("seconds_per_step", "lin_setups", "nonlin_iters")


def _worst(row, kind: str = "total") -> float:
    return max(row.error(kind, k) for k in KEYS)


def _value(row, key: str | None, kind: str = "total") -> float:
    return _worst(row, kind) if key is None else row.error(kind, key)


#: A run joins the Pareto front when its error is below every faster run's by
#: more than this factor: smaller gains are below what the errors resolve
#: (the time references' own error, the converged solution's uncertainty).
PARETO_GAIN = 0.99


def pareto(rows, key: str | None = None, kind: str = "total") -> list:
    """The lower envelope of error against solve time: the successful rows,
    fastest first, each with an error (of ``key``, or of the worse of Vs and
    Q for None) below :data:`PARETO_GAIN` times every faster one's."""
    good = sorted((r for r in rows if r.point.ok and math.isfinite(_value(r, key, kind))),
                  key=lambda r: r.point.seconds)
    front, best = [], math.inf
    for r in good:
        if _value(r, key, kind) < PARETO_GAIN * best:
            front.append(r)
            best = _value(r, key, kind)
    return front


def cheapest(rows, target: float, key: str | None = None, fixed: bool | None = None,
             kind: str = "total"):
    """The fastest successful row whose error (of ``key``; None: both) is
    at most ``target``; ``fixed`` restricts to fixed-step (True) or adaptive
    (False) methods."""
    good = [r for r in rows if r.point.ok and _value(r, key, kind) <= target
            and (fixed is None or r.fixed == fixed)]
    return min(good, key=lambda r: r.point.seconds) if good else None


def describe(row, key: str | None = None, kind: str = "total") -> str:
    if row is None:
        return "none reaches it"
    err = (f"error Vs {row.error(kind, 'Vs'):.1e}, Q {row.error(kind, 'Q'):.1e}" if key is None
           else f"error {row.error(kind, key):.1e}")
    return f"{row.point.method} {row.point.setting} on {row.grid.label}, {row.point.seconds:.3g} s ({err})"


def _entry(row, kind="total") -> dict | None:
    if row is None:
        return None
    return {"method": row.point.method, "setting": row.point.setting, "grid": row.grid.spec,
            "cells": [row.grid.params.cells_y, row.grid.params.cells_z],
            "seconds": row.point.seconds,
            **{f"error_{kind}_{k}": row.error(kind, k) for k in KEYS}}


def summarise(rows, uncertainty: dict, scene_grid: str | None = None) -> dict:
    """The cheapest (grid, method, setting) for each target and observable,
    adaptive and fixed-step side by side; the headline at
    :data:`HEADLINE_TARGET` in both observables; and the time-alone
    comparison on the scene's own grid (``scene_grid``) as before.
    ``uncertainty``: the converged solution's own relative uncertainty per
    observable; a target below twice it is marked as not resolvable."""
    table, lines = {}, []
    lines.append("| target | observable | fastest adaptive | fastest fixed-step | ratio |")
    lines.append("|---|---|---|---|---|")
    for target in TARGETS:
        for key in KEYS:
            a, f = cheapest(rows, target, key, False), cheapest(rows, target, key, True)
            ratio = f.point.seconds / a.point.seconds if a and f else None
            note = (" (below twice the converged solution's uncertainty "
                    f"{uncertainty[key]:.1e}: not resolvable)") if target < 2 * uncertainty[key] else ""
            table[f"{target:g}/{key}"] = {"adaptive": _entry(a), "fixed-step": _entry(f),
                                          "ratio_fixed_over_adaptive": ratio,
                                          "resolvable": not note}
            lines.append(f"| {target:g}{note} | {key} | {describe(a, key)} | {describe(f, key)} | "
                         + (f"{ratio:.1f} |" if ratio else "— |"))
    lines += ["", *equal_error_lines(rows, uncertainty, table)]
    a = cheapest(rows, HEADLINE_TARGET, None, False)
    f = cheapest(rows, HEADLINE_TARGET, None, True)
    ratio = f.point.seconds / a.point.seconds if a and f else None
    both = eq.equal_error(rows, HEADLINE_TARGET, None)
    headline = (f"Total error {HEADLINE_TARGET:g} in both Vs and Q: fastest adaptive "
                f"{describe(a)}; fastest fixed-step {describe(f)}"
                + (f"; ratio fixed-step / adaptive {ratio:.1f}." if ratio else ".") + " "
                + eq.verdict(both, f"total error {HEADLINE_TARGET:g} in both Vs and Q"))
    time_lines, time_table = [], {}
    own = [r for r in rows if r.grid.spec == scene_grid] if scene_grid else []
    for target in TIME_TARGETS:
        ta, tf = (cheapest(own, target, "Vs", fx, kind="time") for fx in (False, True))
        tr = tf.point.seconds / ta.point.seconds if ta and tf else None
        # one grid: the step ratio is the methods' alone, free of the space error
        same = eq.equal_error(own, target, "Vs", kind="time")
        time_table[f"{target:g}"] = {"adaptive": _entry(ta, "time"),
                                     "fixed-step": _entry(tf, "time"),
                                     "ratio_fixed_over_adaptive": tr,
                                     "equal_error": eq.as_record(same)}
        if own:
            time_lines.append(
                f"- time integration alone on {own[0].grid.label}, target {target:g} in Vs: "
                f"fastest adaptive {describe(ta, 'Vs', 'time')}; fastest fixed-step "
                f"{describe(tf, 'Vs', 'time')}" + (f"; ratio {tr:.1f}" if tr else "") + ". "
                + eq.verdict(same, f"time error {target:g} in Vs"))
    return {"targets": table, "headline": {"target": HEADLINE_TARGET, "adaptive": _entry(a),
                                           "fixed-step": _entry(f),
                                           "ratio_fixed_over_adaptive": ratio,
                                           "equal_error": eq.as_record(both)},
            "time_alone": time_table, "lines": lines, "headline_line": headline,
            "time_lines": time_lines}


def equal_error_lines(rows, uncertainty: dict, table: dict) -> list:
    """The time ratio and the step ratio at equal total error per target and
    observable (:mod:`.equal_error`), as a markdown table; each target's
    record goes into ``table[f"{target:g}/{key}"]["equal_error"]``."""
    lines = ["At equal error, interpolated along each (method, grid) curve (error against "
             "solve time, and against accepted steps, straight in log-log between "
             "neighbouring settings), the cheapest curve of each family in time and, apart, "
             "in steps. The step ratio is the methods' merit; the seconds per step on the "
             "fastest curves (adaptive / fixed-step, their ratio) the implementations' cost "
             "(<=: the curve's loosest run is already within the target, so a ratio over it "
             "is a bound: >= or <=, ~ when both are):",
             "",
             "| target | observable | time: adaptive | time: fixed-step | time ratio | "
             "steps: adaptive | steps: fixed-step | step ratio | cost per step, fastest |",
             "|---|---|---|---|---|---|---|---|---|"]
    for target in TARGETS:
        for key in KEYS:
            res = eq.equal_error(rows, target, key)
            table.setdefault(f"{target:g}/{key}", {})["equal_error"] = eq.as_record(res)
            note = " (not resolvable)" if target < 2 * uncertainty[key] else ""
            cells = []
            for m in eq.MEASURES:
                cells += [r.text(m) if r else "none reaches it"
                          for r in (res[m]["adaptive"], res[m]["fixed-step"])]
                cells.append(eq.ratio_text(res[m]["ratio"]))
            lines.append(f"| {target:g}{note} | {key} | {' | '.join(cells)} | "
                         f"{eq.per_step_text(res)} |")
    return lines


def _num(x: float) -> str:
    return "" if not math.isfinite(x) else f"{x:.4e}"


def _count(value, missing: str = "") -> str:
    """A counter as text: ``missing`` where the backend reports none (None)."""
    return missing if value is None else str(value)


def write_csv(rows, path) -> None:
    """The columns of :func:`mol.accuracy.write_csv` (time errors), then
    :data:`NEW_COLUMNS` and :data:`COUNTER_COLUMNS`; errors empty for a failed
    run, a counter empty where the backend reports none."""
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(csv_columns(KEYS) + NEW_COLUMNS + COUNTER_COLUMNS)
        for r in rows:
            p, c = r.point, r.counters
            wr.writerow([p.method, p.setting, *(_num(p.error(k)) for k in KEYS),
                         f"{p.seconds:.4g}", p.steps if p.steps is not None else "",
                         p.rhs_evals, p.jac_evals, p.status, r.grid.spec, r.grid.unknowns,
                         *(_num(r.error("total", k)) for k in KEYS),
                         *(_num(r.grid.space[k]) for k in KEYS),
                         _num(r.seconds_per_step), _count(c["n_lin_setups"]),
                         _count(c["n_nonlin_iters"])])


#: The counters of the table after the solve time: the method's work (steps,
#: evaluations, linear set-ups, Newton iterations) and the implementation's
#: cost of a step; "n/a" where a backend does not report one.
TABLE_COUNTERS = ("steps", "ms/step", "RHS", "Jac", "lin set-ups", "Newton iters")


def markdown_table(rows) -> str:
    """Every run: its errors, solve time, :data:`TABLE_COUNTERS` and status."""
    head = ["grid", "unknowns", "method", "setting", "total Vs", "total Q", "space Vs",
            "space Q", "time Vs", "time Q", "solve [s]", *TABLE_COUNTERS, "status"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        e = [f"{r.error(kind, k):.2e}" if r.point.ok else "—"
             for kind in ("total", "space", "time") for k in KEYS]
        p, c = r.point, r.counters
        per_step = r.seconds_per_step
        work = [f"{p.seconds:.3g}" if math.isfinite(p.seconds) else "n/a",
                _count(p.steps, "n/a"),
                f"{1e3 * per_step:.3g}" if math.isfinite(per_step) else "n/a",
                *(_count(c[name], "n/a")
                  for name in ("n_rhs", "n_jac", "n_lin_setups", "n_nonlin_iters"))]
        out.append(f"| {r.grid.spec} | {r.grid.unknowns} | {p.method} | {p.setting} | "
                   f"{' | '.join(e)} | {' | '.join(work)} | {p.status} |")
    return "\n".join(out)


def plot_total(rows, path, title: str, uncertainty: dict) -> None:
    """Total error of Vs and of Q against solve time: one curve per (method,
    grid), colour per method, marker per grid; the Pareto front drawn; the
    converged solution's uncertainty as a grey line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(r.point.method for r in rows))
    grids = list(dict.fromkeys(r.grid.spec for r in rows))
    colours = {m: f"C{j % 10}" for j, m in enumerate(methods)}
    markers = dict(zip(grids, "o^sDvP*Xh<>"))
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
    for ax, key in zip(axes, KEYS):
        for m in methods:
            for g in grids:
                good = [r for r in rows if r.point.method == m and r.grid.spec == g
                        and r.point.ok and r.error("total", key) > 0]
                if good:
                    fixed = good[0].fixed
                    ax.loglog([r.point.seconds for r in good],
                              [r.error("total", key) for r in good],
                              ls="--" if fixed else "-", marker=markers[g], ms=4, lw=0.8,
                              color=colours[m], alpha=0.8,
                              label=m if g == grids[0] else None)
        front = pareto(rows, key)
        if front:
            ax.step([r.point.seconds for r in front], [r.error("total", key) for r in front],
                    where="post", color="k", lw=2, alpha=0.6, label="Pareto front")
        ax.axhline(uncertainty[key], color="grey", lw=0.8, ls=":",
                   label="converged solution's uncertainty")
        ax.set_xlabel("solve time [s]")
        ax.set_ylabel(f"max relative error of {key}(t), t >= 1, against the converged PDE solution")
        ax.grid(True, which="both", alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    grid_note = ", ".join(f"{markers[g]} {g}" for g in grids)
    axes[1].legend(handles, labels, fontsize=7, title=f"markers: {grid_note}",
                   title_fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    """``python -m problems.granular.studies.study_report CSV``: the equal-error
    table and verdict of a study's ``work_precision.csv`` (the CSV does not
    hold the converged solution's uncertainty: no target is marked as not
    resolvable)."""
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("csv", help="a study's work_precision.csv")
    args = ap.parse_args(argv)
    rows = eq.rows_of_csv(args.csv)
    print("\n".join(equal_error_lines(rows, {k: 0.0 for k in KEYS}, {})))
    print()
    print(eq.verdict(eq.equal_error(rows, HEADLINE_TARGET, None),
                     f"total error {HEADLINE_TARGET:g} in both Vs and Q"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
