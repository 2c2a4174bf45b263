"""What each reduced build of a scene saves, measured side by side in one run.

    .venv/bin/python benchmarks/bench_scenes.py [--t-end 200] [--repeats 2]

Pairs (the reduced build first, the full one second), each on the default
grid (graded: 19x160 cells at 28 deg), CVODE at rtol 1e-6, t = 0..t_end:

* 1-D column against the 2-D grid, without wall friction (mu_w = 0, 24 deg);
* half channel against the full channel (28 deg);
* the automatic depth (H = 35 d at 28 deg) against a deep box (H = 100 d);
* only Vs and Q against every observable (28 deg);
* no fields against the full field at every output time (28 deg).

For each: unknowns, solve wall time (minimum of ``--repeats``), the peak of
Python-traced memory during the run (tracemalloc, a separate run), the bytes
of the stored outputs, and the largest relative difference of Vs and Q
between the two builds over the output times t >= 0.5 (the study's key
times; what the reduction costs in accuracy).
"""
from __future__ import annotations

import argparse
import sys
import time
import tracemalloc

import numpy as np

import mol
from problems.granular import ChannelParams
from problems.granular.app.provenance import generated_by
from problems.granular.app.solver_tuning import tuned
from problems.granular.app.runner import build_system, output_times


def one(params, times, *, reduce=True, observables=None, keep_fields=False):
    system = build_system(params, observables=observables, reduce=reduce)
    sol = mol.solve(system, times, method="cvode", rtol=1e-6, atol=1e-10,
                    keep_fields=keep_fields, **tuned("cvode"))
    assert sol.success, sol.message
    stored = sum(np.asarray(v).nbytes for v in sol.observables.values())
    stored += sol.fields.nbytes if sol.fields is not None else 0
    return system, sol, stored


def measure(params, times, repeats, **kw):
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        system, sol, stored = one(params, times, **kw)
        best = min(best, time.perf_counter() - start)
    tracemalloc.start()
    one(params, times, **kw)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"n": system.n, "seconds": best, "peak_mb": peak / 2**20, "stored_kb": stored / 1024,
            "sol": sol}


def difference(a, b) -> float:
    sel = b.t >= 0.5                  # the study's key times start at 0.5
    return float(max(np.max(np.abs(a[k][sel] - b[k][sel]) / np.abs(b[k][sel])) for k in ("Vs", "Q")))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    times = output_times(args.t_end)
    base = ChannelParams(angle_deg=28.0)
    pairs = [
        ("1-D column vs 2-D grid (mu_w = 0, 24 deg)",
         (ChannelParams(angle_deg=24.0, mu_w=0.0), {}),
         (ChannelParams(angle_deg=24.0, mu_w=0.0), {"reduce": False})),
        ("half vs full channel (28 deg)", (base, {}), (base.with_(full_channel=True), {})),
        (f"auto depth H = {base.H:g} d vs deep box H = 100 d (28 deg)",
         (base, {}), (base.with_(depth=100.0), {})),
        ("Vs, Q only vs every observable (28 deg)", (base, {"observables": ["Vs"]}), (base, {})),
        ("no fields vs fields at every output (28 deg)", (base, {}), (base, {"keep_fields": True})),
    ]
    print(generated_by([".venv/bin/python", "benchmarks/bench_scenes.py", *sys.argv[1:]]))
    print(f"t = 0..{args.t_end:g}, CVODE rtol 1e-6, {times.size} output times, "
          f"min of {args.repeats} runs")
    print("| scene pair | unknowns | solve s | peak traced MB | stored kB | "
          "time saved | memory saved | max rel diff Vs, Q |")
    print("|---|---|---|---|---|---|---|---|")
    for label, (p_small, kw_small), (p_full, kw_full) in pairs:
        small = measure(p_small, times, args.repeats, **kw_small)
        full = measure(p_full, times, args.repeats, **kw_full)
        diff = difference(small["sol"], full["sol"])
        print(f"| {label} | {small['n']} / {full['n']} | {small['seconds']:.3g} / "
              f"{full['seconds']:.3g} | {small['peak_mb']:.3g} / {full['peak_mb']:.3g} | "
              f"{small['stored_kb']:.4g} / {full['stored_kb']:.4g} | "
              f"{full['seconds'] / small['seconds']:.2g}x | "
              f"{full['peak_mb'] / small['peak_mb']:.2g}x | {diff:.1e} |")


if __name__ == "__main__":
    main()
