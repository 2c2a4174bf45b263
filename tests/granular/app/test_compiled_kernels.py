"""The model's kernels are a compiled extension, loaded with the model: a run
in a fresh process imports no just-in-time compiler (numba took 0.6-0.7 s per
process to import and to load its cached kernels), and the solve's time in
run.json is the integration's own."""
from __future__ import annotations

import importlib.machinery
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]

SCRIPT = """
import json, sys
import problems.granular as granular
from problems.granular.model import _kernels
result = granular.run(angle=28, t_end=2.0, plots=False)
print(json.dumps({"file": _kernels.__file__, "numba": "numba" in sys.modules,
                  "llvmlite": "llvmlite" in sys.modules,
                  "n": result.system.n, "success": bool(result.solution.success)}))
"""


def test_a_default_run_uses_the_compiled_kernels_and_imports_no_jit_compiler():
    done = subprocess.run([sys.executable, "-c", SCRIPT], cwd=ROOT, capture_output=True,
                          text=True, timeout=300, env={"PYTHONPATH": str(ROOT),
                                                       "PATH": "/usr/bin:/bin",
                                                       "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr[-3000:]
    got = json.loads(done.stdout.strip().splitlines()[-1])
    assert got["file"].endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)), got["file"]
    assert got["success"] and got["n"] == 3040        # the default graded grid at 28 deg
    assert not got["numba"] and not got["llvmlite"], got
