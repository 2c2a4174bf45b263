"""The channel as an index-1 DAE (wall-face velocities algebraic): its
Jacobian, its consistency, IDA and PETSc on it, and agreement with the ODE
form integrated by CVODE."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import GranularChannel, GranularChannelDAE
from problems.granular.model.channel_dae import CONSTRAINTS

from tests.conftest import AGREE_TIMES, coarse, flowing_state, max_rel_error

TIMES = AGREE_TIMES



def test_rest_is_consistent_and_the_mask_marks_the_wall_faces():
    dae = GranularChannelDAE(coarse(28.0))
    y0 = dae.initial_state()
    assert np.all(dae.rhs(0.0, y0)[dae.algebraic_mask] == 0)
    assert dae.algebraic_mask.sum() == dae.n_wall == dae.grid.nz
    assert not dae.algebraic_mask[: dae.n_cells].any()


def test_dae_equations_are_the_ode_on_the_constraint_manifold():
    p = coarse(28.0)
    ode, dae = GranularChannel(p), GranularChannelDAE(p)
    V = flowing_state(p)
    y = dae.consistent_state(V)
    assert np.abs(dae.constraint_residual(y)).max() < 1e-12
    f_ode, f_dae = ode.rhs(0.0, V), dae.rhs(0.0, y)
    assert np.abs(f_dae[: dae.n_cells] - f_ode).max() <= 1e-12 * np.abs(f_ode).max()
    obs_ode, obs_dae = ode.observables(0.0, V), dae.observables(0.0, y)
    for key in ("Vs", "Q", "h"):
        assert obs_dae[key] == pytest.approx(obs_ode[key], rel=1e-12)


@pytest.mark.parametrize("constraint", CONSTRAINTS)
@pytest.mark.parametrize("consistent", [True, False])
def test_dae_jacobian_matches_coloured_finite_differences(consistent, constraint):
    """Exact Jacobian against central differences (steps from mol's default
    error weights: measured 8e-11 to 2.4e-10 of the largest entry), with a
    larger regularisation so that the differences resolve the sign function."""
    p = coarse(28.0, delta=1e-3, eps=1e-3)
    dae = GranularChannelDAE(p, constraint=constraint)
    y = dae.consistent_state(flowing_state(p))
    if not consistent:
        y[dae.n_cells:] *= 0.7
    exact = dae.jacobian(0.0, y)
    fd = mol.fd_jacobian(lambda v: dae.rhs(0.0, v), y, dae.pattern)
    assert np.abs(exact - fd).max() <= 1e-8 * np.abs(exact).max()
    # the wall rows really couple the cells and w (not an empty block)
    jac = dae.pattern.to_csc(exact).tocsr()
    wall_rows = jac[dae.n_cells:]
    assert wall_rows[:, : dae.n_cells].nnz > 0 and wall_rows[:, dae.n_cells:].nnz == dae.n_wall





def _closure_error(dae, sol, rtol, atol):
    """Largest deviation of the integrated w from the exact closure w(V) at
    the outputs, in units of the local error tolerance."""
    worst = 0.0
    for y in sol.fields[1:]:
        V, w = dae.split(y)
        exact = dae.ode.wall_velocity(V)
        worst = max(worst, float(np.max(np.abs(w - exact) / (rtol * np.abs(exact) + atol))))
    return worst


DAE_SOLVERS = [("ida", {}), ("petsc", {}), ("petsc", {"petsc": "-ts_type rosw"})]


@pytest.mark.parametrize("angle", [26.1, 31.2])
@pytest.mark.parametrize("method,options", DAE_SOLVERS, ids=["ida", "petsc-bdf", "petsc-rosw"])
def test_dae_solvers_agree_with_cvode_and_hold_the_constraints(references, angle, method,
                                                                options):
    rtol, atol = 1e-6, 1e-10
    dae = GranularChannelDAE(coarse(angle))
    sol = mol.solve(dae, TIMES, method=method, rtol=rtol, atol=atol, keep_fields=True, **options)
    assert sol.success, sol.message
    for key in ("Vs", "Q"):
        assert max_rel_error(sol, references[angle], key) < 100 * rtol, key
    # the algebraic unknowns sit on the constraint at every output, to the
    # tolerance (measured: up to 1.6 for IDA, 20 for PETSc's BDF)
    assert _closure_error(dae, sol, rtol, atol) < 50


#: rtol / 1e-6 of the sweep below: in the balance form IDA fails at 1.0 and
#: 1.1 at 26.1 deg and at 0.9, 1.0 and 1.2 at 31.2 deg.
SWEEP = (0.8, 0.9, 1.0, 1.1, 1.2)


@pytest.mark.parametrize("angle", [26.1, 31.2])
def test_ida_goes_through_the_dae_at_every_tolerance_of_a_sweep(references, angle):
    """Whether a step lands on the yield front of a wall face, where the
    balance is steep, depends on the step sequence, hence on rtol and the
    rounding: the solved constraint has to go through at every rtol near
    the default, not at one."""
    dae = GranularChannelDAE(coarse(angle))
    for factor in SWEEP:
        rtol, atol = 1e-6 * factor, 1e-10
        sol = mol.solve(dae, TIMES, method="ida", rtol=rtol, atol=atol, keep_fields=True)
        assert sol.success, (rtol, sol.message)
        for key in ("Vs", "Q"):
            assert max_rel_error(sol, references[angle], key) < 100 * rtol, (rtol, key)
        assert _closure_error(dae, sol, rtol, atol) < 50, rtol


def test_ida_on_the_ode_form_matches_cvode(references):
    sol = mol.solve(GranularChannel(coarse(26.1)), TIMES, method="ida", rtol=1e-6, atol=1e-10)
    assert sol.success, sol.message
    assert sol.info["calc_ic"] is False
    assert max_rel_error(sol, references[26.1], "Vs") < 1e-4


def test_restart_from_a_state_at_another_angle_goes_through_calc_ic():
    """Start at 31.2 deg from the DAE state reached at 26.1 deg: its wall-face
    velocities balance the friction of the old angle, not of the new one
    (the pressure and the flow differ), so IDA corrects them (and y') before
    the first step; the run then matches CVODE started from the same cells."""
    p = coarse(31.2)
    old = coarse(26.1, depth=p.H)                        # same box, another angle
    V0 = flowing_state(old, t=5.0)
    stale = GranularChannelDAE(old).consistent_state(V0)
    dae = GranularChannelDAE(p)
    assert np.abs(dae.constraint_residual(stale)).max() > 1e-3
    times = [0, 0.5, 1, 2, 5]
    sol = mol.solve(dae, times, method="ida", rtol=1e-7, atol=1e-11, u0=stale, keep_fields=True)
    assert sol.success, sol.message
    assert sol.info["calc_ic"] is True and sol.info["max_algebraic_change"] > 0
    y0 = sol.fields[0]
    np.testing.assert_array_equal(y0[: dae.n_cells], V0)       # differential part kept
    w_exact = dae.ode.wall_velocity(V0)
    assert np.max(np.abs(dae.split(y0)[1] - w_exact)) <= 1e-6 * np.abs(w_exact).max()
    ref = mol.solve(GranularChannel(p), times, rtol=1e-10, atol=1e-14, u0=V0)
    assert sol["Vs"][0] == pytest.approx(ref["Vs"][0], rel=1e-6)
    assert max_rel_error(sol, ref, "Vs") < 1e-4 and max_rel_error(sol, ref, "Q") < 1e-4


def test_rest_needs_no_initial_condition_calculation():
    dae = GranularChannelDAE(coarse(28.0))
    sol = mol.solve(dae, [0, 0.5], method="ida")
    assert sol.success and sol.info["calc_ic"] is False
    assert sol.info["initial_algebraic_residual"] == 0


def test_initial_condition_from_zero_wall_velocities():
    """From w = 0 beside a flowing field the balances are off by 7 mu_w P.  In
    the solved form ``w - W(V)`` IDACalcIC's Newton gets there at once; in
    the balance form the residual sits on the eps-wide switch of the Coulomb
    sign and its few Newton iterations do not: that run says so and stops at
    t0 (consistent_state() is the way to such a start)."""
    p = coarse(31.2)
    V0 = flowing_state(p, t=5.0)
    dae = GranularChannelDAE(p)
    u0 = np.concatenate([V0, np.zeros(dae.n_wall)])
    sol = mol.solve(dae, [0, 1], method="ida", u0=u0, keep_fields=True)
    assert sol.success and sol.info["calc_ic"] is True
    w_exact = dae.ode.wall_velocity(V0)
    assert np.max(np.abs(dae.split(sol.fields[0])[1] - w_exact)) <= 1e-6 * np.abs(w_exact).max()
    balance = GranularChannelDAE(p, constraint="balance")
    sol = mol.solve(balance, [0, 1], method="ida", u0=u0)
    assert not sol.success and "consistent initial values not found" in sol.message
    assert sol.t_fail == 0 and sol.t.size == 1
    fixed = mol.solve(balance, [0, 1], method="ida", u0=balance.consistent_state(V0))
    assert fixed.success


def test_forms_are_one_discretisation_under_refinement():
    """On each grid the DAE (IDA) and ODE (CVODE) forms agree to the time
    tolerance, far below the change between grids: the two forms converge to
    the same Vs(t) and Q(t)."""
    rtol = 1e-7
    times = [0, 1, 2, 5]
    results = []
    for ny, nz in ((5, 18), (10, 35)):
        p = coarse(28.0, ny=ny, nz=nz)
        ode = mol.solve(GranularChannel(p), times, rtol=rtol, atol=1e-11)
        dae = mol.solve(GranularChannelDAE(p), times, method="ida", rtol=rtol, atol=1e-11)
        assert ode.success and dae.success
        for key in ("Vs", "Q"):
            assert max_rel_error(dae, ode, key) < 100 * rtol, key
        results.append(ode)
    grid_change = max_rel_error(results[0], results[1], "Vs")
    assert grid_change > 1e-3


def test_cli_ida_writes_a_dae_run_when_asked_and_the_ode_form_by_default(tmp_path):
    import json

    from problems.granular.cli import main

    # at the default tolerances (rtol 1e-4), where IDA fails on the balance
    # form of this grid at t = 2 (docs/numerics.md "DAE form")
    args = ["run", "--angle", "28", "--grid", "4x20", "--t-end", "3", "--quiet", "--no-plots",
            "--backend", "ida"]
    assert main(args + ["--out", str(tmp_path / "d"), "--form", "dae"]) == 0
    record = json.loads((tmp_path / "d" / "run.json").read_text())
    assert record["success"] and record["form"] == "dae"
    assert record["system"]["constraint"] == "closure"
    assert record["system"]["n_algebraic"] == 20
    assert main(args + ["--out", str(tmp_path / "o")]) == 0
    record = json.loads((tmp_path / "o" / "run.json").read_text())
    assert record["success"] and record["form"] == "ode"
