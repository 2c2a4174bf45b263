"""A ``granular-flow`` command timed as a whole process, from one or more
source trees in turn (this one, and e.g. a checkout of an earlier commit).

    PYTHONPATH=. .venv/bin/python benchmarks/command_time.py [--repeats 7]
        [--tree LABEL=DIR ...] [--env NAME=VALUE ...] -- run --angle 28

Each repeat runs the command once from every tree (``PYTHONPATH=DIR python
-m problems.granular.cli ...``; ``this`` is this tree and is always
included), in an order that rotates from one repeat to the next, each into a
new folder (``--out`` is appended).  A tree must have been installed (its
compiled module built) and run once (caches filled) before.  It prints each
run's wall time and CPU time (user + sys of the command and the processes
it waited for), the one-minute load average before each repeat, then per
tree the median wall and CPU and the median of the paired ratios to the
first ``--tree`` given (or to ``this``).  The machine's speed drifts from
minute to minute: quote the paired ratio beside the absolute figure.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def timed(tree: Path, args: list[str], env: dict, cwd: Path) -> tuple[float, float]:
    """Wall and CPU seconds of the command run from ``tree``, in ``cwd`` (not
    a source tree: ``python -m`` puts its working directory first on the path)."""
    env = {**os.environ, **env, "PYTHONPATH": str(tree)}
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "problems.granular.cli", *args], env=env,
                            cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    err = proc.stderr.read().decode()
    proc.stderr.close()
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"{tree}: the command failed:\n{err[-2000:]}")
    return wall, usage.ru_utime + usage.ru_stime


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--tree", action="append", default=[], metavar="LABEL=DIR")
    p.add_argument("--env", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("command", nargs=argparse.REMAINDER)
    a = p.parse_args()
    command = [w for w in a.command if w != "--"]
    trees = dict(t.split("=", 1) for t in a.tree)
    trees.setdefault("this", str(ROOT))
    env = dict(e.split("=", 1) for e in a.env)
    labels = list(trees)
    times: dict = {k: [] for k in labels}
    print(f"command: granular-flow {' '.join(command)}; env {env or '{}'}; "
          f"{a.repeats} repeats", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.repeats):
            load = os.getloadavg()[0]
            order = labels[r % len(labels):] + labels[:r % len(labels)]
            for k in order:
                out = Path(tmp) / f"{k}-{r}"
                wall, cpu = timed(Path(trees[k]).resolve(), command + ["--out", str(out)], env,
                                  Path(tmp))
                times[k].append((wall, cpu))
                print(f"repeat {r}: load {load:.2f} {k}: wall {wall:.3f} s, CPU {cpu:.3f} s",
                      flush=True)
    first = labels[0]
    for k in labels:
        walls = [w for w, _ in times[k]]
        cpus = [c for _, c in times[k]]
        ratio = statistics.median(w / w0 for (w, _), (w0, _) in zip(times[k], times[first]))
        cratio = statistics.median(c / c0 for (_, c), (_, c0) in zip(times[k], times[first]))
        print(f"{k}: wall median {statistics.median(walls):.3f} s (min {min(walls):.3f}), "
              f"CPU median {statistics.median(cpus):.3f} s; paired / {first}: wall "
              f"{ratio:.3f}, CPU {cratio:.3f}")


if __name__ == "__main__":
    main()
