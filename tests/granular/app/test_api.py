"""``problems.granular.run``: one run from Python, configured, checked and
run as ``granular-flow run`` does, and its dataset as ``run.nc`` holds it."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
import xarray as xr

import problems.granular as granular
from problems.granular import InputError, RunConfig
from problems.granular.cli import main

SMALL = dict(grid=(4, 20), t_end=3)


def _same_dataset(a: xr.Dataset, b: xr.Dataset, skip_attrs=("date",)) -> None:
    assert set(a.data_vars) == set(b.data_vars) and set(a.coords) == set(b.coords)
    for name in [*a.data_vars, *a.coords]:
        assert a[name].dims == b[name].dims, name
        np.testing.assert_allclose(a[name].values, b[name].values, rtol=1e-12, err_msg=name)
        fill = ("_FillValue",)      # NaN, as stored: no value equals it
        assert {k: v for k, v in a[name].attrs.items() if k not in fill} \
            == {k: v for k, v in b[name].attrs.items() if k not in fill}, name
    keys = set(a.attrs) - set(skip_attrs)
    assert keys == set(b.attrs) - set(skip_attrs)
    for key in keys:
        assert str(a.attrs[key]) == str(b.attrs[key]), key


def test_a_run_writes_nothing_and_its_dataset_is_the_run_nc_of_the_cli(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    result = granular.run(angle=28, **SMALL)
    assert os.listdir(tmp_path) == [] and result.out is None
    assert result.solution.success and result.solution.method == "ida"
    assert result.solution.t[-1] == 3 and result.config.numerics.rtol == 1e-4
    ds = result.to_xarray()
    assert main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet",
                 "--out", str(tmp_path / "cli")]) == 0
    cli = xr.load_dataset(tmp_path / "cli" / "run.nc", mask_and_scale=False)
    _same_dataset(ds, cli, skip_attrs=("date", "command", "history", "versions"))
    np.testing.assert_allclose(ds["Vs"], result.solution["Vs"])
    assert ds["Vs"].attrs["units"] == "m/s"      # the values as stored: in sqrt(g d)
    assert ds["Vs"].attrs["scale_factor"] == pytest.approx(0.0721, rel=1e-3)


def test_out_writes_the_files_of_the_cli_and_to_xarray_is_its_run_nc(tmp_path):
    result = granular.run(angle=28, out=tmp_path / "r", fields=[1.0, 3.0], **SMALL)
    assert result.out == tmp_path / "r"
    names = set(os.listdir(result.out))
    assert {"run.json", "run.nc", "timeseries.csv", "scene.toml", "summary.png"} <= names
    record = json.loads((result.out / "run.json").read_text())
    assert record["state"] == "finished" and record["command"][0] == "problems.granular.run"
    written = xr.load_dataset(result.out / "run.nc", mask_and_scale=False)
    ds = result.to_xarray()
    assert ds["V"].dims == ("field_time", "z", "y") and ds["field_time"].values.tolist() == [1, 3]
    _same_dataset(ds, written, skip_attrs=())
    with pytest.raises(InputError, match="out .* exists and is not empty"):
        granular.run(angle=28, out=tmp_path / "r", **SMALL)
    assert granular.run(angle=28, out=tmp_path / "r", overwrite=True, **SMALL).solution.success


def test_a_shipped_scene_a_scene_file_and_a_config(tmp_path):
    with pytest.raises(InputError, match=r"\[output\] steady_window \(scene paper-28\)"):
        granular.run("paper-28", **SMALL)          # its steady stop's window is 50
    with pytest.raises(InputError, match=r"steady_window"):
        granular.run("paper-28", stop_steady=None, **SMALL)   # None: the scene's stop stays
    by_name = granular.run("paper-28", stop_steady=False, **SMALL)
    assert by_name.params.angle_deg == 28 and by_name.config.name == "paper-28"
    assert by_name.config.output.stop_steady is None and by_name.t_steady is None
    scene = tmp_path / "s.toml"
    scene.write_text('[inclination]\nangle = 27.5\n[numerics]\nbackend = "cvode"\n')
    by_file = granular.run(scene, **SMALL)
    assert by_file.params.angle_deg == 27.5 and by_file.solution.method == "cvode"
    again = granular.run(by_file.config, backend="ida", t_end=2)
    assert again.solution.method == "ida" and again.solution.t[-1] == 2
    assert again.params.angle_deg == 27.5
    assert isinstance(again.config, RunConfig)


def test_below_the_threshold_the_answer_is_at_rest_and_has_a_dataset():
    result = granular.run(angle=20, **SMALL)
    assert not result.integrated and result.solution is None
    ds = result.to_xarray()
    assert ds.attrs["state"] == "not integrated" and float(ds["Vs"].max()) == 0


@pytest.mark.parametrize("settings,words", [
    (dict(angle=95), "angle = 95 is invalid: allowed degrees in the open interval (0, 90)"),
    (dict(angle=28, rtol=2.0), "rtol = 2.0 is invalid: allowed"),
    (dict(angle=28, atol=1e-3), "atol = 0.001 is invalid: allowed 1e-20 <= atol <= 1e-08"),
    (dict(angle=28, t_end=-1), "t_end = -1 is invalid"),
    (dict(angle=28, refine=100), "refine = 100.0 is invalid: allowed a factor in [0.1, 64]"),
    (dict(angle=28, backend="foo"), "backend = 'foo' is invalid: allowed \"cvode\""),
    (dict(angle=28, options={"max_order": 9}), "max_order"),
    (dict(angle=28, backend="euler"), "dt"),
    (dict(angle=28, steps=[(5, 20)]), "steps times [5.0]: allowed increasing times in (0, "),
    (dict(angle=28, out=""), "out '' is empty"),
    (dict(angel=28), "'angel' is not a setting of a run (did you mean 'angle'?)"),
    ({}, "angle is required"),
    (dict(angle=28, error_estimate=True), "error_estimate = True writes"),
])
def test_a_bad_setting_is_an_input_error_naming_it(settings, words, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as info:
        granular.run(**{**dict(t_end=3, grid=(4, 20)), **settings})
    assert words in str(info.value)
    assert os.listdir(tmp_path) == []


def test_a_scene_that_cannot_be_read_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not a shipped scene"):
        granular.run("no-such-scene")
    bad = tmp_path / "bad.toml"
    bad.write_text("[numerics]\nrtol = 5\n")
    with pytest.raises(InputError, match=r"\[numerics\] rtol = 5 is invalid"):
        granular.run(bad, angle=28)


def test_a_program_s_config_runs_its_own_channel():
    from problems.granular import ChannelParams

    config = RunConfig.of(ChannelParams(28.0, ny=4, nz=20), backend="cvode", t_end=2,
                          options={"max_order": 3})
    result = granular.run(config, t_end=3, options={"max_steps": 10**5})
    assert result.system.n == 80 and result.solution.method == "cvode"
    assert result.solution.t[-1] == 3
    assert result.solution.options["max_order"] == 3
    assert result.solution.options["max_steps"] == 10**5
    fixed = granular.run(RunConfig.of(ChannelParams(28.0, ny=4, nz=20), backend="beuler",
                                      t_end=1, options={"dt": 0.05}))
    assert fixed.solution.options["dt"] == 0.05 and fixed.solution.success


def test_the_entry_point_is_loaded_only_when_used():
    import subprocess
    import sys

    code = ("import sys, problems.granular as g; before = 'problems.granular.app.api' in "
            "sys.modules; g.run; print(before, 'problems.granular.app.api' in sys.modules, "
            "'numba' in sys.modules, 'xarray' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.split() == ["False", "True", "False", "False"]


def test_a_result_of_the_run_path_alone_has_a_dataset_of_its_solution():
    from problems.granular import ChannelParams
    from problems.granular.app.runner import run

    result = run(ChannelParams(28.0, ny=4, nz=20), backend="cvode", t_end=2)
    ds = result.to_xarray()
    np.testing.assert_array_equal(ds["Vs"], result.solution["Vs"])
    assert ds["V_wall"].dims == ("time", "z") and ds.attrs["backend"] == "cvode"
    assert ds.attrs["state"] == "finished" and ds.attrs["scene"] == ""


@pytest.mark.parametrize("name", ["rtol", "atol", "backend", "t_end", "depth", "grid",
                                  "stop_steady", "steady_window", "fields", "refine"])
def test_none_leaves_every_setting_as_the_scene_has_it(name):
    from problems.granular.app.api import configure

    for scene in ("paper-28", None):
        base = configure(scene, angle=28)
        with_none = configure(scene, angle=28, **{name: None})
        assert with_none.numerics == base.numerics and with_none.output == base.output
        assert with_none.params() == base.params()
    assert configure("paper-28", angle=28).output.stop_steady is not None
    assert configure("paper-28", angle=28, stop_steady=False).output.stop_steady is None
