"""PETSc TS backend: the matrix it assembles, its options, its failures, and
agreement with CVODE.  petsc4py is imported unconditionally: where it is
missing these tests fail (CI installs it), they never skip."""
from __future__ import annotations

import numpy as np
import petsc4py  # noqa: F401  (a missing petsc4py is a failure, not a skip)
import pytest
import scipy.sparse as sp

import mol
from mol.backends import petsc_ts
from problems.granular import GranularChannel

from tests.conftest import AGREE_TIMES, coarse, flowing_state, max_rel_error

TIMES = AGREE_TIMES



def _to_scipy(mat) -> sp.csr_matrix:
    indptr, indices, data = mat.getValuesCSR()
    return sp.csr_matrix((data, indices, indptr), shape=mat.getSize())


@pytest.fixture(scope="module")
def channel():
    return GranularChannel(coarse(28.0))


def _ts_for(system, petsc="", form="implicit"):
    PETSc = petsc_ts._petsc()
    pairs = petsc_ts.parse_options(petsc)
    with petsc_ts.OptionScope(PETSc, pairs) as scope:
        ts, u, cb, J, form = petsc_ts.build_ts(PETSc, system, pairs, form, 1e-6, 1e-10, 0.0, scope)
    return PETSc, ts, u, J


def test_implicit_jacobian_petsc_receives_is_shift_minus_analytic(channel):
    u = flowing_state(channel.params, rtol=1e-8, atol=1e-12)
    PETSc, ts, x, J = _ts_for(channel)
    x.setArray(u)
    xdot = x.duplicate()
    xdot.set(0.0)
    shift = 37.5
    ts.computeIJacobian(1.0, x, xdot, shift, J, J)
    got = _to_scipy(J)
    analytic = channel.pattern.to_csc(channel.jacobian(1.0, u))
    want = shift * sp.identity(channel.n) - analytic
    assert abs(got - want).max() <= 1e-14 * abs(want).max()
    # every slot of the stencil pattern is stored, nothing else
    assert got.nnz == channel.pattern.nnz
    assert J.getInfo()["mallocs"] == 0


def test_rhs_jacobian_petsc_receives_equals_analytic(channel):
    u = flowing_state(channel.params, rtol=1e-8, atol=1e-12)
    PETSc, ts, x, J = _ts_for(channel, form="rhs")
    x.setArray(u)
    ts.computeRHSJacobian(1.0, x, J, J)
    got = _to_scipy(J)
    analytic = channel.pattern.to_csc(channel.jacobian(1.0, u))
    assert abs(got - analytic).max() <= 1e-14 * abs(analytic).max()


def test_dmda_layout_matches_grid(channel):
    PETSc, ts, x, J = _ts_for(channel)
    dm = ts.getDM()
    assert dm.getSizes() == (channel.grid.ny, channel.grid.nz)
    assert dm.getStencilWidth() == 1
    assert x.getSize() == channel.n


#: PETSc (BDF) and IDA at the same rtol on the channel at 31.2 deg (coarse
#: grid, to t = 30): measured apart by at most 0.19 rtol (rtol 1e-4) and 0.47
#: rtol (1e-6) in Vs, Q and h; the bounds, in units of rtol, are about twice
#: these (PETSc's tolerances are mapped so that rtol means IDA's, and a TS given
#: 30 x the mapped tolerance is 0.73 and 1.74 rtol away: it fails).
PETSC_IDA_AGREEMENT = {1e-4: 0.5, 1e-6: 1.0}


@pytest.mark.parametrize("rtol", [1e-4, 1e-6])
def test_petsc_agrees_with_ida_at_the_same_tolerance_and_its_counters_are_physical(rtol):
    runs = {m: mol.solve(GranularChannel(coarse(31.2)), TIMES, method=m, rtol=rtol,
                         atol=rtol * 1e-4) for m in ("petsc", "ida")}
    for sol in runs.values():
        assert sol.success, sol.message
    petsc, ida = runs["petsc"], runs["ida"]
    for key in ("Vs", "Q", "h"):
        err = max_rel_error(petsc, ida, key)
        assert err <= PETSC_IDA_AGREEMENT[rtol] * rtol, (key, err / rtol)

    st = petsc.stats
    assert st.reason == "CONVERGED_TIME" and petsc.info["mallocs"] == 0
    assert st.n_steps > 0 and st.n_nonlin_fails == 0
    assert 0 <= st.n_err_test_fails < st.n_steps
    assert st.n_nonlin_iters >= st.n_steps             # at least one Newton iteration a step
    assert st.n_lin_iters == st.n_nonlin_iters         # LU: one linear solve per iteration
    assert st.n_rhs >= st.n_nonlin_iters               # one residual per iteration at least
    assert 0 < st.n_jac <= st.n_nonlin_iters
    assert petsc.t[-1] == TIMES[-1]

    # the flow: from rest, accelerating at 31.2 deg, a layer thinner than the pile
    H = coarse(31.2).H
    vs, q, h = petsc["Vs"], petsc["Q"], petsc["h"]
    assert vs[0] == q[0] == h[0] == 0
    assert np.all(np.diff(vs) > 0) and np.all(np.diff(q) > 0)
    np.testing.assert_allclose(h[1:], q[1:] / vs[1:], rtol=1e-12)
    assert np.all((h[1:] > 0) & (h[1:] < H))
    wall = petsc["V_wall"]
    assert np.all(wall[1:, 0] > wall[1:, -1])          # faster at the surface than at the bottom





TS_METHODS = {
    "bdf": "-ts_type bdf",
    "bdf3": "-ts_type bdf -ts_bdf_order 3",
    "arkimex": "-ts_type arkimex -ts_arkimex_fully_implicit",
    "rosw": "-ts_type rosw",
}


@pytest.mark.parametrize("angle", [26.1, 31.2])
@pytest.mark.parametrize("name", list(TS_METHODS))
def test_ts_method_matches_tight_cvode_reference(references, angle, name):
    rtol = 1e-6
    sol = mol.solve(GranularChannel(coarse(angle)), TIMES, method="petsc", rtol=rtol,
                    atol=1e-10, petsc=TS_METHODS[name])
    assert sol.success, sol.message
    assert sol.stats.n_steps > 0 and sol.stats.n_jac > 0
    assert sol.info["mallocs"] == 0
    for key in ("Vs", "Q"):
        # the global error of a tolerance-controlled run: a modest multiple of rtol
        assert max_rel_error(sol, references[angle], key) < 100 * rtol, key


@pytest.mark.parametrize("linear", ["-ksp_type gmres -pc_type ilu", "-ksp_type gmres -pc_type gamg",
                                    "-pc_type lu -pc_factor_mat_ordering_type rcm"])
def test_linear_solver_chosen_by_options(references, linear):
    sol = mol.solve(GranularChannel(coarse(31.2)), TIMES, method="petsc", rtol=1e-6,
                    atol=1e-10, petsc=linear)
    assert sol.success, sol.message
    if "gmres" in linear:
        assert sol.stats.n_lin_iters > sol.stats.n_nonlin_iters   # Krylov, not one LU solve
    else:
        assert sol.stats.n_lin_iters == sol.stats.n_nonlin_iters
    for key in ("Vs", "Q"):
        assert max_rel_error(sol, references[31.2], key) < 1e-4, key


def test_error_falls_with_tolerance(references):
    """Tolerance proportionality: tightening rtol by 100 cuts the global
    error of PETSc BDF by at least 10."""
    errs = []
    for rtol in (1e-4, 1e-6):
        sol = mol.solve(GranularChannel(coarse(26.1)), TIMES, method="petsc", rtol=rtol,
                        atol=rtol * 1e-4)
        assert sol.success, sol.message
        errs.append(max_rel_error(sol, references[26.1], "Vs"))
    assert errs[1] < errs[0] / 10, errs


def test_fd_colouring_agrees_with_analytic_jacobian():
    """-snes_fd_color: PETSc colours the DMDA stencil and differences the
    residual itself; the analytic Jacobian is never called, and the run
    takes the same steps to the same answer.  (At delta = 1e-5: at the
    default 1e-7 the FD Jacobian of the regularised yield is too poor for
    Newton to converge in reasonable time.)"""
    times = [0, 0.5, 1, 2, 5]
    ch = GranularChannel(coarse(26.1, delta=1e-5, eps=1e-5))
    analytic = mol.solve(ch, times, method="petsc", rtol=1e-6, atol=1e-10)
    fd = mol.solve(ch, times, method="petsc", rtol=1e-6, atol=1e-10, petsc="-snes_fd_color")
    assert analytic.success and fd.success, (analytic.message, fd.message)
    assert fd.stats.n_jac == 0 and analytic.stats.n_jac > 0
    assert fd.stats.n_steps == analytic.stats.n_steps
    for key in ("Vs", "Q"):
        assert max_rel_error(fd, analytic, key) < 1e-9, key


def test_array_atol_and_rhs_form(references):
    ch = GranularChannel(coarse(26.1))
    sol = mol.solve(ch, TIMES, method="petsc", rtol=1e-6, atol=np.full(ch.n, 1e-10),
                    form="rhs", petsc="-ts_type bdf")
    assert sol.success, sol.message
    assert sol.info["form"] == "rhs"
    assert max_rel_error(sol, references[26.1], "Q") < 1e-4


def test_explicit_rk_runs_a_mildly_stiff_case():
    """An explicit TS type gets the RHS form; with a large regularisation the
    problem is mild enough for RK to finish."""
    ch = GranularChannel(coarse(28.0, delta=1e-2, eps=1e-2))
    ref = mol.solve(ch, [0, 0.5, 1.0], rtol=1e-10, atol=1e-14)
    sol = mol.solve(ch, [0, 0.5, 1.0], method="petsc", rtol=1e-6, atol=1e-10,
                    petsc="-ts_type rk -ts_rk_type 5dp")
    assert sol.success, sol.message
    assert sol.info["form"] == "rhs" and sol.stats.n_jac == 0
    assert max_rel_error(sol, ref, "Vs") < 1e-4


# ------------------------------------------------------------------ options
def test_unknown_ts_type_is_a_clear_error(channel):
    with pytest.raises(mol.UnknownOptionError, match=r"-ts_type nosuch.*not a TS type.*bdf"):
        mol.solve(channel, [0, 1], method="petsc", petsc="-ts_type nosuch")


def test_misspelt_option_is_named(channel):
    with pytest.raises(mol.UnknownOptionError, match=r"-ts_bdf_ordr"):
        mol.solve(channel, [0, 1], method="petsc", petsc="-ts_bdf_ordr 3")


def test_malformed_options_string(channel):
    with pytest.raises(mol.UnknownOptionError, match="no option name"):
        mol.solve(channel, [0, 1], method="petsc", petsc="bdf")


def test_options_do_not_leak_between_solves(channel):
    a = mol.solve(channel, [0, 1], method="petsc", petsc="-ts_type rosw")
    b = mol.solve(channel, [0, 1], method="petsc")
    assert a.info["ts_type"] == "rosw" and b.info["ts_type"] == "bdf"


def test_parse_options_handles_negative_values_and_flags():
    assert petsc_ts.parse_options("-ts_type theta -ts_theta_theta 0.5 -snes_fd_color "
                                  "-ts_adapt_dt_min -1e-3") == [
        ("ts_type", "theta"), ("ts_theta_theta", "0.5"), ("snes_fd_color", None),
        ("ts_adapt_dt_min", "-1e-3")]


# ------------------------------------------------------------------ failures
def test_diverged_nonlinear_solve_is_a_failure_not_a_traceback(channel):
    """One Newton iteration to 1e-30 cannot converge; with one allowed
    nonlinear failure TS gives up, and the run says where."""
    sol = mol.solve(channel, [0, 1], method="petsc",
                    petsc="-snes_max_it 1 -snes_rtol 1e-30 -snes_atol 1e-300 -snes_stol 0 "
                          "-ts_max_snes_failures 1")
    assert not sol.success
    assert sol.status < 0
    assert "DIVERGED_NONLINEAR_SOLVE" in sol.message and "t = " in sol.message
    assert sol.t_fail is not None and sol.t_fail < 1


def test_max_steps_is_a_failure_with_the_time_reached(channel):
    sol = mol.solve(channel, TIMES, method="petsc", max_steps=5)
    assert not sol.success
    assert sol.stats.n_steps == 5
    assert sol.t_fail is not None and sol.t_fail < TIMES[-1]


def test_log_view_reports_python_callbacks(channel, capfd):
    sol = mol.solve(channel, [0, 1], method="petsc", petsc="-log_view")
    assert sol.success
    out = capfd.readouterr().out
    assert "mol: Python RHS" in out and "mol: Python Jacobian" in out and "TSStep" in out


# ---------------------------------------------------------------------- CLI
def test_cli_runs_petsc_and_records_its_statistics(tmp_path):
    import json

    from problems.granular.cli import main

    out = tmp_path / "p"
    assert main(["run", "--angle", "28", "--out", str(out), "--grid", "4x20", "--t-end", "3",
                 "--quiet", "--no-plots", "--backend", "petsc",
                 "--petsc", "-ts_type rosw"]) == 0
    record = json.loads((out / "run.json").read_text())
    assert record["success"] and record["backend"] == "petsc"
    assert record["backend_options"]["petsc"] == "-ts_type rosw"
    assert record["backend_info"]["ts_type"] == "rosw"
    stats = record["stats"]
    assert stats["n_steps"] > 0 and stats["n_nonlin_iters"] >= stats["n_steps"]
    assert stats["n_lin_iters"] > 0 and stats["reason"] == "CONVERGED_TIME"
    assert stats["n_err_test_fails"] is not None and stats["n_jac"] > 0


@pytest.mark.parametrize("args,expected", [
    (["--backend", "petsc", "--petsc", "-ts_type nosuch"], "-ts_type nosuch"),
    (["--backend", "petsc", "--petsc", "-ts_bdf_ordr 3"], "-ts_bdf_ordr"),
    (["--backend", "petsc", "--petsc", "-ts_type beuler"], "-ts_time_step"),
    (["--backend", "petsc", "--petsc", "-log_view -ts_type bdf -pc_type nosuchpc"], "nosuchpc"),
    (["--backend", "cvode", "--petsc", "-ts_type bdf"], "--backend petsc"),
])
def test_cli_bad_petsc_options_exit_2_and_write_nothing(args, expected, tmp_path, monkeypatch,
                                                        capsys):
    import os

    from problems.granular.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--quiet"] + args)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--petsc" in err and expected in err
    assert "Traceback" not in err and "() at " not in err
    assert os.listdir(tmp_path) == []


def test_missing_petsc4py_is_a_clear_error_on_the_command_line(tmp_path, monkeypatch, capsys):
    """Where only the run command was installed (no petsc extra)."""
    import os
    import sys

    from problems.granular.cli import main

    monkeypatch.setitem(sys.modules, "petsc4py", None)     # import petsc4py -> ImportError
    with pytest.raises(mol.BackendUnavailableError, match="setup-venv petsc"):
        mol.solve(GranularChannel(coarse(28.0)), [0, 1], method="petsc")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as info:
        main(["run", "--angle", "28", "--backend", "petsc", "--quiet"])
    assert info.value.code == 2
    assert "petsc4py is not installed" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []
