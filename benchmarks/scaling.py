"""Cost against grid size: wall time, peak memory and the share of time spent
in Python, from 2k to 128k unknowns, with the fitted exponent of time against
unknowns.

    .venv/bin/python benchmarks/scaling.py [--sizes 2000 8000 32000 128000]
        [--configs cvode ida petsc petsc-gmres-ilu] [--t-end 20] [--wide]
        [--budget 300] [--out docs/scaling] [--rtol 1e-6 --atol 1e-10]
        [--repeats 1 --repeat-below 20]

Scene: 28 deg, half channel (W = 19 d, H = 35 d; ``--wide``: W = 76 d,
H = 108 d), from rest to ``--t-end``, rtol 1e-6, atol 1e-10 unless given.  The grid has
the same spacing both ways.  Each run is its own spawned process, so its peak
RSS is its own.  A configuration whose run took longer than ``--budget``
seconds, or whose time projected to the next size (by its exponent so far,
at least 1.5) exceeds it, is not run at the next size.  Rows are written to
the CSV as they come.  ``python_share`` is the time inside the model's RHS,
Jacobian and observables (SolverStats' rhs_time, jac_time and
observables_time) over the wall time of the solve; ``cpu`` the process's
CPU time over the solve.  With ``--repeats N`` a run whose first time was
below ``--repeat-below`` seconds is repeated, each in its own process, and
its row holds the medians of wall and CPU time.  A run a backend refuses
(``mol.UnknownOptionError``: ``linear_solver=band`` beyond its dense
template's ``band_max_bytes``) is a row with ``ok`` false and the reason.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import multiprocessing
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

#: PETSc's Jacobian and LU kept for 5 Newton iterations across steps
#: (mol.backends.petsc_ts.LAGGED_JACOBIAN, spelt out so this file needs no PETSc).
LAGGED = ("-snes_lag_jacobian 5 -snes_lag_jacobian_persists "
          "-snes_lag_preconditioner 5 -snes_lag_preconditioner_persists")
#: name -> (method, options)
CONFIGS = {
    "cvode": ("cvode", {}),
    "ida": ("ida", {}),
    "petsc": ("petsc", {}),
    "petsc-gmres-ilu": ("petsc", {"petsc": "-ksp_type gmres -pc_type ilu -pc_factor_levels 1"}),
    "petsc-lagged": ("petsc", {"petsc": LAGGED}),
    "petsc-gmres-ilu-lagged": ("petsc", {"petsc": "-ksp_type gmres -pc_type ilu "
                                                  "-pc_factor_levels 1 " + LAGGED}),
    "petsc-lu-nd": ("petsc", {"petsc": "-pc_factor_mat_ordering_type nd"}),
    "petsc-gmres-gamg": ("petsc", {"petsc": "-ksp_type gmres -pc_type gamg"}),
    # IDA's linear solvers by name (``ida`` is its ``auto``)
    "ida-band": ("ida", {"linear_solver": "band"}),
    "ida-band-gmres": ("ida", {"linear_solver": "band-gmres"}),
    "ida-sparse": ("ida", {"linear_solver": "sparse"}),
    "ida-sparse-gmres": ("ida", {"linear_solver": "sparse-gmres"}),
    "cvode-sparse-gmres": ("cvode", {"linear_solver": "sparse-gmres"}),
}


def grid_for(unknowns: int, width: float, depth: float) -> tuple[int, int]:
    h = math.sqrt(0.5 * width * depth / unknowns)
    return max(2, round(0.5 * width / h)), max(3, round(depth / h))


def one_run(config: str, unknowns: int, t_end: float, wide: bool, rtol: float = 1e-6,
            atol: float = 1e-10) -> dict:
    import resource
    import time

    import mol
    from problems.granular import ChannelParams, GranularChannel
    from problems.granular.app.runner import output_times

    # warm up (imports, the numba cache, PETSc's first set-up) outside the timing
    method, options = CONFIGS[config]
    from problems.granular.app.solver_tuning import tuned

    options = tuned(method, options)       # the channel's tuning, as a run has it
    mol.solve(GranularChannel(ChannelParams(28.0, ny=4, nz=20)), np.array([0.0, 0.5]),
              method=method, **options)
    width = 76.0 if wide else 19.0
    base = ChannelParams(28.0, width=width)
    ny, nz = grid_for(unknowns, width, base.H)
    system = GranularChannel(base.with_(ny=ny, nz=nz))
    times = output_times(t_end)
    cpu = time.process_time()
    try:
        sol = mol.solve(system, times, method=method, rtol=rtol, atol=atol, **options)
    except mol.UnknownOptionError as exc:
        return {"config": config, "width": width, "ny": ny, "nz": nz, "unknowns": system.n,
                "ok": False, "seconds": math.nan, "cpu": math.nan, "python_share": math.nan,
                "steps": 0, "rhs": 0, "jac": 0, "peak_rss_mb": math.nan, "Vs_end": math.nan,
                "linear_solver": "refused", "message": str(exc)}
    cpu = time.process_time() - cpu
    st = sol.stats
    wall = st.wall_time
    in_model = st.rhs_time + st.jac_time + st.observables_time
    return {"config": config, "width": width, "ny": ny, "nz": nz, "unknowns": system.n,
            "ok": sol.success, "seconds": wall, "cpu": cpu, "python_share": in_model / wall,
            "steps": sol.stats.n_steps, "rhs": sol.stats.n_rhs, "jac": sol.stats.n_jac,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "Vs_end": float(sol["Vs"][-1]), "linear_solver": sol.info.get("linear_solver", ""),
            "message": sol.message}


def fitted_exponent(rows, of=lambda r: r["seconds"]) -> float:
    """Least-squares slope of ``log of(row)`` against log unknowns over the
    finished rows (``of``: the wall time by default)."""
    ok = [r for r in rows if r["ok"]]
    if len(ok) < 2:
        return float("nan")
    n = np.log([r["unknowns"] for r in ok])
    t = np.log([of(r) for r in ok])
    return float(np.polyfit(n, t, 1)[0])


def exponent_split(rows) -> tuple[float, float]:
    """The time exponent split into its two factors: the exponent of the
    time per step (the linear algebra) and of the step count."""
    return (fitted_exponent(rows, lambda r: r["seconds"] / r["steps"]),
            fitted_exponent(rows, lambda r: r["steps"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[2000, 8000, 32000, 128000])
    ap.add_argument("--configs", nargs="+", default=["cvode", "ida", "petsc", "petsc-gmres-ilu"],
                    choices=list(CONFIGS))
    ap.add_argument("--t-end", type=float, default=20.0)
    ap.add_argument("--wide", action="store_true", help="W = 76 d instead of 19 d")
    ap.add_argument("--budget", type=float, default=300.0)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=1e-10)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--repeat-below", type=float, default=20.0)
    ap.add_argument("--out", type=Path, default=Path("scaling"))
    ap.add_argument("--replot", type=Path, default=None, metavar="JSON",
                    help="only redraw the plot of a finished study")
    args = ap.parse_args()
    if args.replot is not None:
        replot(args.replot)
        return
    ctx = multiprocessing.get_context("spawn")
    rows, skipped = [], set()
    print(f"28 deg, W = {76 if args.wide else 19} d, t = 0..{args.t_end:g}, rtol {args.rtol:g}, "
          f"atol {args.atol:g}", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    tag = "wide" if args.wide else "default"
    sink = open(args.out / f"scaling_{tag}.csv", "w", newline="")
    writer = None
    for k, size in enumerate(args.sizes):
        for config in args.configs:
            if config in skipped:
                continue
            # a fresh process per run (its own peak RSS), joined, not terminated
            runs = []
            while True:
                with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as pool:
                    runs.append(pool.submit(one_run, config, size, args.t_end, args.wide,
                                            args.rtol, args.atol).result())
                first = runs[0]
                if (len(runs) >= args.repeats or not first["ok"]
                        or first["seconds"] >= args.repeat_below):
                    break
            row = dict(runs[-1])
            if len(runs) > 1:
                row.update(seconds=statistics.median(r["seconds"] for r in runs),
                           cpu=statistics.median(r["cpu"] for r in runs))
            row["repeats"] = len(runs)
            rows.append(row)
            print(f"{config:16s} {row['unknowns']:7d} ({row['ny']}x{row['nz']}) "
                  f"{row['seconds']:8.2f} s  cpu {row['cpu']:8.2f} s  x{row['repeats']}  "
                  f"python {100 * row['python_share']:4.1f} %  "
                  f"rss {row['peak_rss_mb']:6.0f} MB  steps {row['steps']}  ok {row['ok']}  "
                  f"{row['linear_solver']}", flush=True)
            if writer is None:
                writer = csv.DictWriter(sink, fieldnames=list(row))
                writer.writeheader()
            writer.writerow(row)
            sink.flush()
            mine = [r for r in rows if r["config"] == config]
            slope = max(fitted_exponent(mine), 1.5) if len(mine) > 1 else 1.5
            ahead = args.sizes[k + 1] / size if k + 1 < len(args.sizes) else 1.0
            if not row["ok"] or row["seconds"] * ahead ** slope > args.budget:
                skipped.add(config)
                if k + 1 < len(args.sizes):
                    why = (row["message"] if not row["ok"] else
                           f"projected {row['seconds'] * ahead ** slope:.0f} s > budget "
                           f"{args.budget:g} s")
                    print(f"{config:16s} not run from {args.sizes[k + 1]} on: {why}", flush=True)
    sink.close()
    exponents = {c: fitted_exponent([r for r in rows if r["config"] == c]) for c in args.configs}
    (args.out / f"scaling_{tag}.json").write_text(json.dumps(
        {"rows": rows, "exponents": exponents, "command": sys.argv,
         "cpu_exponents": {c: fitted_exponent([r for r in rows if r["config"] == c],
                                              lambda r: r["cpu"]) for c in args.configs}},
        indent=2) + "\n")
    for c, e in exponents.items():
        mine = [r for r in rows if r["config"] == c]
        per_step, steps = exponent_split(mine)
        cpu = fitted_exponent(mine, lambda r: r["cpu"])
        print(f"exponent {c}: {e:.2f} (cpu {cpu:.2f}; time per step {per_step:.2f}, "
              f"steps {steps:.2f})")
    plot(rows, exponents, args.t_end, args.wide, args.out / f"scaling_{tag}.png")


def plot(rows, exponents, t_end, wide, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    configs = list(dict.fromkeys(r["config"] for r in rows))
    for c in configs:
        ok = [r for r in rows if r["config"] == c and r["ok"]]
        if ok:
            ax.loglog([r["unknowns"] for r in ok], [r["seconds"] for r in ok], "o-",
                      label=f"{c} (exponent {exponents[c]:.2f})")
    sizes = sorted({r["unknowns"] for r in rows})
    n = np.array([sizes[0], sizes[-1]], float)
    first = min((r for r in rows if r["ok"]), key=lambda r: (r["unknowns"], r["seconds"]))
    ax.loglog(n, first["seconds"] * (n / n[0]) ** 1.2, "k:", label="slope 1.2 (target)")
    ax.set_xlabel("unknowns")
    ax.set_ylabel(f"wall time, t = 0..{t_end:g} [s]")
    ax.set_title(f"28 deg, W = {76 if wide else 19} d")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def replot(json_path: Path) -> None:
    """Redraw the plot of a finished study from its JSON, and print its
    exponents split into time per step and step count."""
    data = json.loads(json_path.read_text())
    for c in data["exponents"]:
        mine = [r for r in data["rows"] if r["config"] == c]
        per_step, steps = exponent_split(mine)
        print(f"exponent {c}: {fitted_exponent(mine):.2f} (time per step {per_step:.2f}, "
              f"steps {steps:.2f})")
    args = data["command"]
    wide = "--wide" in args
    t_end = float(args[args.index("--t-end") + 1]) if "--t-end" in args else 20.0
    plot(data["rows"], data["exponents"], t_end, wide, json_path.with_suffix(".png"))


if __name__ == "__main__":
    main()
