"""The channel on several MPI ranks (PETSc TS over a DMDA): linear solvers
under MPI, strong and weak scaling, memory per rank and the share of time
in communication.

    .venv/bin/python benchmarks/parallel.py solvers [--unknowns 32000] [--t-end 5]
    .venv/bin/python benchmarks/parallel.py strong  [--sizes 128000 512000] [--t-end 2]
    .venv/bin/python benchmarks/parallel.py weak    [--per-rank 64000] [--t-end 2]
    .venv/bin/python benchmarks/parallel.py large   [--unknowns 1000000] [--t-end 20]
    .venv/bin/python benchmarks/parallel.py iterations [--sizes 8000 32000] [--ranks 2 4 8]
    .venv/bin/python benchmarks/parallel.py project    # from the CSVs in --out: 64, 1024 ranks
    mpiexec -n R .venv/bin/python benchmarks/parallel.py one --unknowns N [--petsc OPTS]

Scene: 28 deg, half channel (W = 19 d, H = 35 d) on a uniform grid of about
``N`` cells (the same spacing both ways), from rest to ``--t-end``, PETSc
BDF-4, rtol 1e-6, atol 1e-10.  Every row is its own ``mpiexec -n R``
process group (``R = 1``: the serial backend, LU), so its memory is its
own.  ``one`` prints one JSON row from rank 0:

* ``wall_s``: the solve (``mol.solve``'s wall time); ``setup_s``: building
  the whole channel on every rank (its operators), before the solve;
* ``newton``, ``krylov``: nonlinear and linear iterations, and their ratio;
* ``halo_s``: PETSc's VecScatterBegin + VecScatterEnd (the ghost exchange
  of DMGlobalToLocal), ``reduce_s``: VecNorm + VecMDot + VecReduceComm (the
  global reductions, with the waiting for the slowest rank), both the
  largest over the ranks, from ``-log_view``;
* ``peak_rss_mb``: each rank's peak resident memory (set-up included).

``iterations`` runs more ranks than cores when asked (the times then mean
nothing; the Krylov iterations per Newton iteration, which the partition
decides, are what it measures).  The modes run the rows one after another
and write ``--out``/MODE.csv and a Markdown table (MODE.md); existing ones
are replaced only with ``--overwrite``.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The linear solvers measured under MPI (name -> PETSc options).
SOLVERS = {
    "bjacobi-lu": "-ksp_type gmres -pc_type bjacobi -sub_pc_type lu -ksp_rtol 1e-10",
    "bjacobi-lu-rtol1e-6": "-ksp_type gmres -pc_type bjacobi -sub_pc_type lu -ksp_rtol 1e-6",
    "asm1-lu": "-ksp_type gmres -pc_type asm -pc_asm_overlap 1 -sub_pc_type lu -ksp_rtol 1e-10",
    "asm1-lu-rtol1e-6": ("-ksp_type gmres -pc_type asm -pc_asm_overlap 1 -sub_pc_type lu "
                         "-ksp_rtol 1e-6"),
    "asm2-lu": "-ksp_type gmres -pc_type asm -pc_asm_overlap 2 -sub_pc_type lu -ksp_rtol 1e-10",
    "asm4-lu": "-ksp_type gmres -pc_type asm -pc_asm_overlap 4 -sub_pc_type lu -ksp_rtol 1e-10",
    "bjacobi-ilu1": ("-ksp_type gmres -pc_type bjacobi -sub_pc_type ilu -sub_pc_factor_levels 1 "
                     "-ksp_rtol 1e-10"),
    "gamg": "-ksp_type gmres -pc_type gamg -ksp_rtol 1e-10",
    "redundant-lu": "-ksp_type preonly -pc_type redundant",
}
#: The Jacobian and its factorisation kept for 5 Newton iterations across
#: steps (mol.backends.petsc_ts.LAGGED_JACOBIAN).
LAGGED = ("-snes_lag_jacobian 5 -snes_lag_jacobian_persists "
          "-snes_lag_preconditioner 5 -snes_lag_preconditioner_persists")
WIDTH, DEPTH = 19.0, 35.0
COLUMNS = ["mode", "name", "ranks", "unknowns", "ny", "nz", "t_end", "success", "steps",
           "newton", "krylov", "krylov_per_newton", "wall_s", "setup_s", "halo_s", "reduce_s",
           "comm_share", "wall_per_step_s", "reductions_per_step", "halo_exchanges_per_step",
           "messages_per_step", "bytes_per_message", "peak_rss_mb", "Vs", "Q", "petsc",
           "message"]


def grid_for(unknowns: int) -> tuple[int, int]:
    h = math.sqrt(0.5 * WIDTH * DEPTH / unknowns)
    return max(3, round(0.5 * WIDTH / h)), max(3, round(DEPTH / h))


def _log_column(text: str, names, column: int) -> float:
    """The sum over the events ``names`` of one column of a -log_view table
    (0: the call count, 2: the time; both the max over the ranks)."""
    total = 0.0
    for name in names:
        m = re.search(rf"^{name}\s+(\d+)\s+[\d.]+\s+([\d.eE+-]+)", text, re.M)
        if m:
            total += float(m.group(1 if column == 0 else 2))
    return total


def _log_messages(text: str) -> tuple[float, float]:
    """``(messages, bytes)`` sent per rank (the max over the ranks) from the
    -log_view summary."""
    count = re.search(r"^MPI Msg Count:\s+([\d.eE+-]+)", text, re.M)
    length = re.search(r"^MPI Msg Len \(bytes\):\s+([\d.eE+-]+)", text, re.M)
    return (float(count.group(1)) if count else 0.0, float(length.group(1)) if length else 0.0)


def one(args) -> None:
    import resource
    from time import perf_counter

    import numpy as np
    from mpi4py import MPI

    import mol
    from problems.granular.model.channel import GranularChannel
    from problems.granular.model.params import ChannelParams

    comm = MPI.COMM_WORLD
    ny, nz = grid_for(args.unknowns)
    start = perf_counter()
    system = GranularChannel(ChannelParams(angle_deg=28.0, width=WIDTH, depth=DEPTH, ny=ny, nz=nz),
                             observables=("Vs", "Q"))
    setup = perf_counter() - start
    times = np.array([0.0, args.t_end])
    options = {"petsc": args.petsc}
    if comm.Get_size() > 1:
        options["comm"] = comm
    if args.steps:
        options["max_steps"] = args.steps          # a fixed count of steps: cost per step
    from problems.granular.app.solver_tuning import tuned

    sol = mol.solve(system, times, method="petsc", rtol=1e-6, atol=1e-10,
                    **tuned("petsc", options))
    rss = comm.gather(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    if comm.Get_rank() == 0:
        st = sol.stats
        print("ROW " + json.dumps({
            "ranks": comm.Get_size(), "unknowns": system.n, "ny": ny, "nz": nz,
            "t_end": args.t_end, "success": sol.success, "steps": st.n_steps,
            "newton": st.n_nonlin_iters, "krylov": st.n_lin_iters,
            "wall_s": st.wall_time, "setup_s": setup, "peak_rss_mb": rss,
            "Vs": float(sol["Vs"][-1]), "Q": float(sol["Q"][-1]), "message": sol.message}),
            flush=True)


def _row(mode: str, name: str, ranks: int, unknowns: int, t_end: float, petsc: str,
         steps: int = 0) -> dict:
    cmd = [sys.executable, __file__, "one", "--unknowns", str(unknowns), "--t-end", str(t_end),
           f"--petsc={(petsc + ' -log_view').strip()}", "--steps", str(steps)]
    if ranks > 1:
        cmd = ["mpiexec", "-n", str(ranks)] + cmd
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PMI_", "OMPI_", "MPI_"))}
    env["PYTHONPATH"] = str(ROOT)
    env.setdefault("OMP_NUM_THREADS", "1")
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    line = next((ln for ln in done.stdout.splitlines() if ln.startswith("ROW ")), None)
    if line is None:
        raise RuntimeError(f"{name} on {ranks} ranks failed: {done.stderr[-2000:]}")
    row = json.loads(line[4:])
    row["halo_s"] = _log_column(done.stdout, ["VecScatterBegin", "VecScatterEnd"], 2)
    row["reduce_s"] = _log_column(done.stdout, ["VecNorm", "VecMDot", "VecReduceComm"], 2)
    row["comm_share"] = (row["halo_s"] + row["reduce_s"]) / row["wall_s"] if ranks > 1 else 0.0
    steps = max(row["steps"], 1)
    row["reductions_per_step"] = _log_column(done.stdout, ["VecMDot", "VecNorm", "VecDot",
                                                           "VecReduceComm"], 0) / steps
    row["halo_exchanges_per_step"] = _log_column(done.stdout, ["VecScatterBegin"], 0) / steps
    msgs, nbytes = _log_messages(done.stdout)
    row["messages_per_step"] = msgs / steps
    row["bytes_per_message"] = nbytes / msgs if msgs else 0.0
    row["krylov_per_newton"] = row["krylov"] / max(row["newton"], 1)
    row["wall_per_step_s"] = row["wall_s"] / max(row["steps"], 1)
    row["peak_rss_mb"] = "/".join(f"{v:.0f}" for v in row["peak_rss_mb"])
    row.update(mode=mode, name=name, petsc=petsc)
    print(f"{mode} {name} ranks={ranks} n={row['unknowns']} wall={row['wall_s']:.2f}s "
          f"newton={row['newton']} krylov/newton={row['krylov_per_newton']:.2f} "
          f"comm={row['comm_share']:.2f} rss={row['peak_rss_mb']} MB {row['message']}",
          flush=True)
    return row


def _write(out: Path, mode: str, rows: list[dict], command: str) -> None:
    from problems.granular.app.provenance import generated_by

    out.mkdir(parents=True, exist_ok=True)
    with open(out / f"{mode}.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    head = ["name", "ranks", "unknowns", "steps", "newton", "krylov_per_newton", "wall_s",
            "wall_per_step_s", "setup_s", "comm_share", "peak_rss_mb", "Q"]
    lines = [generated_by(command), "", "| " + " | ".join(head) + " |",
             "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"{r[k]:.4g}" if isinstance(r[k], float) else str(r[k]) for k in head]
        lines.append("| " + " | ".join(cells) + " |")
    (out / f"{mode}.md").write_text("\n".join(lines) + "\n")


#: What the projection assumes of a cluster's network (not measured here):
#: point-to-point and per-hop latency (s) and bandwidth (bytes/s).
LATENCY, BANDWIDTH = 2e-6, 10e9
#: Neighbours of an interior patch of a 2-D partition (box stencil).
NEIGHBOURS = 8
#: The ASM overlap of the default solver (cells): the halo of a Krylov iteration.
OVERLAP = 4
#: Building the whole channel on every rank, per unknown (measured at 128k, 512k
#: and 1M unknowns on the machine of the tables: 1.1 KB and 10 us).
SETUP_BYTES, SETUP_SECONDS = 1.1e3, 1.0e-5


def _rows(out: Path, mode: str) -> list[dict]:
    with open(out / f"{mode}.csv") as fh:
        return list(csv.DictReader(fh))


def project(out: Path, unknowns: int) -> None:
    """The cost of a Newton iteration on P ranks from the measured rows
    (strong.csv, iterations.csv) and a halo/reduction model; prints a
    Markdown table for P = 2, 8, 64, 256, 1024 at ``unknowns``."""
    import numpy as np

    strong = _rows(out, "strong")
    serial = sorted((r for r in strong if r["ranks"] == "1"), key=lambda r: int(r["unknowns"]))
    two = max((r for r in strong if r["ranks"] == "2"), key=lambda r: int(r["unknowns"]))
    n_s = np.array([float(r["unknowns"]) for r in serial])
    t_s = np.array([float(r["wall_s"]) / float(r["newton"]) for r in serial])
    b = float(np.log(t_s[-1] / t_s[0]) / np.log(n_s[-1] / n_s[0]))   # LU: t_f = A m^b
    A = t_s[-1] / n_s[-1] ** b
    n2 = float(two["unknowns"])
    newton2 = float(two["newton"])
    k2 = float(two["krylov_per_newton"])
    t_k2 = (float(two["wall_s"]) / newton2 - A * (n2 / 2) ** b) / k2   # one Krylov iteration
    per_iter_msgs = float(two["messages_per_step"]) / (k2 * newton2 / float(two["steps"]))
    per_iter_reds = float(two["reductions_per_step"]) / (k2 * newton2 / float(two["steps"]))
    it = _rows(out, "iterations")
    P = np.array([float(r["ranks"]) for r in it])
    K = np.array([float(r["krylov_per_newton"]) for r in it])
    a = float(np.polyfit(np.log(P), np.log(K), 1)[0])               # k ~ P^a
    small = min((r for r in strong if r["ranks"] == "2"), key=lambda r: int(r["unknowns"]))
    c = float(np.log(k2 / float(small["krylov_per_newton"]))
              / np.log(n2 / float(small["unknowns"])))               # k ~ N^c at P = 2
    print(f"inputs: LU t_f = {A:.3g} m^{b:.2f} s; Krylov iteration {t_k2 * 1e3:.1f} ms at "
          f"m = {n2 / 2:.0f} (taken as ~ m); k = {k2:.1f} at P = 2, N = {n2:.0f}, "
          f"~ P^{a:.2f} N^{c:.2f}; per Krylov iteration {per_iter_msgs:.2f} messages per "
          f"neighbour and {per_iter_reds:.2f} reductions; latency {LATENCY * 1e6:g} us, "
          f"bandwidth {BANDWIDTH / 1e9:g} GB/s, {NEIGHBOURS} neighbours, overlap {OVERLAP}")
    def newton(ranks, n):
        m = n / ranks
        k = k2 * (ranks / 2) ** a * (n / n2) ** c
        nb = 1 if ranks == 2 else NEIGHBOURS
        msg = per_iter_msgs * nb * (LATENCY + OVERLAP * math.sqrt(m) * 8 / BANDWIDTH)
        red = per_iter_reds * LATENCY * math.ceil(math.log2(ranks))
        t_k = t_k2 * m / (n2 / 2)
        t_f = A * m ** b
        return m, t_f, k, t_k, msg + red, t_f + k * (t_k + msg + red)

    head = ("| ranks | unknowns | cells per rank | LU s | Krylov per Newton | compute per "
            "Krylov ms | communication per Krylov ms | s per Newton | {} | communication "
            "share | whole-channel set-up per rank |")
    for title, sizes, what in (
            (f"strong scaling at {unknowns} unknowns", lambda r: unknowns, "speed-up over 2 ranks"),
            ("weak scaling at 64,000 unknowns per rank", lambda r: 64_000 * r, "efficiency")):
        print(f"\n{title}\n\n" + head.format(what) + "\n|" + "---|" * 11)
        base = None
        for ranks in (2, 8, 64, 256, 1024):
            n = sizes(ranks)
            m, t_f, k, t_k, comm, t_newton = newton(ranks, n)
            if base is None:
                base = t_newton
            gain = base / t_newton          # speed-up (strong) or efficiency (weak)
            print(f"| {ranks} | {n:.3g} | {m:.0f} | {t_f:.3g} | {k:.0f} | {t_k * 1e3:.3g} | "
                  f"{comm * 1e3:.3g} | {t_newton:.3g} | {gain:.3g} | "
                  f"{k * comm / t_newton:.2f} | {SETUP_BYTES * n / 1e9:.3g} GB, "
                  f"{SETUP_SECONDS * n:.3g} s |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("mode", choices=["one", "solvers", "strong", "weak", "large", "iterations",
                                     "project"])
    ap.add_argument("--unknowns", type=int, default=None)
    ap.add_argument("--sizes", type=int, nargs="+", default=[128_000, 512_000])
    ap.add_argument("--per-rank", type=int, default=64_000)
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--petsc", default="")
    ap.add_argument("--names", nargs="+", default=None,
                    help="solvers: only these rows (serial-lu, a SOLVERS name, NAME-lagged)")
    ap.add_argument("--steps", type=int, default=0,
                    help="stop after this many steps (strong and weak scaling: cost per step)")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "parallel")
    ap.add_argument("--overwrite", action="store_true",
                    help="replace this mode's CSV and table in --out")
    args = ap.parse_args()
    if args.mode == "one":
        return one(args)
    if args.mode == "project":
        return project(args.out, args.unknowns or 1_000_000)
    targets = [args.out / f"{args.mode}.{ext}" for ext in ("csv", "md")]
    there = [str(t) for t in targets if t.exists()]
    if there and not args.overwrite:
        print(f"parallel.py: {', '.join(there)} exist: allowed a new --out folder, or "
              f"--overwrite to replace them", file=sys.stderr)
        sys.exit(2)
    command = "python benchmarks/parallel.py " + " ".join(sys.argv[1:])
    rows = []
    if args.mode == "solvers":
        n, t_end = args.unknowns or 32_000, args.t_end or 5.0
        wanted = args.names or ["serial-lu", *SOLVERS, "bjacobi-lu-lagged", "asm1-lu-lagged",
                                "serial-lu-lagged"]
        for name in wanted:
            base = name.removesuffix("-lagged")
            opts = "" if base == "serial-lu" else SOLVERS[base]
            if name.endswith("-lagged"):
                opts = (opts + " " + LAGGED).strip()
            rows.append(_row("solvers", name, 1 if base == "serial-lu" else 2, n, t_end, opts))
    elif args.mode == "strong":
        t_end = args.t_end or 2.0
        for n in args.sizes:
            for r in args.ranks:
                rows.append(_row("strong", f"{r} rank(s)", r, n, t_end, "", args.steps))
    elif args.mode == "weak":
        t_end = args.t_end or 2.0
        for r in args.ranks:
            rows.append(_row("weak", f"{r} rank(s)", r, args.per_rank * r, t_end, "",
                             args.steps))
    elif args.mode == "iterations":
        t_end = args.t_end or 5.0
        for n in args.sizes:
            for r in args.ranks:
                rows.append(_row("iterations", f"{r} ranks", r, n, t_end, "", args.steps))
    else:
        n, t_end = args.unknowns or 1_000_000, args.t_end or 20.0
        for r in args.ranks if args.ranks != [1, 2] else [2]:
            rows.append(_row("large", f"{r} ranks", r, n, t_end, "", args.steps))
    _write(args.out, args.mode, rows, command)


if __name__ == "__main__":
    main()
