#!/usr/bin/env python3
"""The cost model of the long commands (``problems.granular.app.cost_model``):
seconds per step per unknown and step counts of every method, measured once.

* IDA: fitted to the runs of the error model (``data/error_model.json``: seven
  angles, five grids, five tolerances, t = 0..200), the steps' slope in rtol
  by least squares, the time per step per unknown their median;
* the other adaptive methods: the default scene at 28 deg on the default grid
  coarsened by 2, at rtol 1e-5, 1e-7 and 1e-9 to t = 200 (toward the time
  references' tolerances; CVODE takes more steps at rtol 1e-4 than at 1e-6,
  from failed steps);
* the fixed-step methods: the same grid, 1000 steps (the implicit ones at dt
  0.2 to t = 200, the explicit ones at dt 2e-4, below their stability limit);
* the exponent of the steps in t_end: IDA at rtol 1e-6 to t = 20, 200, 2000;
* a fresh process's start (imports, compiled kernels), timed in a subprocess,
  and one solve's fixed part (building the system, starting the integrator);
* what ``reproduce --quick`` costs beyond its runs (figures, steady states).

    .venv/bin/python scripts/cost_model.py --overwrite [--date YYYY-MM-DD] [--machine TEXT]

Every time is CPU time of one process (``time.process_time``, and the
children's for the process start): on an otherwise idle core it is the wall
time, and a busy machine does not inflate it.  IDA's wall times of the error
model were taken two runs at a time on two cores.

Writes ``problems/granular/data/cost_model.json`` (never replaced without
``--overwrite``).
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

START = ("import mol; from problems.granular import ChannelParams, GranularChannel; "
         "s = GranularChannel(ChannelParams(28).with_(ny=4, nz=20)); "
         "mol.solve(s, [0, 1], method='ida', rtol=1e-4, atol=1e-8)")


def _solve(params, t_end, method, **options):
    import mol
    from problems.granular import GranularChannel
    from problems.granular.studies.converged import TIMES

    times = [t for t in TIMES if t < t_end] + [t_end]
    system = GranularChannel(params)
    system.select_observables(["Vs", "Q"])
    start = time.process_time()
    sol = mol.solve(system, times, method=method, **options)
    return {"method": method, "n": system.n, "t_end": t_end, "steps": sol.stats.n_steps,
            "seconds": time.process_time() - start, "success": bool(sol.success), **options}


def _slope(runs) -> float:
    """-d log(steps) / d log(rtol), least squares within each group of runs."""
    xs, ys = [], []
    for group in runs:
        x = np.log([r["rtol"] for r in group])
        y = np.log([r["steps"] for r in group])
        xs.append(x - x.mean())
        ys.append(y - y.mean())
    x, y = np.concatenate(xs), np.concatenate(ys)
    # more steps at a looser rtol (failed steps, restarts) count as no slope
    return max(0.0, float(-(x @ y) / (x @ x)))


def _at_1e6(group, slope) -> float:
    """The group's steps brought to rtol 1e-6 along ``slope`` (geometric mean)."""
    return float(np.exp(np.mean([math.log(r["steps"]) + slope * math.log(r["rtol"] / 1e-6)
                                 for r in group])))


def ida_from_error_model() -> dict:
    data = json.loads((ROOT / "problems/granular/data/error_model.json").read_text())
    runs = [r for r in data["runs"] if r["success"] and r["rtol"] in data["rtols"]]
    groups = {}
    for r in runs:
        groups.setdefault((r["angle"], r["refine"]), []).append(r)
    slope = _slope(list(groups.values()))
    default = [g for (a, f), g in groups.items() if a == 28.0 and f == 1.0]
    # the time per step from the runs long enough to time well (>= 0.5 s)
    per = [r["seconds"] / (r["n"] * r["steps"]) for r in runs if r["seconds"] >= 0.5]
    return {"per_step": float(np.median(per)), "steps_1e6": _at_1e6(default[0], slope),
            "rtol_slope": slope, "source": f"{len(runs)} runs of data/error_model.json"}


def measure(methods, fixed) -> dict:
    from problems.granular import ChannelParams

    coarse = ChannelParams(28.0).refined(0.5)
    out = {"ida": ida_from_error_model()}
    for method in methods:
        group = [_solve(coarse, 200.0, method, rtol=r, atol=r * 1e-4) for r in (1e-5, 1e-7, 1e-9)]
        group = [r for r in group if r["success"]]
        if not group:
            continue
        slope = _slope([group]) if len(group) > 1 else out["ida"]["rtol_slope"]
        out[method] = {"per_step": float(np.median([r["seconds"] / (r["n"] * r["steps"])
                                                    for r in group])),
                       "steps_1e6": _at_1e6(group, slope), "rtol_slope": slope,
                       "source": f"28 deg, x0.5 ({group[0]['n']} unknowns), rtol 1e-5..1e-9"}
    for method in fixed:
        # 1000 steps: the implicit ones over the study's whole interval, the
        # explicit ones at a step below their stability limit
        dt, t_end = (0.2, 200.0) if method not in ("euler", "rk4") else (2e-4, 0.2)
        r = _solve(coarse, t_end, method, dt=dt, rtol=1e-9, atol=1e-13)
        out[method] = {"per_step": r["seconds"] / (r["n"] * max(r["steps"] or 1, 1)),
                       "source": f"28 deg, x0.5, dt {dt:g} to t = {t_end:g}"}
    return out


def per_solve() -> float:
    """Seconds of one solve apart from its steps: building the system and
    starting the integrator (a solve of 80 unknowns to t = 1, after a first
    one has compiled the kernels; the median of five)."""
    from problems.granular import ChannelParams

    tiny = ChannelParams(28.0).with_(ny=4, nz=20)
    _solve(tiny, 1.0, "ida", rtol=1e-4, atol=1e-8)
    cpu = []
    for _ in range(5):
        start = time.process_time()
        _solve(tiny, 1.0, "ida", rtol=1e-4, atol=1e-8)
        cpu.append(time.process_time() - start)
    return float(np.median(cpu))


def t_exponent() -> float:
    from problems.granular import ChannelParams

    coarse = ChannelParams(28.0).refined(0.5)
    runs = [_solve(coarse, t, "ida", rtol=1e-6, atol=1e-10) for t in (20.0, 200.0, 2000.0)]
    t = np.log([r["t_end"] for r in runs])
    s = np.log([r["steps"] for r in runs])
    return float(np.polyfit(t, s, 1)[0])


def reproduce_extra(model: dict) -> float:
    """CPU seconds of ``granular-flow reproduce --quick`` beyond what the model
    gives its process start and its runs: the figures, the steady states by
    Newton and the first compilation of the kernels."""
    import tempfile

    from problems.granular.app import cost_model
    from problems.granular.studies import durations, reproduce

    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run([sys.executable, "-m", "problems.granular.cli", "reproduce", "--quick",
                        "--quiet", "--out", str(Path(tmp) / "r")], check=True, cwd=ROOT,
                       capture_output=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    cost_model.model.cache_clear()
    path = Path(tempfile.mkdtemp()) / "model.json"
    path.write_text(json.dumps(model))
    cost_model.MODEL_PATH = path
    _, rows = durations.reproduce(reproduce.QUICK_SPACING_D, "ida")
    return max(0.0, cpu - model["process_seconds"] - sum(rows))


def main(argv=None) -> int:
    import mol

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", default=str(ROOT / "problems/granular/data/cost_model.json"))
    ap.add_argument("--date", default=time.strftime("%Y-%m-%d"))
    ap.add_argument("--machine", default="2-core x86_64")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace --json if it exists (never done otherwise)")
    args = ap.parse_args(argv)
    if Path(args.json).exists() and not args.overwrite:
        ap.error(f"{args.json} exists: give --overwrite to replace it")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-c", START], check=True, cwd=ROOT)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    process = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    adaptive = ["cvode", "scipy-bdf"]
    try:
        import petsc4py  # noqa: F401
        adaptive.append("petsc")
    except ImportError:             # PETSc then costs IDA's times UNMEASURED_FACTOR
        pass
    methods = measure(adaptive, [m for m in mol.FIXED_STEP_METHODS])
    out = {"what": "seconds = per_solve + per_step * unknowns * steps; adaptive steps = "
                   "steps_1e6 * "
                   "(rtol / 1e-6) ** -rtol_slope * (t_end / 200) ** t_exponent; fixed steps = "
                   "t_end / dt; a fresh process: process_seconds once",
           "measured": args.date, "machine": args.machine,
           "command": ".venv/bin/python scripts/cost_model.py --overwrite "
                      f"--date {args.date} --machine '{args.machine}'",
           "process_seconds": process, "per_solve": per_solve(), "t_exponent": t_exponent(),
           "methods": methods}
    out["reproduce_extra_seconds"] = reproduce_extra(out)
    tmp = Path(args.json).with_suffix(".partial")
    tmp.write_text(json.dumps(out, indent=2) + "\n")
    tmp.replace(args.json)
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
