"""The command line: outputs of a run, a failed run, and every bad input."""
from __future__ import annotations

import csv
import json
import os
import tomllib

import numpy as np
import pytest

from problems.granular import ChannelParams
from problems.granular.cli import main

SMALL = ["--grid", "4x20", "--t-end", "3", "--quiet"]


def test_run_writes_every_output(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "--angle", "28", "--plots", "all", "--out", str(out)] + SMALL) == 0
    names = {p.name for p in out.iterdir()}
    assert {"timeseries.csv", "profiles.csv", "profiles.npz", "run.json", "summary.png",
            "Vs.png", "Q.png", "h.png", "wall_profiles.png"} <= names
    record = json.loads((out / "run.json").read_text())
    assert {"summary.png", "Vs.png", "wall_profiles.png"} <= set(record["files"])


def test_a_run_draws_its_summary_figure_alone_by_default(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "--angle", "28", "--out", str(out)] + SMALL) == 0
    assert {p.name for p in out.glob("*.png")} == {"summary.png"}
    record = json.loads((out / "run.json").read_text())
    assert "summary.png" in record["files"] and "Vs.png" not in record["files"]
    assert tomllib.loads((out / "scene.toml").read_text())["output"]["figures"] == "summary"
    rows = list(csv.reader(open(out / "timeseries.csv")))
    assert rows[0] == ["t", "Vs", "Q", "h", "lambda"]
    t = np.array([float(r[0]) for r in rows[1:]])
    assert t[0] == 0 and t[-1] == 3 and {0.5, 1.0, 2.0, 3.0} <= set(t)
    record = json.loads((out / "run.json").read_text())
    assert record["success"] and record["backend"] == "ida"
    assert record["system"]["params"]["angle_deg"] == 28
    assert record["stats"]["n_rhs"] > 0 and record["versions"]["numpy"]
    prof = np.load(out / "profiles.npz")
    assert prof["V_wall"].shape == (t.size, 20)


def test_default_folder_is_named_after_the_angle(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--angle", "27.03", "--no-plots"] + SMALL) == 0
    assert main(["run", "--angle", "27.03", "--no-plots"] + SMALL) == 0
    assert sorted(os.listdir(tmp_path)) == ["theta_27.03", "theta_27.03-2"]


def test_failed_run_exits_nonzero_and_keeps_partial_outputs(tmp_path, capsys):
    out = tmp_path / "f"
    code = main(["run", "--angle", "28", "--out", str(out), "--option", "max_steps=20",
                 "--no-plots"] + SMALL)
    assert code == 1
    assert "integration failed" in capsys.readouterr().err
    record = json.loads((out / "run.json").read_text())
    assert not record["success"] and record["t_fail"] < 3
    assert len(list(csv.reader(open(out / "timeseries.csv")))) >= 2


BAD = [
    (["--angle", "0"], "angle"),
    (["--angle", "90"], "angle"),
    (["--angle", "-5"], "angle"),
    (["--angle", "28", "--depth", "0"], "depth"),
    (["--angle", "28", "--width", "-1"], "width"),
    (["--angle", "28", "--rtol", "0"], "rtol"),
    (["--angle", "28", "--atol", "-1e-9"], "atol"),
    (["--angle", "28", "--t-end", "0"], "t-end"),
    (["--angle", "28", "--delta", "0"], "delta"),
    (["--angle", "28", "--eps", "-1"], "eps"),
    (["--angle", "28", "--mu-2", "0.3"], "mu-2"),
    (["--angle", "28", "--backend", "rk4-magic"], "backend"),
    (["--angle", "28", "--option", "bogus=1"], "option"),
    (["--angle", "28", "--grid", "19by80"], "grid"),
    (["--angle", "28", "--grid", "1x80"], "grid"),
    (["--angle", "28", "--backend", "bdf2"], "dt"),
    (["--angle", "28", "--backend", "bdf2", "--dt", "0"], "dt"),
    (["--angle", "28", "--backend", "bdf2", "--dt", "500"], "dt"),
    (["--angle", "28", "--dt", "0.1"], "dt"),
    (["--angle", "28", "--angle-step", "5"], "angle-step"),
    (["--angle", "28", "--angle-step", "500:20"], "angle-step"),
    (["--angle", "28", "--angle-step", "5:95"], "angle-step"),
]


@pytest.mark.parametrize("args,name", BAD)
def test_bad_input_exits_2_names_the_parameter_and_writes_nothing(args, name, tmp_path,
                                                                 monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run"] + args)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert name in err and ("allowed" in err or "expected" in err)
    assert os.listdir(tmp_path) == []


def test_bad_sweep_input(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for args in (["--angles", "28", "95"], ["--angles", "28", "--jobs", "0"]):
        with pytest.raises(SystemExit) as info:
            main(["sweep"] + args)
        assert info.value.code == 2
    assert os.listdir(tmp_path) == []


def test_sweep_runs_angles_in_parallel_and_plots_them(tmp_path):
    out = tmp_path / "s"
    code = main(["sweep", "--angles", "20", "28", "--jobs", "2", "--out", str(out)] + SMALL)
    assert code == 0
    assert {"sweep_Vs.png", "sweep_Q.png", "sweep_h.png", "theta_20", "theta_28"} <= {
        p.name for p in out.iterdir()}
    # the sweep's figures are its summary: no angle draws its own by default
    for angle in ("theta_20", "theta_28"):
        assert not list((out / angle).glob("*.png"))
        record = json.loads((out / angle / "run.json").read_text())
        assert not any(f.endswith(".png") for f in record["files"])


def test_a_sweep_with_all_plots_draws_each_angles_figures_too(tmp_path):
    out = tmp_path / "s"
    assert main(["sweep", "--angles", "28", "--plots", "all", "--out", str(out)] + SMALL) == 0
    assert {"sweep_Vs.png", "sweep_Q.png", "sweep_h.png"} <= {p.name for p in out.iterdir()}
    assert {"summary.png", "Vs.png", "Q.png", "h.png", "wall_profiles.png"} <= {
        p.name for p in (out / "theta_28").glob("*.png")}


def test_fixed_step_run_records_its_step_and_an_unstable_one_fails(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["run", "--angle", "28", "--backend", "bdf2", "--dt", "0.05", "--out", str(out),
                 "--no-plots"] + SMALL) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["backend_options"]["dt"] == 0.05 and record["stats"]["n_steps"] == 60
    assert record["backend_info"]["lu_factorisations"] >= 1
    bad = tmp_path / "e"
    assert main(["run", "--angle", "28", "--backend", "euler", "--dt", "0.01", "--out", str(bad),
                 "--no-plots"] + SMALL) == 1
    assert "stability limit" in capsys.readouterr().err
    record = json.loads((bad / "run.json").read_text())
    assert not record["success"] and record["backend_info"]["stability_limit_dt"] < 1e-6


def test_angle_step_down_below_the_threshold_stops_the_flow(tmp_path):
    out = tmp_path / "step"
    assert main(["run", "--angle", "28", "--angle-step", "2:20", "--out", str(out),
                 "--no-plots"] + SMALL + ["--t-end", "10"]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["angle_schedule"] == [[2.0, 20.0]] and record["system"]["params"]["angle_deg"] == 20
    assert record["verdict"].startswith("the flow stopped at t = ")
    t_stop = float(record["verdict"].split("t = ")[1].split(" ")[0])
    assert 2 < t_stop < 10
    rows = list(csv.reader(open(out / "timeseries.csv")))[1:]
    assert 2.0 in {float(r[0]) for r in rows}               # the jump is an output time
    # Stopped too early to tell: the verdict says so instead.
    early = tmp_path / "early"
    assert main(["run", "--angle", "28", "--angle-step", "2:20", "--out", str(early),
                 "--no-plots"] + SMALL + ["--t-end", f"{(2 + t_stop) / 2:.3f}"]) == 0
    assert json.loads((early / "run.json").read_text())["verdict"].startswith(
        "the flow has not stopped by t = ")


def test_stop_steady_ends_the_run_at_the_steady_state(tmp_path):
    out = tmp_path / "steady"
    assert main(["run", "--angle", "26.1", "--stop-steady", "1e-3", "--steady-window", "10",
                 "--out", str(out), "--no-plots", "--grid", "4x20", "--quiet",
                 "--t-end", "1000"]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["success"] and record["verdict"].startswith("steady state reached at t = ")
    assert 20 < record["t_reached"] < 1000
    for bad in (["--stop-steady", "0"], ["--stop-steady", "1e-4", "--steady-window", "5000"]):
        with pytest.raises(SystemExit) as info:
            main(["run", "--angle", "26.1", "--out", str(tmp_path / "x")] + bad + SMALL)
        assert info.value.code == 2


def test_the_run_reuses_the_system_built_for_the_writer():
    """runner.run takes the caller's first-segment system instead of building
    it again (the CLI builds one for its output writer)."""
    from problems.granular.app.runner import build_system, run

    params = ChannelParams(28.0, ny=4, nz=20)
    built = build_system(params, "ode")
    times = np.linspace(0.0, 1.0, 5)
    reused = run(params, times=times, first_system=built)
    fresh = run(params, times=times)
    assert reused.system is built and fresh.system is not built
    np.testing.assert_array_equal(reused.solution["Vs"], fresh.solution["Vs"])


def test_graded_sizes_with_a_uniform_grid_are_said_to_be_unused(tmp_path, capsys):
    assert main(["run", "--angle", "28", "--out", str(tmp_path / "u"), "--spacing", "0.3",
                 "--no-plots"] + SMALL) == 0
    err = capsys.readouterr().err
    assert "--spacing not used" in err and "uniform grid" in err
    record = json.loads((tmp_path / "u" / "run.json").read_text())
    assert record["system"]["grid"]["ny"] == 4 and record["system"]["grid"]["nz"] == 20


def test_the_command_line_is_consistent_across_subcommands():
    from problems.granular.cli.arguments import build_parser

    parser = build_parser()
    for name, sub in parser.subcommands.items():
        flags = {f for a in sub._actions for f in a.option_strings}
        if name != "scenes":
            assert "--quiet" in flags, name
    study = {f for a in parser.subcommands["study"]._actions for f in a.option_strings}
    stress = {f for a in parser.subcommands["stress"]._actions for f in a.option_strings}
    assert {"--methods", "--backends"} <= study and {"--methods", "--backends"} <= stress
    assert (parser.parse_args(["study", "--angle", "28", "--backends", "ida"]).methods
            == ["ida"])
    text = parser.subcommands["run"].format_help()
    for section in ("inclination:", "model (channel and material):",
                    "numerics (grid, regularisation, integrator):", "output:"):
        assert section in text


def test_an_input_error_points_to_the_subcommands_help(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "95", "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("granular-flow run: error: --angle")
    assert err[1:] == ["see granular-flow run --help"]


def test_the_run_figures_in_the_format_asked(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "--angle", "28", "--grid", "4x20", "--t-end", "5", "--quiet",
                 "--plot-format", "svg", "--no-log-time", "--plots", "all",
                 "--out", str(out)]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"summary.svg", "Vs.svg", "Q.svg", "h.svg", "wall_profiles.svg"} <= names
    assert not any(n.endswith(".png") for n in names)
    import tomllib

    scene = tomllib.loads((out / "scene.toml").read_text())["output"]
    assert scene["plot_format"] == "svg" and scene["log_time"] is False
