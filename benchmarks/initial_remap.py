#!/usr/bin/env python3
"""How far a run restarted from a stored state on another grid (``run
--initial``, the state remapped onto the new cells) is from the run that
starts from rest on that grid.

A 28 deg run on the default graded grid keeps its field at t = T (default
20) and goes on to ``--t-end`` (default 40).  For each target grid (the
default grid refined by 2; a uniform 0.25 d grid; the default grid of a
pile 10 d deeper, whose extra cells start at rest) the stored state is
remapped at T and integrated to t-end (output times T, T + 0.1, T + 1,
half way and t-end), and a run from rest on the target
grid gives the reference.  The table gives the relative differences of Vs
and Q between the restart and the reference at T and later output times,
beside those of the stored run itself (its grid's own difference from the
target grid, which the restart starts from), and the remap's own effect as
``run.json`` records it.  Every run at the default tolerances (IDA, rtol
1e-4).  Lengths in d, times in sqrt(d/g).

    .venv/bin/python benchmarks/initial_remap.py [--T 20] [--t-end 40] [--work DIR]

The last line is ``worst_restart_vs_reference=... worst_stored_vs_reference=...``.
"""
from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

import problems.granular as granular

TARGETS = {"refine 2": dict(refine=2), "uniform 0.25 d": dict(grid=(38, 140)),
           "depth +10 d": dict(depth=45)}


def series(result):
    sol = result.solution
    return np.asarray(sol.t), {k: np.asarray(sol[k]) for k in ("Vs", "Q")}


def at(ts, t):
    t_, s = ts
    j = int(np.argmin(np.abs(t_ - t)))
    assert abs(t_[j] - t) < 1e-9, (t, t_[j])
    return {k: float(v[j]) for k, v in s.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--T", type=float, default=20.0)
    ap.add_argument("--t-end", type=float, default=40.0)
    ap.add_argument("--work", default=None, help="folder for the runs (default a temporary one)")
    a = ap.parse_args()
    work = Path(a.work or tempfile.mkdtemp(prefix="initial_remap_"))
    check = sorted({a.T, a.T + 0.1, a.T + 1, 0.5 * (a.T + a.t_end), a.t_end})
    times = sorted({0.0, 0.5 * a.T, *check})
    base = dict(angle=28, t_end=a.t_end, times=times, plots=False)
    stored = granular.run(**base, fields=[a.T], out=work / "stored")
    s_ts = series(stored)
    print(f"28 deg, stored on the default grid at T = {a.T:g}; relative differences "
          f"(restart - reference) / reference, and (stored run - reference) / reference")
    print(f"{'target':16s} {'cells':>8s} {'t':>6s} {'dVs restart':>12s} {'dQ restart':>11s} "
          f"{'dVs stored':>11s} {'dQ stored':>10s}")
    worst_r = worst_s = 0.0
    for label, grid in TARGETS.items():
        ref = granular.run(**base, **grid)
        new = granular.run(**base, **grid, initial=str(work / "stored"), initial_time=a.T,
                           out=work / label.replace(" ", "_").replace(".", "p"))
        r_ts, n_ts = series(ref), series(new)
        g = new.system.grid
        for t in check:
            r, n, s = at(r_ts, t), at(n_ts, t), at(s_ts, t)
            dn = {k: n[k] / r[k] - 1 for k in r}
            ds = {k: s[k] / r[k] - 1 for k in r}
            worst_r = max(worst_r, *map(abs, dn.values()))
            worst_s = max(worst_s, *map(abs, ds.values()))
            print(f"{label:16s} {g.ny:3d}x{g.nz:<4d} {t:6g} {dn['Vs']:12.2e} {dn['Q']:11.2e} "
                  f"{ds['Vs']:11.2e} {ds['Q']:10.2e}")
        effect = json.loads((new.out / "run.json").read_text())["initial"]["effect"]
        change = effect["relative_change"]
        print(f"{'':16s} remap's own change: Vs {change['Vs']:.2e}, Q {change['Q']:.2e}, "
              f"flux {change['flux']:.2e}")
    print(f"worst_restart_vs_reference={worst_r:.3e} worst_stored_vs_reference={worst_s:.3e}")


if __name__ == "__main__":
    main()
