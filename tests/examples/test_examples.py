"""Every script in ``examples/`` runs in a process of its own in its quick
mode, exits 0, and its output holds what it says it computes."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import xarray as xr

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"


def _run(name: str, *args: str, cwd: Path) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{name} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done.stdout


def test_every_example_is_tested():
    assert {p.name for p in EXAMPLES.glob("*.py")} == {"run_28deg.py", "sweep_dataset.py",
                                                       "heat_2d.py"}


def test_run_28deg_plots_both_backends_and_they_agree(tmp_path):
    out = _run("run_28deg.py", "--quick", "--out", str(tmp_path / "plots"), cwd=tmp_path)
    png = tmp_path / "plots" / "vs_28deg.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rel = float(re.search(r"largest relative difference over t >= 1: (\S+)", out).group(1))
    assert 0 <= rel < 1e-4                       # both at rtol 1e-6
    assert sorted(os.listdir(tmp_path)) == ["plots"]      # the runs wrote nothing else


def test_sweep_dataset_has_an_angle_dimension(tmp_path):
    _run("sweep_dataset.py", "--quick", "--out", str(tmp_path), cwd=tmp_path)
    ds = xr.load_dataset(tmp_path / "sweep.nc")
    assert ds["angle"].values.tolist() == [27.0, 28.0, 29.0]
    assert ds["Vs"].dims == ("angle", "time") and ds["V_wall"].dims == ("angle", "time", "z")
    final = ds["Vs"].isel(time=-1).values
    assert np.all(final > 0) and np.all(np.diff(final) > 0)
    assert ds["Vs"].attrs["model_units"] == "sqrt(g d)" and ds.sizes["time"] > 100
    assert "angle = 28.0" in str(ds["scene"].sel(angle=28.0).values)
    assert ds["verdict"].dims == ("angle",)


def test_heat_2d_meets_the_analytic_decay_on_every_backend(tmp_path):
    out = _run("heat_2d.py", "--quick", cwd=tmp_path)
    lines = [l for l in out.splitlines() if "max relative error" in l]
    assert [l.split()[0] for l in lines] == ["cvode", "ida", "petsc", "cn"]
    for line in lines:
        error, allowed = map(float, re.search(r"error (\S+) \(allowed (\S+)\)", line).groups())
        assert error < allowed < 1e-2
        assert "coloured finite differences (9 colours)" in line
