"""The solve inside ``granular-flow run`` against the same solve bare, in one
process.

    PYTHONPATH=. .venv/bin/python benchmarks/run_cost.py [--angle 28] [--repeats 3]
        [--args "--refine 1.5 --t-end 20"]

Each repeat runs the command (``run --angle A --no-plots`` into a temporary
folder, through :func:`problems.granular.entry.entry`) and then, in the same
process, the same :func:`mol.solve_piecewise` call again with no observers
(no progress bar, no writer, no steady stop): the bare solve.  It prints
the solve's wall time as ``run.json`` reports it (``stats.wall_time``), the
CPU time of the call (this thread's, so that a loaded machine counts less),
and the same two figures of the bare solve, with their ratios; the last line
is ``inside_over_bare_cpu=R inside_over_bare_wall=W`` (medians).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--args", default="", help="more flags of the run, one quoted string")
    args = ap.parse_args(argv)

    import mol
    from problems.granular.entry import entry

    calls = []
    original = mol.solve_piecewise

    def timed(*a, **kw):
        start, cpu = time.perf_counter(), time.thread_time()
        sol = original(*a, **kw)
        calls.append({"args": a, "kw": kw, "wall": time.perf_counter() - start,
                      "cpu": time.thread_time() - cpu})
        return sol

    mol.solve_piecewise = timed
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeats):
            out = Path(tmp) / f"r{k}"
            calls.clear()
            status = entry(["run", "--angle", f"{args.angle:g}", "--no-plots", "--out", str(out),
                            *args.args.split()])
            if status != 0:
                raise SystemExit(f"the run ended with status {status}")
            inside = calls[0]
            stats = json.loads((out / "run.json").read_text())["stats"]
            kw = {**inside["kw"], "observers": ()}
            start, cpu = time.perf_counter(), time.thread_time()
            bare = original(*inside["args"], **kw)
            bare_wall, bare_cpu = time.perf_counter() - start, time.thread_time() - cpu
            rows.append((stats["wall_time"], inside["cpu"], bare.stats.wall_time, bare_cpu,
                         stats["n_steps"], bare.stats.n_steps))
            solver = bare.info.get("linear_solver", "")
    print("repeat  inside: stats.wall_time  cpu  |  bare: wall_time  cpu  |  steps inside, bare")
    for k, (iw, ic, bw, bc, si, sb) in enumerate(rows):
        print(f"{k:6d}  {iw:10.3f} s {ic:8.3f} s  |  {bw:8.3f} s {bc:8.3f} s  |  {si}, {sb}")
    print(f"unknowns {inside['args'][0][0][0].n}; linear solver: {solver}")
    cpu_ratio = statistics.median(r[1] / r[3] for r in rows)
    wall_ratio = statistics.median(r[0] / r[2] for r in rows)
    print(f"inside_over_bare_cpu={cpu_ratio:.3f} inside_over_bare_wall={wall_ratio:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
