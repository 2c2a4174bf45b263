"""Every script in ``examples/`` runs in a process of its own in its quick
mode, exits 0, and its output holds what it says it computes, both as it is
and with PETSc and mpi4py made unimportable (then every script still exits 0
and says on one line what it skipped and why)."""
from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from problems.granular.studies.converged import from_table

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
#: The optional parallel stack, which every example must run without.
OPTIONAL = ("petsc4py", "mpi4py")


def _have(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


HAVE_PETSC = _have("petsc4py")


@pytest.fixture(scope="module")
def without_petsc(tmp_path_factory) -> Path:
    """A folder of stand-in packages ``petsc4py`` and ``mpi4py`` that raise
    ImportError when imported; first on PYTHONPATH, it hides the real ones."""
    stubs = tmp_path_factory.mktemp("no_petsc")
    for module in OPTIONAL:
        (stubs / module).mkdir()
        (stubs / module / "__init__.py").write_text(
            f"raise ImportError('{module} is not installed')\n")
    return stubs


def _run(name: str, *args: str, cwd: Path, hide: Path | None = None) -> str:
    path = [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    if hide is not None:
        path.insert(0, str(hide))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{name} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    assert "Traceback" not in done.stderr, done.stderr
    return done.stdout


def _skipped(out: str) -> dict[str, str]:
    """The lines ``<method> skipped: <why>`` of an example's output."""
    return dict(re.findall(r"^(\S+)\s+skipped: (.+)$", out, flags=re.M))


def test_every_example_is_tested():
    assert {p.name for p in EXAMPLES.glob("*.py")} == set(SKIPS_WITHOUT_PETSC)


def test_the_stand_ins_hide_petsc_and_mpi4py(without_petsc, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(without_petsc), str(ROOT)])}
    for module in OPTIONAL:
        done = subprocess.run([sys.executable, "-c", f"import {module}"], env=env, cwd=tmp_path,
                              capture_output=True, text=True, timeout=60)
        assert done.returncode == 1 and f"ImportError: {module} is not installed" in done.stderr


# ----------------------------------------------------------------- run_28deg
def _check_run_28deg(out: str, plots: Path, cwd: Path) -> None:
    png = plots / "vs_28deg.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rel = float(re.search(r"largest relative difference over t >= 1: (\S+)", out).group(1))
    assert 0 <= rel < 1e-4                       # both at rtol 1e-6
    ida, cvode = map(float, re.search(r"Vs\(5\) = (\S+) \(ida\), (\S+) \(cvode\)", out).groups())
    # the coarse uniform grid (1.2 d in depth) is within 3 % of the converged solution
    exact = float(from_table(28.0, [5.0])["Vs"][0])
    assert abs(ida - exact) < 0.03 * exact and abs(cvode - exact) < 0.03 * exact
    assert sorted(os.listdir(cwd)) == ["plots"]      # the runs wrote nothing else


def test_run_28deg_plots_both_backends_and_they_agree(tmp_path):
    out = _run("run_28deg.py", "--quick", "--out", str(tmp_path / "plots"), cwd=tmp_path)
    _check_run_28deg(out, tmp_path / "plots", tmp_path)


# ------------------------------------------------------------- sweep_dataset
def _check_sweep_dataset(out: str, folder: Path) -> None:
    ds = xr.load_dataset(folder / "sweep.nc", mask_and_scale=False)    # as stored: sqrt(g d)
    assert ds["angle"].values.tolist() == [27.0, 28.0, 29.0]
    assert ds["Vs"].dims == ("angle", "time") and ds["V_wall"].dims == ("angle", "time", "z")
    final = ds["Vs"].isel(time=-1).values
    assert np.all(final > 0) and np.all(np.diff(final) > 0)
    assert ds["Vs"].attrs["units"] == "m/s" and ds.sizes["time"] > 100
    assert ds["Vs"].attrs["scale_factor"] == pytest.approx(0.0721, rel=1e-3)
    assert "angle = 28.0" in str(ds["scene"].sel(angle=28.0).values)
    assert ds["verdict"].dims == ("angle",)
    # CF: no coordinate (nor cell bound) has a fill value
    for name in set(ds.coords) | {"z_bounds", "y_bounds"}:
        assert "_FillValue" not in ds[name].attrs, name
    printed = {float(a): float(v) for a, v in
               re.findall(r"theta = (\S+) deg: Vs\(t_end\) = (\S+) sqrt\(g d\)", out)}
    assert printed.keys() == {27.0, 28.0, 29.0}
    np.testing.assert_allclose(list(printed.values()), final, rtol=1e-3)   # printed to 4 digits
    # the coarse grid at 28 deg is within 3 % of the converged solution at t = 5
    exact = float(from_table(28.0, [5.0])["Vs"][0])
    assert abs(printed[28.0] - exact) < 0.03 * exact


def test_sweep_dataset_has_an_angle_dimension(tmp_path):
    out = _run("sweep_dataset.py", "--quick", "--out", str(tmp_path), cwd=tmp_path)
    _check_sweep_dataset(out, tmp_path)


# ------------------------------------------------------------------- heat_2d
def _heat_errors(out: str) -> dict[str, tuple[float, float]]:
    lines = [l for l in out.splitlines() if "max relative error" in l]
    for line in lines:
        assert "coloured finite differences (9 colours)" in line
    return {l.split()[0]: tuple(map(float, re.search(r"error (\S+) \(allowed (\S+)\)",
                                                     l).groups())) for l in lines}


def _check_heat_errors(errors: dict) -> None:
    # the quick grid, 12 x 12 cells: the cell-centred mode cos(pi y) cos(pi z) is
    # an eigenvector of the discrete Laplacian with eigenvalue 8 sin^2(pi h / 2) / h^2,
    # so the error against exp(-2 pi^2 t) at t = 0.05 is the space error alone
    h, t_end = 1 / 12, 0.05
    semi_discrete = 8 * np.sin(np.pi * h / 2) ** 2 / h ** 2
    expected = np.expm1((2 * np.pi ** 2 - semi_discrete) * t_end)
    for method, (error, allowed) in errors.items():
        assert error < allowed < 1e-2, method
        assert error == pytest.approx(expected, rel=1e-2), method   # printed to 3 digits


def test_heat_2d_meets_the_analytic_decay_on_every_backend(tmp_path):
    out = _run("heat_2d.py", "--quick", cwd=tmp_path)
    errors = _heat_errors(out)
    if HAVE_PETSC:
        assert list(errors) == ["cvode", "ida", "petsc", "cn"] and not _skipped(out)
    else:
        assert list(errors) == ["cvode", "ida", "cn"]
        assert list(_skipped(out)) == ["petsc"]
    _check_heat_errors(errors)


# ------------------------------------------------ every example without PETSc
#: What each example skips without petsc4py and mpi4py.
SKIPS_WITHOUT_PETSC = {"run_28deg.py": [], "sweep_dataset.py": [], "heat_2d.py": ["petsc"]}


@pytest.mark.parametrize("name", sorted(SKIPS_WITHOUT_PETSC))
def test_every_example_runs_without_petsc(name, without_petsc, tmp_path):
    args = ["--quick"] + (["--out", str(tmp_path / "plots")] if name == "run_28deg.py" else
                          ["--out", str(tmp_path)] if name == "sweep_dataset.py" else [])
    out = _run(name, *args, cwd=tmp_path, hide=without_petsc)
    skipped = _skipped(out)
    assert list(skipped) == SKIPS_WITHOUT_PETSC[name]
    for why in skipped.values():                 # why, and what to install
        assert "petsc4py is not installed" in why and "the petsc extra" in why
    if name == "run_28deg.py":
        _check_run_28deg(out, tmp_path / "plots", tmp_path)
    elif name == "sweep_dataset.py":
        _check_sweep_dataset(out, tmp_path)
    else:
        errors = _heat_errors(out)
        assert list(errors) == ["cvode", "ida", "cn"]
        _check_heat_errors(errors)


# ------------------------------------------- the examples' output folders
def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() if p.is_file() else None
            for p in sorted(root.rglob("*"))}


@pytest.mark.parametrize("name,written", [("sweep_dataset.py", "sweep.nc"),
                                          ("run_28deg.py", "vs_28deg.png")])
def test_an_example_writes_a_new_folder_and_never_a_users_file(name, written, tmp_path):
    """By default a new folder named after the example (``-2`` beside one
    that exists); ``--out`` a folder that is not empty, with a file of the
    example's name in it, is refused before anything runs (exit 2)."""
    (tmp_path / written).write_text("the user's\n")
    stem = name[:-3]
    (tmp_path / stem).mkdir()                        # a user's folder of the default name
    (tmp_path / stem / "keep.txt").write_text("kept\n")
    before = _tree(tmp_path)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [
        os.environ.get("PYTHONPATH")])]), "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, str(EXAMPLES / name), "--quick", "--out", "."],
                          cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 2 and "--out . exists and is not empty" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and _tree(tmp_path) == before
    out = _run(name, "--quick", cwd=tmp_path)
    assert f"{stem}-2/{written}" in out
    after = _tree(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith(f"{stem}-2")} == before
    assert sorted(os.listdir(tmp_path / f"{stem}-2")) == [written]
