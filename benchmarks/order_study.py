"""Work against precision of the BDF order limit, on the paper's seven angles.

    .venv/bin/python benchmarks/order_study.py [--angles ...] [--rtols 1e-5 1e-6 1e-7 1e-8]
        [--orders 2 3 4 5] [--repeats 2] [--t-end 200] [--out docs/order_study.csv]

The channel problem is not smooth at the regularisation scale (every cell
that starts or stops flowing is a kink in its velocity), and high BDF orders
pay for that with rejected steps.  This script measures, on the default grid
of each angle (rtol as given, atol = 1e-4 rtol, t = 0..t_end): the wall time
(minimum of ``--repeats``), the steps, and the maximum relative error of Vs
and Q over the output times against IDA at rtol 1e-10, for CVODE at each
``max_order`` and for IDA at order 5.  It prints one row per run and, per
configuration, the geometric means over the angles of the time and of the
error Vs relative to CVODE order 5 at the same rtol, and the time to reach a
given error (log-log interpolation along each configuration's rtol ladder).
"""
from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.runner import output_times

PAPER_ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)


def max_rel(sol, ref, key) -> float:
    n = len(sol[key])
    return float(np.max(np.abs(sol[key][1:] - ref[key][1:n]) / np.abs(ref[key][1:n])))


def time_at_error(rows, target: float) -> float:
    """Time to reach error ``target`` along one configuration's rtol ladder
    (log-log interpolation between the two runs that bracket it), or nan."""
    pts = sorted((r["err_Vs"], r["seconds"]) for r in rows if r["ok"])
    for (e1, s1), (e2, s2) in zip(pts, pts[1:]):
        if e1 <= target <= e2 and e2 > e1:
            w = math.log(target / e1) / math.log(e2 / e1)
            return math.exp((1 - w) * math.log(s1) + w * math.log(s2))
    return math.nan


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--angles", type=float, nargs="+", default=list(PAPER_ANGLES))
    ap.add_argument("--rtols", type=float, nargs="+", default=[1e-5, 1e-6, 1e-7, 1e-8])
    ap.add_argument("--orders", type=int, nargs="+", default=[2, 3, 4, 5])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--out", type=Path, default=Path("docs/order_study.csv"))
    ap.add_argument("--summarise", action="store_true",
                    help="only print the summary tables of the existing --out CSV")
    args = ap.parse_args()
    configs = [(f"cvode order {q}", "cvode", q) for q in args.orders] + [("ida order 5", "ida", 5)]
    times = output_times(args.t_end)
    rows = []
    if args.summarise:
        rows = [{**r, "angle": float(r["angle"]), "rtol": float(r["rtol"]), "ok": r["ok"] == "True",
                 "seconds": float(r["seconds"]), "err_Vs": float(r["err_Vs"])}
                for r in csv.DictReader(open(args.out))]
        args.angles = sorted({r["angle"] for r in rows})
        args.rtols = sorted({r["rtol"] for r in rows}, reverse=True)
        configs = [c for c in configs if any(r["config"] == c[0] for r in rows)]
        summarise(rows, configs, args)
        return
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "w", newline="") as fh:
        out = csv.DictWriter(fh, ["angle", "config", "rtol", "ok", "seconds", "steps", "err_Vs", "err_Q"])
        out.writeheader()
        for angle in args.angles:
            params = ChannelParams(angle)
            ref = mol.solve(GranularChannel(params), times, method="ida", rtol=1e-10, atol=1e-14)
            assert ref.success, ref.message
            for label, method, order in configs:
                for rtol in args.rtols:
                    best = None
                    for _ in range(args.repeats):
                        sol = mol.solve(GranularChannel(params), times, method=method, rtol=rtol,
                                        atol=1e-4 * rtol, max_order=order)
                        if best is None or sol.stats.wall_time < best.stats.wall_time:
                            best = sol
                        if not sol.success:
                            break
                    row = {"angle": angle, "config": label, "rtol": rtol, "ok": best.success,
                           "seconds": best.stats.wall_time, "steps": best.stats.n_steps,
                           "err_Vs": max_rel(best, ref, "Vs"), "err_Q": max_rel(best, ref, "Q")}
                    rows.append(row)
                    out.writerow(row)
                    fh.flush()
                    print(f"{angle:6.2f} {label:14s} rtol {rtol:.0e}: "
                          f"{'ok  ' if best.success else 'FAIL'} {row['seconds']:.3f} s "
                          f"{row['steps']:5d} steps  err Vs {row['err_Vs']:.2e} Q {row['err_Q']:.2e}",
                          flush=True)
    summarise(rows, configs, args)


def summarise(rows, configs, args) -> None:
    print("\ngeometric mean over the angles, relative to cvode order 5 at the same rtol:")
    print("| config | " + " | ".join(f"rtol {r:.0e}: time, err Vs" for r in args.rtols) + " | failures |")
    print("|---|" + "---|" * (len(args.rtols) + 1))
    key = {(r["angle"], r["config"], r["rtol"]): r for r in rows}
    for label, _, _ in configs:
        cells, fails = [], sum(not r["ok"] for r in rows if r["config"] == label)
        for rtol in args.rtols:
            pairs = [(key[a, label, rtol], key[a, "cvode order 5", rtol]) for a in args.angles]
            pairs = [(r, b) for r, b in pairs if r["ok"] and b["ok"]]
            if not pairs:
                cells.append("—")
                continue
            t = math.exp(np.mean([math.log(r["seconds"] / b["seconds"]) for r, b in pairs]))
            e = math.exp(np.mean([math.log(r["err_Vs"] / b["err_Vs"]) for r, b in pairs]))
            cells.append(f"{t:.2f}, {e:.2f}")
        print(f"| {label} | " + " | ".join(cells) + f" | {fails} |")
    print("\ntime to reach a max relative error in Vs, relative to cvode order 5 (interpolated "
          "along each rtol ladder; geometric mean over the angles where both bracket it):")
    targets = (1e-5, 1e-6, 1e-7)
    print("| config | " + " | ".join(f"{t:.0e}" for t in targets) + " |")
    print("|---|" + "---|" * len(targets))
    for label, _, _ in configs:
        cells = []
        for target in targets:
            ratios = []
            for a in args.angles:
                mine = time_at_error([r for r in rows if r["angle"] == a and r["config"] == label], target)
                base = time_at_error([r for r in rows if r["angle"] == a and r["config"] == "cvode order 5"],
                                     target)
                if not (math.isnan(mine) or math.isnan(base)):
                    ratios.append(math.log(mine / base))
            cells.append(f"{math.exp(np.mean(ratios)):.2f} ({len(ratios)} angles)" if ratios else "—")
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
