"""Measured figures of README.md and docs/, rerun: each test reads the figure
from the document's own text, reruns what produced it, and fails when the
code no longer gives it within the precision the document states (a
percentage to 0.01 % within 0.005 %, an error to two digits within half a
unit of its last digit, a count of steps or unknowns exactly).

Only deterministic figures from solver runs of a few seconds are here: no
wall time, no memory.  Commands shown in README.md and docs/cli.md are run
by ``tests/test_documented_commands.py``; this file covers the figures of
tables and prose that no command line shows."""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.solver_tuning import tuned
from problems.granular.app.runner import build_system, output_times
from problems.granular.studies import converged as pde

ROOT = Path(__file__).resolve().parents[1]
#: The paper's seven angles (docs/model.md).
PAPER_ANGLES = [26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15]


def text(doc: str) -> str:
    return (ROOT / doc).read_text()


def table_rows(doc: str, first_cell: str) -> list[list[str]]:
    """The cells of every table row of ``doc`` whose first cell matches the
    regular expression ``first_cell``."""
    rows = []
    for line in text(doc).splitlines():
        line = line.strip()
        if line.startswith("|") and not line.startswith("|---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            if re.fullmatch(first_cell, cells[0]):
                rows.append(cells)
    return rows


def table(doc: str, header: str) -> list[list[str]]:
    """The cells of the body rows of the table of ``doc`` whose header row
    starts with ``header``."""
    rows, inside = [], False
    for line in text(doc).splitlines():
        line = line.strip()
        if not line.startswith("|"):
            if inside:
                break
            continue
        if line.startswith(header):
            inside = True
        elif inside and not line.startswith("|---"):
            rows.append([c.strip() for c in line.strip("|").split("|")])
    assert rows, f"{doc} has no table headed {header!r}"
    return rows


def percent(cell: str) -> float:
    """``"0.24 %"`` -> 0.24."""
    return float(cell.rstrip("%").strip())


def assert_percent(measured: float, shown: str, what: str) -> None:
    """A relative error (a fraction) against a percentage shown to 0.01 %."""
    assert abs(100 * measured - percent(shown)) <= 0.005 + 1e-9, (
        f"{what}: the document says {shown}, the code gives {100 * measured:.4f} %")


def assert_digits(measured: float, shown: str, what: str) -> None:
    """A number against its shown value (``2.2e-06``) within half a unit of
    the shown value's last digit."""
    mantissa = shown.lower().split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    exponent = int(shown.lower().split("e")[1]) if "e" in shown.lower() else 0
    tol = 0.5 * 10.0 ** (exponent - decimals) * (1 + 1e-9)
    assert abs(measured - float(shown)) <= tol, (
        f"{what}: the document says {shown}, the code gives {measured:.3e}")


# ------------------------------------------------- the default against the former
def _setups(angle):
    """The default run (graded grid, IDA rtol 1e-4) and the former default
    (uniform 0.5 d, CVODE rtol 1e-6), as `benchmarks/bench_default_grid.py`
    solves them."""
    p = ChannelParams(angle)
    return {"default": (p, dict(method="ida", rtol=1e-4, atol=1e-8)),
            "former": (ChannelParams(angle, ny=19, nz=int(np.ceil(p.H / 0.5))),
                       dict(method="cvode", rtol=1e-6, atol=1e-10))}


def _errors(sol, ref, times, since):
    sel = np.asarray(times) >= since
    return {k: float(np.max(np.abs(np.asarray(sol[k])[sel] / np.asarray(ref.values[k])[sel] - 1)))
            for k in ("Vs", "Q")}


@pytest.fixture(scope="module")
def default_runs() -> dict:
    """``{(angle, "default"|"former"): {"n", "steps", "t>=1", "t>=0.5"}}``
    at the paper's angles to t = 200, errors against the converged solution
    at its tabulated times."""
    times = list(pde.TIMES)
    out = {}
    for angle in PAPER_ANGLES:
        ref = pde.from_table(angle, times)
        assert ref is not None, angle
        for name, (params, kw) in _setups(angle).items():
            system = GranularChannel(params)
            system.select_observables(["Vs", "Q"])
            sol = mol.solve(system, times, **kw, **tuned(kw["method"]))
            assert sol.success, (angle, name, sol.message)
            out[angle, name] = {"n": system.n, "steps": sol.stats.n_steps,
                                "t>=1": _errors(sol, ref, times, 1.0),
                                "t>=0.5": _errors(sol, ref, times, 0.5)}
    return out


def test_default_run_table(default_runs):
    """docs/accuracy/default_run.md: unknowns, steps and the four errors of
    every row, default and former."""
    rows = table_rows("docs/accuracy/default_run.md", r"\d+(\.\d+)?")
    assert {(float(r[0]), r[1]) for r in rows} == {(a, n) for a in PAPER_ANGLES
                                                   for n in ("default", "former")}
    for angle, name, n, steps, _solve, vs1, q1, vs05, q05 in rows:
        got = default_runs[float(angle), name]
        where = f"default_run.md, {angle} deg, {name}"
        assert got["n"] == int(n), where
        assert got["steps"] == int(steps), f"{where}: steps {got['steps']} against {steps}"
        assert_percent(got["t>=1"]["Vs"], vs1, f"{where}, Vs t>=1")
        assert_percent(got["t>=1"]["Q"], q1, f"{where}, Q t>=1")
        assert_percent(got["t>=0.5"]["Vs"], vs05, f"{where}, Vs t>=0.5")
        assert_percent(got["t>=0.5"]["Q"], q05, f"{where}, Q t>=0.5")


def test_default_run_worst_error(default_runs):
    """default_run.md's last line: ``worst_error=2.86e-03`` over the angles
    and both observables (t >= 1) of the default."""
    shown = re.search(r"worst_error=(\S+?)\s", text("docs/accuracy/default_run.md")).group(1)
    worst = max(max(default_runs[a, "default"]["t>=1"].values()) for a in PAPER_ANGLES)
    assert_digits(worst, shown, "default_run.md worst_error")


def test_accuracy_table_of_the_default_and_the_former(default_runs):
    """docs/accuracy.md's table (default: unknowns, error Vs, error Q; former:
    error Vs, error Q; t >= 1)."""
    rows = table("docs/accuracy.md", "| angle | default: unknowns |")
    assert [float(r[0]) for r in rows] == PAPER_ANGLES
    for angle, n, vs, q, _solve, former_vs, former_q, _former_solve in rows:
        default, former = default_runs[float(angle), "default"], default_runs[float(angle), "former"]
        assert default["n"] == int(n), angle
        assert_percent(default["t>=1"]["Vs"], vs, f"accuracy.md {angle} deg Vs")
        assert_percent(default["t>=1"]["Q"], q, f"accuracy.md {angle} deg Q")
        assert_percent(former["t>=1"]["Vs"], former_vs, f"accuracy.md {angle} deg former Vs")
        assert_percent(former["t>=1"]["Q"], former_q, f"accuracy.md {angle} deg former Q")


def test_readme_bound_of_the_default_run(default_runs):
    """README: the default run is "within 0.03 % in Vs and 0.29 % in Q" of the
    converged solution at every paper angle (t >= 1)."""
    m = re.search(r"within ([\d.]+) % in Vs and ([\d.]+) % in Q of it at every paper angle",
                  " ".join(text("README.md").split()))
    assert m, "README no longer states the default run's bound"
    for angle in PAPER_ANGLES:
        err = default_runs[angle, "default"]["t>=1"]
        assert round(100 * err["Vs"], 2) <= float(m.group(1)), angle
        assert round(100 * err["Q"], 2) <= float(m.group(2)), angle


def test_accuracy_step_range_of_the_default_run(default_runs):
    """docs/accuracy.md: IDA at rtol 1e-4 "takes 325-430 steps to t = 200 at
    the paper's angles" (the fewest and the most)."""
    m = re.search(r"takes (\d+)-(\d+) steps to t = 200 at the paper's angles",
                  " ".join(text("docs/accuracy.md").split()))
    assert m, "docs/accuracy.md no longer states the default run's steps"
    steps = [default_runs[a, "default"]["steps"] for a in PAPER_ANGLES]
    assert (min(steps), max(steps)) == (int(m.group(1)), int(m.group(2))), steps


def test_accuracy_summary_of_the_default_against_the_former(default_runs):
    """docs/accuracy.md's summary: "errors of 0.29 % at most instead of
    0.7-2.8 % (from t = 1)" over the paper's angles and both observables."""
    m = re.search(r"errors of ([\d.]+) % at most instead of ([\d.]+)-([\d.]+) % \(from t = 1\)",
                  " ".join(text("docs/accuracy.md").split()))
    assert m, "docs/accuracy.md no longer states the default's errors against the former's"
    default = [e for a in PAPER_ANGLES for e in default_runs[a, "default"]["t>=1"].values()]
    former = [e for a in PAPER_ANGLES for e in default_runs[a, "former"]["t>=1"].values()]
    assert round(100 * max(default), 2) <= float(m.group(1))
    for shown, got in ((m.group(2), min(former)), (m.group(3), max(former))):
        digits = len(shown.split(".")[1])
        assert round(100 * got, digits) == float(shown), (shown, 100 * got)


# ------------------------------------- the time section of benchmarks/bench.py
@pytest.fixture(scope="module")
def uniform_grid_runs() -> dict:
    """CVODE and IDA at rtol 1e-6 on the uniform 0.5 d grid at 28 deg (the
    bench's time section), their steps and time errors against CVODE at rtol
    1e-10 on the same grid."""
    base = ChannelParams(28.0)
    params = base.with_(ny=math.ceil(base.width / 2 / 0.5 - 1e-9), nz=math.ceil(base.H / 0.5 - 1e-9))
    times = output_times(200.0)
    ref = mol.solve(GranularChannel(params), times, rtol=1e-10, atol=1e-14, **tuned("cvode"))
    assert ref.success, ref.message
    out = {"cells": f"{params.cells_y}x{params.cells_z}"}
    for label, method in (("(c) CVODE", "cvode"), ("(d) IDA, ODE form", "ida")):
        sol = mol.solve(GranularChannel(params), times, method=method, rtol=1e-6, atol=1e-10,
                        **tuned(method))
        assert sol.success, sol.message
        out[label] = {"steps": sol.stats.n_steps,
                      "Vs": float(np.max(np.abs(sol["Vs"][1:] - ref["Vs"][1:]) / np.abs(ref["Vs"][1:])))}
    return out


def test_performance_time_section_steps_and_errors(uniform_grid_runs):
    """docs/performance.md's table of `bench.py --section time`: the steps and
    the time error in Vs of CVODE and IDA on the 19x70 grid (its first columns)."""
    doc = text("docs/performance.md")
    header = next(line for line in doc.splitlines()
                  if line.startswith("| solver |") and "19x70" in line)
    assert uniform_grid_runs["cells"] == "19x70"
    for label in ("(c) CVODE", "(d) IDA, ODE form"):
        rows = [r for r in table_rows("docs/performance.md", re.escape(label) + r"|\*\*" +
                                      re.escape(label) + r"\*\*")
                if len(r) == len(header.strip("|").split("|"))]
        assert rows, f"docs/performance.md has no row {label}"
        _time, steps, err_vs = rows[0][1:4]
        got = uniform_grid_runs[label]
        assert got["steps"] == int(steps), f"{label}: steps {got['steps']} against {steps}"
        assert_digits(got["Vs"], err_vs, f"{label} error Vs")


def test_performance_last_line_of_the_time_section(uniform_grid_runs):
    """The section's last line as docs/performance.md quotes it:
    ``error_Vs=E`` for CVODE at rtol 1e-6 (four digits)."""
    m = re.search(r"speedup_vs_handwritten=[\d.]+ error_Vs=(\d\.\d+e-\d+)", text("docs/performance.md"))
    assert m, "docs/performance.md no longer quotes the time section's last line"
    assert_digits(uniform_grid_runs["(c) CVODE"]["Vs"], m.group(1), "error_Vs")


# --------------------------------------------------- docs/cli.md's reductions
def test_reductions_table_unknowns():
    """docs/cli.md's table of `benchmarks/bench_scenes.py` on the default
    grid: the unknowns of each reduced build and of its full build."""
    base = ChannelParams(angle_deg=28.0)
    column = ChannelParams(angle_deg=24.0, mu_w=0.0)
    builds = {"1-D column vs 2-D grid": (build_system(column), build_system(column, reduce=False)),
              "half vs full channel": (build_system(base),
                                       build_system(base.with_(full_channel=True))),
              "auto depth": (build_system(base), build_system(base.with_(depth=100.0)))}
    rows = [r for r in table("docs/cli.md", "| scene pair | unknowns | peak traced MB |")
            if r[0].startswith(tuple(builds))]
    assert len(rows) == 3
    for row in rows:
        key = next(k for k in builds if row[0].startswith(k))
        small, full = builds[key]
        assert row[1] == f"{small.n} / {full.n}", row[0]


# --------------------------------------- docs/numerics.md's explicit limits
def test_explicit_stability_limits_on_the_default_grid():
    """docs/numerics.md's table of the explicit methods' limits on the default
    grid at 28 deg: rho, the Euler and RK4 limits and RK4's steps to t = 200
    (two digits each), from the first step of a fixed-step run."""
    rows = table("docs/numerics.md", "| delta = eps | rho |")
    assert [float(r[0].split()[0]) for r in rows] == [1e-1, 1e-3, 1e-5, 1e-7]
    for delta_cell, rho, euler, rk4, steps in rows:
        delta = float(delta_cell.split()[0])
        params = ChannelParams(28.0, delta=delta, eps=delta)
        info = {}
        for method in ("euler", "rk4"):
            sol = mol.solve(GranularChannel(params), [0, 1], method=method, dt=1e-2)
            assert not sol.success and sol.stats.reason == "unstable", method
            info[method] = sol.info
        where = f"numerics.md, delta = {delta:g}"
        assert_digits(info["rk4"]["spectral_radius"], rho, f"{where}, rho")
        assert_digits(info["euler"]["stability_limit_dt"], euler, f"{where}, Euler limit")
        assert_digits(info["rk4"]["stability_limit_dt"], rk4, f"{where}, RK4 limit")
        assert_digits(200.0 / info["rk4"]["stability_limit_dt"], steps, f"{where}, RK4 steps")


# ------------------------------------------------ the paper's claims 2 and 4
@pytest.fixture(scope="module")
def onsets() -> dict:
    """``{angle: (Vs(1), <h>(0.05))}`` of the default scene, IDA at rtol 1e-6
    (the runs of ``granular-flow reproduce``)."""
    out = {}
    for angle in PAPER_ANGLES:
        sol = mol.solve(GranularChannel(ChannelParams(angle)), [0, 0.05, 1], method="ida",
                        rtol=1e-6, atol=1e-10)
        assert sol.success, sol.message
        out[angle] = (float(sol["Vs"][2]), float(sol["h"][1]))
    return out


def test_paper_claims_onset_figures(onsets):
    """docs/reproduce/paper_claims.md, claims 2 and 4: Vs(1) and <h>(0.05)
    at every angle, as listed."""
    doc = text("docs/reproduce/paper_claims.md")
    vs = dict(re.findall(r"^- ([\d.]+) deg: ([\d.]+) sqrt\(g/d\)$", doc, flags=re.M))
    h = dict(re.findall(r"^- ([\d.]+) deg: <h>\(0\.05\) = ([\d.]+) d$", doc, flags=re.M))
    assert [float(a) for a in vs] == PAPER_ANGLES and [float(a) for a in h] == PAPER_ANGLES
    for angle in PAPER_ANGLES:
        assert_digits(onsets[angle][0], vs[f"{angle:g}"], f"paper_claims.md Vs(1) at {angle:g}")
        assert_digits(onsets[angle][1], h[f"{angle:g}"], f"paper_claims.md <h>(0.05) at {angle:g}")


def test_studies_onset_figures(onsets):
    """docs/studies.md's summary of claims 2 and 4 at 26.1 and 32.15 deg."""
    doc = " ".join(text("docs/studies.md").split())
    m = re.search(r"Vs\(1\) is ([\d.]+) at 26\.1 deg and ([\d.]+) at 32\.15 deg", doc)
    n = re.search(r"<h>\(0\.05\) is ([\d.]+) d at 26\.1 deg and ([\d.]+) d at 32\.15 deg", doc)
    assert m and n, "docs/studies.md no longer states the onset figures"
    for (low, high), k in ((m.groups(), 0), (n.groups(), 1)):
        assert_digits(onsets[26.1][k], low, "studies.md at 26.1 deg")
        assert_digits(onsets[32.15][k], high, "studies.md at 32.15 deg")


# ------------------------------------------- README: the stored data's figures
def test_readme_smallest_targets():
    """README: the smallest ``--target-error`` accepted at each paper angle, as
    the error model gives it (two digits)."""
    from problems.granular.app import error_model

    doc = " ".join(text("README.md").split())
    m = re.search(r"the smallest target it accepts is (.*?) \(so", doc)
    assert m, "README no longer lists the smallest targets"
    shown = re.findall(r"([\d.]+e-\d+) at ([\d.]+)", m.group(1))
    assert [float(a) for _, a in shown] == PAPER_ANGLES
    for value, angle in shown:
        assert_digits(error_model.smallest_predicted(float(angle)), value,
                      f"README smallest target at {angle}")


def test_readme_uncertainty_of_the_converged_solution():
    """README and docs/accuracy.md: the converged solution's relative
    uncertainty from t = 1, "0.004-0.074 % in Q and 0.002-0.019 % in Vs"."""
    data = pde.stored()
    sel = np.asarray(data["t"]) >= 1.0
    ranges = {}
    for key in ("Q", "Vs"):
        rel = [100 * np.asarray(e[f"{key}_uncertainty"])[sel] / np.abs(np.asarray(e[key])[sel])
               for e in data["angles"].values()]
        ranges[key] = (min(r.min() for r in rel), max(r.max() for r in rel))
    for doc in ("README.md", "docs/accuracy.md"):
        m = re.search(r"([\d.]+)-([\d.]+) % in Q and ([\d.]+)-([\d.]+) % in Vs from t = 1",
                      " ".join(text(doc).split()))
        assert m, f"{doc} no longer states the converged solution's uncertainty"
        for (low, high), (got_low, got_high) in (((m.group(1), m.group(2)), ranges["Q"]),
                                                 ((m.group(3), m.group(4)), ranges["Vs"])):
            assert_digits(got_low, low, f"{doc} lowest uncertainty")
            assert_digits(got_high, high, f"{doc} highest uncertainty")


# ---------------------------- docs/performance/pde_error_bench.md, the errors
def _pde_error(sol, ref, times) -> dict:
    sel = np.asarray(times) >= 1.0
    return {k: float(np.max(np.abs(np.asarray(sol[k])[sel] / np.asarray(ref.values[k])[sel] - 1)))
            for k in ("Vs", "Q")}


def test_pde_bench_errors_of_the_product_and_the_coarse_baselines():
    """docs/performance/pde_error_bench.md's table: what ``--target-error
    5e-3`` chooses at 28 deg, its unknowns and errors, and the hand-written
    baseline's errors on 0.5 and 0.25 d (the finer ones take a minute)."""
    from benchmarks import handwritten_channel as hc
    from problems.granular.app import error_model

    rows = table("docs/performance/pde_error_bench.md", "| run | grid | unknowns |")
    times = list(pde.TIMES)
    ref = pde.from_table(28.0, times)
    product = next(r for r in rows if r[0].startswith("product:"))
    choice = error_model.choose(28.0, 5e-3)
    shown = re.search(r"default grid x([\d.]+), IDA rtol ([\d.e-]+)\)", product[0])
    assert (float(shown.group(1)), float(shown.group(2))) == (choice.refine, choice.rtol)
    system = GranularChannel(ChannelParams(28.0).refined(choice.refine))
    assert system.n == int(product[2])
    sol = mol.solve(system, times, method="ida", rtol=choice.rtol, atol=choice.atol)
    assert sol.success, sol.message
    err = _pde_error(sol, ref, times)
    assert_percent3(err["Vs"], product[5], "product Vs")
    assert_percent3(err["Q"], product[6], "product Q")
    for h in (0.5, 0.25):
        row = next(r for r in rows if r[0] == f"baseline {h:g} d")
        out = hc.solve(28.0, h, times, rtol=1e-3, atol=1e-8)
        assert f"{out['ny']}x{out['nz']}" == row[1].split()[0]
        err = _pde_error(out, ref, times)
        assert_percent3(err["Vs"], row[5], f"baseline {h:g} d Vs")
        assert_percent3(err["Q"], row[6], f"baseline {h:g} d Q")


def assert_percent3(measured: float, shown: str, what: str) -> None:
    """A relative error against a percentage shown to 0.001 %."""
    assert abs(100 * measured - percent(shown)) <= 0.0005 + 1e-9, (
        f"{what}: the document says {shown}, the code gives {100 * measured:.4f} %")


# ------------------------------------------- docs/performance.md: IDA's linear algebra
def test_performance_ida_linear_solvers_steps_and_answers():
    """docs/performance.md's table of `benchmarks/ida_step_profile.py`: the
    steps and Vs(200), Q(200) of IDA on the default grid with the direct band
    LU, with GMRES on the band LU and with GMRES on the sparse LU in its one
    ordering (its last columns; the times are the machine's)."""
    import mol
    from problems.granular.app.config import RunConfig
    from problems.granular.app.runner import build_system, output_times_of
    from problems.granular.model.params import ChannelParams

    params = ChannelParams(angle_deg=28.0)
    times = output_times_of(RunConfig.of(params))
    for solver in ("band", "band-gmres", "sparse-gmres"):
        rows = table_rows("docs/performance.md", re.escape(solver))
        row = next(r for r in rows if len(r) == 13)
        sol = mol.solve(build_system(params, "ode"), times, method="ida", rtol=1e-4,
                        atol=1e-8, linear_solver=solver)
        assert sol.stats.n_steps == int(row[1]), solver
        assert f"{sol['Vs'][-1]:.6f}" == row[11] and f"{sol['Q'][-1]:.5f}" == row[12], solver


# ------------------------------------ docs/performance.md: per step, against the floor
def test_step_floor_finds_the_models_work_inside_the_callbacks_it_times():
    """`benchmarks/step_floor.py`'s split of a step: the callbacks it wraps
    hold all of the model's and the LU's work (so their Python part is not
    negative), the library's own part is positive, and so is the driver's,
    for IDA's direct band and CVODE's preconditioned GMRES (whose callbacks
    are the preconditioner's and the products')."""
    import numpy as np

    from benchmarks import step_floor

    times = np.linspace(0.0, 20.0, 21)
    for method in ("ida", "cvode"):
        got = step_floor._measure(step_floor.floor_system(), times, method)
        assert got["python"] >= 0 and got["library"] > 0 and got["driver"] > 0, (method, got)
        if method == "cvode":
            assert got["setup"] > 0 and got["solve"] > 0


def test_performance_step_floor_counts():
    """docs/performance.md "Per step, against the floor": the steps, right-hand
    sides and Jacobians per step of IDA and CVODE on the default grid and on
    the floor problem, as `benchmarks/step_floor.py` solves them (the times
    are the machine's)."""
    from benchmarks import step_floor
    from problems.granular.app.config import RunConfig
    from problems.granular.app.runner import build_system, output_times_of
    from problems.granular.model.params import ChannelParams

    params = ChannelParams(angle_deg=28.0)
    times = output_times_of(RunConfig.of(params))
    rows = table("docs/performance.md", "| method | problem | rtol, atol | steps |")
    assert {(r[0], r[1]) for r in rows} == {(m, p) for m in ("ida", "cvode")
                                            for p in ("channel", "floor")}
    for method, problem, _, steps, rhs_per_step, jac_per_step, *_ in rows:
        system = build_system(params, "ode") if problem == "channel" else step_floor.floor_system()
        got = step_floor._measure(system, times, method)
        assert got["steps"] == int(steps), (method, problem)
        assert f"{got['n_rhs'] / got['steps']:.2f}" == rhs_per_step, (method, problem)
        assert f"{got['n_jac'] / got['steps']:.3f}" == jac_per_step, (method, problem)


# ------------------------------------ docs/numerics.md's CVODE through the onset
def test_cvode_onset_table_rows_near_the_threshold():
    """docs/numerics.md "CVODE through the onset": the steps of CVODE and IDA
    at the two ends of the paper's range at rtol 1e-3 on the default grid
    (the first table headed so), as `benchmarks/cvode_onset.py` solves them."""
    from benchmarks import cvode_onset

    rows = table("docs/numerics.md", "| angle (deg) | rtol | CVODE steps | IDA steps |")
    by = {(float(r[0]), r[1]): r for r in rows}
    for angle in (26.1, 32.15):
        _, _, cvode, ida, ratio = by[angle, "1e-3"]
        got = [cvode_onset.run(angle, 1e-3, m, 1.0, 200.0) for m in ("cvode", "ida")]
        assert all(ok for _, ok, _ in got), angle
        assert got[0][0] == int(cvode.replace(",", "")), (angle, got[0][0], cvode)
        assert got[1][0] == int(ida.split()[0].replace(",", "")), (angle, got[1][0], ida)
        assert round(got[0][0] / got[1][0], 2) == float(ratio)


# ------------------------------ docs/ensembles.md: the executors side by side
def test_executor_tables_are_the_ones_the_benchmark_prints():
    """docs/ensembles.md "Throughput and overhead": its three tables have the
    header rows `benchmarks/executors.py` prints, the measured one its
    executors in its order, the run_all one its widths, the projection its
    executors; and the projection's figures follow from the measured ones by
    the benchmark's own :func:`project` (the times are the machine's)."""
    from benchmarks import executors as ex

    def header(columns) -> str:
        return ex.markdown(columns, [])[0]

    measured = table("docs/ensembles.md", header(ex.COLUMNS))
    assert [r[0] for r in measured] == list(ex.EXECUTORS)
    assert all(len(r) == len(ex.COLUMNS) for r in measured)
    widths = table("docs/ensembles.md", header(ex.RUN_ALL_COLUMNS))
    assert [int(r[0]) for r in widths] == list(ex.WIDTHS)
    projected = table("docs/ensembles.md", header(ex.PROJECTION_COLUMNS))
    figures = {name: {"workers": 2, "runs": 1, "wall_s": 1.0, "runs_per_s": 1.0,
                      "solve_s": 0.5, "overhead_s": 0.1, "no_op_per_s": 1e3, "no_op_s": 1e-3}
               for name in ex.EXECUTORS}
    printed = ex.projection_rows(figures, 1e-3)
    assert [r[0] for r in projected] == [r[0] for r in printed]
    assert [r[2] for r in projected] == [r[2] for r in printed]
    assert all(len(r) == len(ex.PROJECTION_COLUMNS) for r in projected)
    client = float(next(r for r in widths if r[0] == "1024")[1]) * 1e-6
    by_name = {r[0]: r for r in measured}
    for row, name in zip(projected, ("local:2", "dask", "mpi")):
        m = by_name[name]
        solve, overhead, task = float(m[5]), float(m[6]), float(row[1]) * 1e-3
        for shown, got in ((row[3], ex.project(64, solve, overhead, task)),
                           (row[4], ex.project(1024, solve, overhead, task)),
                           (row[5], ex.project(1024, solve, overhead, task, client))):
            assert float(shown) == pytest.approx(got, rel=5e-3), (name, shown, got)


def test_executor_projection_arithmetic():
    """benchmarks/executors.py's projection: the workers' rate, capped by
    the per-task cost of the process that hands the tasks out and, when
    given, by run_all's own cost per run."""
    from benchmarks.executors import project

    assert project(2, 0.2, 0.05, 0.5e-3) == pytest.approx(8.0)            # the workers
    assert project(64, 0.5, 0.5, 1e-3) == pytest.approx(64.0)
    assert project(1024, 0.5, 0.5, 1e-3) == pytest.approx(1000.0)         # the scheduler
    assert project(1024, 0.9, 0.1, 1e-3, client_s=1.25e-3) == pytest.approx(800.0)
    assert project(1024, 2.0, 0.0, 1e-3, client_s=1.25e-3) == pytest.approx(512.0)
