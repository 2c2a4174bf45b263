"""``granular-flow run`` with its figures drawn by the figure process and
drawn in the run's own process, timed as whole commands, in turn.

    PYTHONPATH=. .venv/bin/python benchmarks/figure_process.py [--angle 28] [--repeats 5]
        [--args "--plots all"]

Each repeat runs ``granular-flow run --angle A --quiet --out NEW`` twice, in
an order that alternates from one repeat to the next: once as it is (the
figure process on), once with ``GRANULAR_FLOW_FIGURE_PROCESS=0`` (the
figures drawn in the run's process).  It prints each run's wall time and
CPU time (user + sys of the command and the processes it waited for),
then the medians and the median of the paired ratios on / off; the last
line is ``on_over_off_wall=R on_over_off_cpu=C`` (medians).  The machine's
speed drifts from minute to minute: quote the paired ratio.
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


def timed(args: list[str], on: bool) -> tuple[float, float]:
    """One command's wall and CPU seconds."""
    env = {**os.environ, "GRANULAR_FLOW_FIGURE_PROCESS": "1" if on else "0",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    start = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "problems.granular.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode()
    proc.stderr.close()
    if proc.returncode != 0:
        raise SystemExit(f"the run ended with status {proc.returncode}: {err}")
    # the command's own CPU and that of the processes it waited for (the figure process)
    return wall, usage.ru_utime + usage.ru_stime


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--args", default="", help="more flags of the run, one quoted string")
    args = ap.parse_args(argv)

    rows = {True: [], False: []}
    with tempfile.TemporaryDirectory() as tmp:
        timed(["run", "--angle", f"{args.angle:g}", "--quiet", "--out",
               str(Path(tmp) / "warm"), *args.args.split()], True)          # caches warm
        for k in range(args.repeats):
            for on in ((True, False) if k % 2 == 0 else (False, True)):
                out = Path(tmp) / f"r{k}{'on' if on else 'off'}"
                wall, cpu = timed(["run", "--angle", f"{args.angle:g}", "--quiet", "--out",
                                   str(out), *args.args.split()], on)
                rows[on].append((wall, cpu))
                print(f"repeat {k}: figure process {'on ' if on else 'off'} wall {wall:.3f} s "
                      f"cpu {cpu:.3f} s", flush=True)
    med = {on: [statistics.median(r[i] for r in rows[on]) for i in (0, 1)] for on in rows}
    ratio = [statistics.median(a[i] / b[i] for a, b in zip(rows[True], rows[False]))
             for i in (0, 1)]
    print(f"median wall: on {med[True][0]:.3f} s, off {med[False][0]:.3f} s; "
          f"median cpu: on {med[True][1]:.3f} s, off {med[False][1]:.3f} s")
    print(f"on_over_off_wall={ratio[0]:.3f} on_over_off_cpu={ratio[1]:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
