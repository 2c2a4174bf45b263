#!/usr/bin/env python3
"""How close a long command's printed duration estimate is to what it costs.

Runs a small ``granular-flow study`` (28 deg, a 4x20 grid and its
refinement by 2, IDA at two tolerances and BDF2 at one step, t = 0..10) in
a child process, reads the ``estimated duration`` line it prints before it
starts, and sets it beside the child's CPU time and wall time (CPU time is
what the cost model counts; wall time also holds whatever else the machine
runs).

    .venv/bin/python benchmarks/duration_estimate.py

The last line is ``estimate_s=E cpu_s=C wall_s=W cpu_over_estimate=R``.
"""
from __future__ import annotations

import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY = ["study", "--angle", "28", "--grid", "4x20", "--t-end", "10", "--grids", "x1", "x2",
         "--methods", "ida", "--tolerances", "1e-4", "1e-6", "--fixed", "bdf2", "--dts", "0.05",
         "--repeats", "1", "--quiet", "--out", "s"]


def main() -> int:
    with tempfile.TemporaryDirectory() as work:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "problems.granular.cli", *STUDY,
                               "--cache", str(Path(work) / "cache")], cwd=work, text=True,
                              capture_output=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        print(proc.stderr, file=sys.stderr)
        return proc.returncode
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    said = re.search(r"estimated duration ([0-9.]+) (s|min)", proc.stderr)
    estimate = float(said.group(1)) * (60 if said.group(2) == "min" else 1)
    print(f"estimate_s={estimate:.3g} cpu_s={cpu:.3g} wall_s={wall:.3g} "
          f"cpu_over_estimate={cpu / estimate:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
