"""Scenes: scene files and their errors, the shipped paper scenes,
the reduced builds against the full ones, streamed outputs that survive an
interruption, NetCDF with attributes, and 'no flow' at once."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest

import mol
from problems.granular.cli import PAPER_ANGLES, main
from problems.granular.model.params import ChannelParams
from problems.granular.app.runner import build_system, run
from problems.granular.app.scene import read_scene, shipped_scenes

from tests.conftest import fit_order

ROOT = Path(__file__).resolve().parents[3]
SMALL_SCENE = """
name = "small"
[geometry]
width = 15.0
[numerics]
grid = [4, 20]
[inclination]
angle = 28.0
[output]
t_end = 3.0
plots = false
"""


def _series(path: Path) -> dict:
    rows = list(csv.DictReader(open(path)))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_the_paper_scenes_ship_and_hold_the_paper_parameters(capsys):
    scenes = shipped_scenes()
    assert sorted(read_scene(p).values["angle"] for p in scenes.values()) == sorted(PAPER_ANGLES)
    default = ChannelParams(angle_deg=28.0)
    for name, path in scenes.items():
        v = read_scene(name).values
        assert name == v["scene_name"] == f"paper-{v['angle']:g}"
        for key in ("mu_s", "mu_2", "I0", "phi", "mu_w", "width"):
            assert v[key] == pytest.approx(getattr(default, key), rel=1e-15), (name, key)
        assert v["depth"] is None and v["grid"] is None and v["stop"] == "steady"
    assert main(["scenes"]) == 0
    listing = capsys.readouterr().out
    assert all(f"paper-{a:g}" in listing for a in PAPER_ANGLES)
    assert main(["scenes", "paper-28"]) == 0
    assert tomllib.loads(capsys.readouterr().out)["inclination"]["angle"] == 28.0


def test_a_scene_file_runs_flags_override_it_and_the_resolved_scene_reruns_exactly(tmp_path):
    scene = tmp_path / "small.toml"
    scene.write_text(SMALL_SCENE)
    out = tmp_path / "a"
    assert main(["run", str(scene), "--t-end", "2", "--quiet", "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["scene"]["output"]["t_end"] == 2.0                  # the flag won
    assert record["system"]["params"]["width"] == 15.0                # the file's value
    assert record["system"]["grid"]["ny"] == 4 and record["state"] == "finished"
    assert record["scene"]["geometry"]["depth"] == ChannelParams(28.0, width=15.0).H
    assert not list(out.glob("*.png"))                                 # plots = false
    resolved = tomllib.loads((out / "scene.toml").read_text())
    assert resolved == record["scene"]
    again = tmp_path / "b"
    assert main(["run", str(out / "scene.toml"), "--quiet", "--out", str(again)]) == 0
    first, second = _series(out / "timeseries.csv"), _series(again / "timeseries.csv")
    assert first["t"][-1] == 2.0
    np.testing.assert_array_equal(first["Vs"], second["Vs"])


def test_the_default_folder_is_named_after_the_scene(tmp_path, monkeypatch):
    scene = tmp_path / "s.toml"
    scene.write_text(SMALL_SCENE)
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(scene), "--quiet"]) == 0
    assert (tmp_path / "small" / "run.json").is_file()


BAD_SCENES = [
    ("[geometry]\nwidht = 19\n", "[geometry] widht is not a scene key"),
    ("[geomtry]\nwidth = 19\n", "'geomtry' is not a scene section"),
    ("[numerics]\nrtol = 2\n", "[numerics] rtol = 2 is invalid"),
    ("[numerics]\ngrid = [1, 80]\n", "[numerics] grid"),
    ("[numerics]\nbackend = \"rk5\"\n", "[numerics] backend"),
    ("[inclination]\nangle = 95\n", "[inclination] angle = 95"),
    ("[inclination]\nangle = 28\nsteps = [[5, 20], [3, 22]]\n", "[inclination] steps"),
    ("[output]\nobservables = [\"Vs\", \"speed\"]\n", "[output] observables"),
    ("[output]\nstop = \"soon\"\n", "[output] stop"),
    ("[walls]\npresent = false\nmu_w = 0.2\n", "[walls] mu_w"),
    ("[geometry]\nwidth = = 3\n", "not valid TOML"),
    # range checks that need two keys name the scene key, not a flag
    ("[inclination]\nangle = 28\n[material]\nmu_2 = 0.3\n", "[material] mu_2 (scene"),
    ("[inclination]\nangle = 28\n[output]\nt_end = 5.0\nstop = \"steady\"\n", "[output] t_end (scene"),
    ("[inclination]\nangle = 28\n[numerics]\noptions = { bogus = 1 }\n", "[numerics] options"),
]


@pytest.mark.parametrize("text,named", BAD_SCENES)
def test_a_malformed_scene_exits_2_names_the_key_and_writes_nothing(text, named, tmp_path,
                                                                    monkeypatch, capsys):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", str(scene), "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert named in err and "bad.toml" in err, err
    assert sorted(os.listdir(tmp_path)) == ["bad.toml"]


def test_a_missing_scene_and_a_missing_angle_are_input_errors(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for argv, named in ((["run", "nosuch.toml"], "paper-28"), (["run", "--quiet"], "--angle")):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2 and named in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------ reductions
def _observed(params, reduce, **kw):
    result = run(params, t_end=20.0, rtol=1e-8, atol=1e-12, reduce=reduce, **kw)
    assert result.solution.success
    return result


def test_without_wall_friction_the_1d_column_equals_the_2d_grid():
    params = ChannelParams(angle_deg=24.0, mu_w=0.0, depth=20.0, ny=6, nz=40)
    column, grid = _observed(params, True), _observed(params, False)
    assert column.system.n == 40 and grid.system.n == 240
    for key in ("Vs", "Q", "h"):
        np.testing.assert_allclose(column.solution[key], grid.solution[key], rtol=2e-6, atol=1e-9)
    np.testing.assert_allclose(column.solution["V_wall"], grid.solution["V_wall"],
                               rtol=2e-6, atol=1e-9)


#: Errors of the column's steady state against Bagnold's profile, relative to
#: its surface value, at 24 deg on H = 20 d (measured at dz = 0.5, 0.25,
#: 0.125: profile 1.45e-4, 5.3e-5, 1.9e-5; Vs 7.9e-4, 2.8e-4, 1.0e-4; Q 9.1e-5,
#: 2.3e-5, 5.9e-6).  The finite volumes are second order, but the profile's
#: z^(3/2) has an unbounded second derivative at the free surface, which
#: limits the cell values and the surface extrapolation Vs to order 3/2; the
#: depth integral Q keeps order 2.  Each fitted order must reach its expected
#: order less 0.2, and the coarsest grid's errors stay within twice the
#: measured ones.
BAGNOLD_ORDER = {"profile": 1.5, "Vs": 1.5, "Q": 2.0}
BAGNOLD_COARSE_ERROR = {"profile": 3e-4, "Vs": 1.6e-3, "Q": 2e-4}


def _bagnold(z, p):
    """Known answer 1, written here from the model's statement:
    V(z) = (2/3) I_t sqrt(phi cos(theta)) (H^(3/2) - z^(3/2)),
    I_t = I_0 (tan(theta) - mu_s) / (mu_2 - tan(theta))."""
    tan = math.tan(p.theta)
    i_t = p.I0 * (tan - p.mu_s) / (p.mu_2 - tan)
    return (2.0 / 3.0) * i_t * math.sqrt(p.phi * math.cos(p.theta)) * (p.H ** 1.5 - z ** 1.5)


def test_without_walls_the_steady_state_is_bagnolds_profile_at_the_grid_order():
    """The column from rest at 24 deg (mu_s < tan(theta) < mu_2: the whole
    depth flows) is steady by t = 1000 (|dV/dt| < 3e-8) and then equals
    Bagnold's profile; the error falls with the grid at the order the
    profile allows."""
    from problems.granular.model.column import GranularColumn

    errors = {k: [] for k in BAGNOLD_ORDER}
    sizes = (0.5, 0.25, 0.125)
    for dz in sizes:
        p = ChannelParams(angle_deg=24.0, mu_w=0.0, depth=20.0, ny=6, nz=round(20.0 / dz))
        column = GranularColumn(p)
        sol = mol.solve(column, [0.0, 1000.0, 1200.0], rtol=1e-8, atol=1e-12, keep_fields=True)
        assert sol.success, sol.message
        u = sol.fields[-1]
        assert np.max(np.abs(column.rhs(0.0, u))) < 1e-7                     # steady
        surface = _bagnold(0.0, p)
        exact_q = surface * p.H * (1 - 1 / 2.5)          # integral of H^1.5 - z^1.5
        errors["profile"].append(np.max(np.abs(u - _bagnold(column.grid.z_centres, p))) / surface)
        errors["Vs"].append(abs(sol["Vs"][-1] / surface - 1))
        errors["Q"].append(abs(sol["Q"][-1] / exact_q - 1))
    for key, expected in BAGNOLD_ORDER.items():
        order = fit_order(sizes, errors[key])
        assert order >= expected - 0.2, (key, order, errors[key])
        assert errors[key][0] <= BAGNOLD_COARSE_ERROR[key], (key, errors[key])


def test_no_walls_builds_the_column_from_the_command_line(tmp_path):
    out = tmp_path / "col"
    assert main(["run", "--angle", "24", "--no-walls", "--grid", "4x40", "--t-end", "2",
                 "--quiet", "--no-plots", "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["build"] == "column" and record["system"]["n"] == 40
    assert record["scene"]["walls"] == {"present": False, "mu_w": 0.0}


def test_only_the_requested_observables_are_computed_and_kept(tmp_path):
    params = ChannelParams(angle_deg=28.0, ny=4, nz=20)
    full = run(params, t_end=3.0)
    lean = run(params, t_end=3.0, observables=["Vs"])
    assert set(lean.solution.observables) == {"Vs", "Q"}          # Q: the verdict needs it
    np.testing.assert_array_equal(full.solution["Vs"], lean.solution["Vs"])
    out = tmp_path / "lean"
    assert main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--observables", "h",
                 "--quiet", "--no-plots", "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert "profiles.csv" not in names and "profiles.npz" not in names
    assert list(csv.reader(open(out / "timeseries.csv")))[0] == ["t", "Vs", "Q", "h"]
    import xarray as xr

    with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
        assert set(ds.data_vars) == {"Vs", "Q", "h", "z_bounds", "y_bounds"}   # + cell bounds


def test_build_system_picks_the_smallest_build():
    no_friction = ChannelParams(28.0, mu_w=0.0)
    # H = 20 d, all of it the flowing layer of the graded grid
    assert build_system(no_friction).n == no_friction.cells_z == len(no_friction.z_faces()) - 1
    assert build_system(ChannelParams(28.0, mu_w=0.0), reduce=False).n > 100
    assert build_system(ChannelParams(28.0), "dae").n > build_system(ChannelParams(28.0)).n


# ------------------------------------------------------- outputs, NetCDF
def test_netcdf_carries_series_profiles_fields_units_and_provenance(tmp_path):
    import xarray as xr

    out = tmp_path / "nc"
    assert main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--fields", "1,2.5",
                 "--quiet", "--no-plots", "--out", str(out)]) == 0
    series = _series(out / "timeseries.csv")
    with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
        np.testing.assert_allclose(ds["Vs"].values, series["Vs"], rtol=1e-9)
        np.testing.assert_allclose(ds["time"].values, series["t"], rtol=1e-9)
        assert ds["V"].shape == (2, 20, 4) and list(ds["field_time"].values) == [1.0, 2.5]
        assert ds["Vs"].attrs["units"] == "m/s"      # stored in sqrt(g d), scaled to m/s
        assert ds["Vs"].attrs["scale_factor"] == pytest.approx(math.sqrt(9.81 * 0.53e-3))
        assert ds.attrs["command"].startswith("granular-flow run --angle 28")
        assert ds.attrs["version"] and ds.attrs["date"].startswith("20")
        assert ds.attrs["state"] == "finished" and ds.attrs["scene_inclination_angle"] == 28.0
        scene = tomllib.loads(ds.attrs["scene"])
        assert scene["output"]["fields"] == [1.0, 2.5]
        # The stored field is the state: its observables are the series' own.
        system = build_system(ChannelParams(28.0, ny=4, nz=20))
        j = int(np.flatnonzero(series["t"] == 2.5)[0])
        field = ds["V"].values[1].ravel()
        assert system.observables(2.5, field)["Vs"] == pytest.approx(series["Vs"][j], rel=1e-9)


def test_a_failed_run_keeps_its_outputs_up_to_the_failure(tmp_path):
    out = tmp_path / "f"
    assert main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--backend", "cvode",
                 "--rtol", "1e-6", "--atol", "1e-10", "--option", "max_steps=200", "--quiet",
                 "--no-plots", "--out", str(out)]) == 1
    record = json.loads((out / "run.json").read_text())
    import xarray as xr

    rows = list(csv.reader(open(out / "timeseries.csv")))[1:]
    assert record["state"] == "failed" and record["outputs_written"] == len(rows) >= 2
    with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
        assert ds.sizes["time"] == len(rows) and ds.attrs["state"] == "failed"


def test_an_interrupted_run_keeps_everything_up_to_where_it_stopped(tmp_path):
    out = tmp_path / "int"
    cmd = [sys.executable, "-m", "problems.granular.cli", "run", "--angle", "28",
           "--backend", "scipy-bdf", "--rtol", "1e-9", "--grid", "19x70", "--t-end", "200",
           "--quiet", "--no-plots", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    series = out / "timeseries.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if series.exists() and len(series.read_text().splitlines()) > 40:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the run ended before it could be interrupted"
    running = json.loads((out / "run.json").read_text())
    assert running["state"] == "running"                 # written before the first step
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    record = json.loads((out / "run.json").read_text())
    rows = list(csv.reader(open(series)))[1:]
    assert record["state"] == "interrupted" and not record["success"]
    assert 40 <= len(rows) == record["outputs_written"]
    assert float(rows[-1][0]) == pytest.approx(record["t_reached"]) and record["t_reached"] < 200
    import xarray as xr

    with xr.open_dataset(out / "run.nc", mask_and_scale=False) as ds:
        assert ds.sizes["time"] == len(rows) and ds.attrs["state"] == "interrupted"


# ------------------------------------------------ stop rules, no flow
def test_below_the_threshold_no_flow_is_answered_at_once_unless_forced(tmp_path):
    out = tmp_path / "still"
    start = time.perf_counter()
    assert main(["run", "--angle", "20", "--quiet", "--no-plots", "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["integrated"] is False and record["verdict"].startswith("no flow:")
    series = _series(out / "timeseries.csv")
    assert series["t"][-1] == 200 and not series["Vs"].any() and not series["Q"].any()
    forced = tmp_path / "forced"
    assert main(["run", "--angle", "20", "--force", "--grid", "4x20", "--t-end", "5", "--quiet",
                 "--no-plots", "--out", str(forced)]) == 0
    record = json.loads((forced / "run.json").read_text())
    assert record["integrated"] is True and record["stats"]["n_steps"] > 0
    assert "creep" in record["verdict"]
    # a schedule that climbs above the threshold is integrated
    up = tmp_path / "up"
    assert main(["run", "--angle", "20", "--angle-step", "1:28", "--grid", "4x20", "--t-end",
                 "3", "--quiet", "--no-plots", "--out", str(up)]) == 0
    assert json.loads((up / "run.json").read_text())["integrated"] is True
    assert time.perf_counter() - start < 60


def test_stop_steady_in_a_scene_reports_when_the_flow_became_steady(tmp_path):
    scene = tmp_path / "steady.toml"
    scene.write_text('[inclination]\nangle = 26.1\n[numerics]\ngrid = [4, 20]\n'
                     '[output]\nt_end = 1000.0\nstop = "steady"\nsteady_rate = 1e-3\n'
                     'steady_window = 10.0\nplots = false\n')
    out = tmp_path / "s"
    assert main(["run", str(scene), "--quiet", "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["verdict"].startswith("steady state reached at t = ")
    assert 20 < record["t_steady"] <= record["t_reached"] < 1000


def test_the_manual_scene_example_is_a_valid_scene():
    from problems.granular.app.scene import parse_scene

    text = (ROOT / "docs" / "cli.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    scene = parse_scene(tomllib.loads(block), "docs/cli.md")
    assert scene.values["walls"] is False and scene.values["angle_step"] == [(100.0, 22.0)]
    assert scene.values["fields"] == [100.0, 400.0] and scene.values["stop"] == "steady"


def test_the_automatic_depth_matches_a_deep_box():
    """H = max(2 z_c + 10, 20) = 35 d at 28 deg against a 100 d box, on a 1 d
    grid: the bottom does not reach the flow (measured 8e-5 on the default grid)."""
    auto = ChannelParams(angle_deg=28.0, ny=10)
    deep = auto.with_(depth=100.0)
    a = run(auto.with_(nz=int(auto.H)), t_end=50.0, rtol=1e-8, atol=1e-12).solution
    b = run(deep.with_(nz=100), t_end=50.0, rtol=1e-8, atol=1e-12).solution
    assert auto.H == 35.0
    sel = a.t >= 0.5
    for key in ("Vs", "Q"):
        np.testing.assert_allclose(a[key][sel], b[key][sel], rtol=3e-4)


def test_the_resolved_scene_of_a_schedule_reruns_at_the_depth_that_ran(tmp_path):
    """With steps and no depth, the run uses the steepest angle's default depth;
    scene.toml must say so, or a rerun would use another box."""
    out = tmp_path / "steps"
    assert main(["run", "--angle", "26", "--angle-step", "1:30", "--grid", "4x20", "--t-end",
                 "2", "--quiet", "--no-plots", "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    deepest = ChannelParams(30.0).H
    assert deepest > ChannelParams(26.0).H
    assert record["scene"]["geometry"]["depth"] == deepest
    assert record["system"]["params"]["depth_used"] == deepest
    z = sorted({float(r["z"]) for r in csv.DictReader(open(out / "profiles.csv"))})
    np.testing.assert_allclose(z, (np.arange(20) + 0.5) * deepest / 20)   # the run's grid
    still = tmp_path / "still"
    assert main(["run", "--angle", "20", "--quiet", "--no-plots", "--out", str(still)]) == 0
    assert tomllib.loads((still / "scene.toml").read_text())["inclination"]["angle"] == 20.0


def test_every_scene_choice_can_be_undone_from_the_command_line(tmp_path):
    """--depth auto over a scene's depth, --no-stop-steady over stop = "steady"."""
    scene = tmp_path / "s.toml"
    scene.write_text('[geometry]\ndepth = 50.0\n[inclination]\nangle = 26.1\n'
                     '[numerics]\ngrid = [4, 20]\n[output]\nt_end = 60.0\nstop = "steady"\n'
                     'steady_rate = 0.5\nsteady_window = 2.0\nplots = false\n')
    out = tmp_path / "o"
    assert main(["run", str(scene), "--depth", "auto", "--no-stop-steady", "--quiet",
                 "--out", str(out)]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["scene"]["geometry"]["depth"] == ChannelParams(26.1).H != 50.0
    assert record["scene"]["output"]["stop"] == "end" and record["t_reached"] == 60.0
    steady = tmp_path / "steady"
    assert main(["run", str(scene), "--quiet", "--out", str(steady)]) == 0
    assert json.loads((steady / "run.json").read_text())["t_reached"] < 60.0


def test_a_writer_closed_before_any_output_still_writes_run_json(tmp_path):
    from problems.granular.app.outputs import RunWriter

    system = build_system(ChannelParams(28.0, ny=4, nz=20))
    writer = RunWriter(tmp_path / "w", system, {"command": ["x"]}).open()
    writer.close({"state": "crashed", "message": "before the first output"})
    record = json.loads((tmp_path / "w" / "run.json").read_text())
    assert record["state"] == "crashed" and record["outputs_written"] == 0
    assert not (tmp_path / "w" / "run.nc").exists()


def test_a_crash_keeps_the_outputs_and_says_where(tmp_path, monkeypatch):
    """An exception inside the run (here from the observables at t > 1) ends
    it: the rows written so far stay, run.json says crashed and where."""
    from problems.granular.model.channel import GranularChannel

    real = GranularChannel.observables

    def failing(self, t, u):
        if t > 1.0:
            raise RuntimeError("injected fault")
        return real(self, t, u)

    monkeypatch.setattr(GranularChannel, "observables", failing)
    out = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="injected fault"):
        main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet", "--no-plots",
              "--out", str(out)])
    record = json.loads((out / "run.json").read_text())
    rows = list(csv.reader(open(out / "timeseries.csv")))[1:]
    assert record["state"] == "crashed" and "injected fault" in record["message"]
    assert record["outputs_written"] == len(rows) > 10 and float(rows[-1][0]) <= 1.0
    assert record["t_reached"] == float(rows[-1][0])
