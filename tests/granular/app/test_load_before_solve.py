"""The kernels a solve calls are loaded before it starts, so that the
solve's time in run.json is the integration's own: in a fresh process,
after the runner's loading step, a run on the default graded grid adds no
kernel signature (numba loads one per signature, 20-200 ms each)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from problems.granular.model import kernels

ROOT = Path(__file__).resolve().parents[3]

SCRIPT = """
import json
from problems.granular.app.runner import _load_before_solve
from problems.granular.model import kernels
names = ("face_stress", "face_stress_derivatives", "wall_newton")
def count():
    return {n: len(getattr(kernels, n).signatures) for n in names}
_load_before_solve("ida")
before = count()
import problems.granular as granular
granular.run(angle=28, t_end=2.0, plots=False)
print(json.dumps({"before": before, "after": count()}))
"""


def test_a_run_loads_no_kernel_after_the_loading_step():
    assert kernels.AVAILABLE, "numba is a dependency: the kernels are compiled by it"
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(ROOT),
                                                       "PATH": "/usr/bin:/bin",
                                                       "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-3000:]
    counts = json.loads(done.stdout.strip().splitlines()[-1])
    assert all(v >= 1 for v in counts["before"].values()), counts
    assert counts["after"] == counts["before"], counts
