"""PETSc TS through the onset from rest: BDF, Rosenbrock-W and ARKIMEX
agree with IDA to a tolerance proportional to rtol, with an error per unit
rtol within a factor 3 of IDA's (the tolerance map of
:mod:`mol.backends.petsc_tolerances`), and report every library counter.
petsc4py is imported unconditionally: where it is missing these tests fail."""
from __future__ import annotations

import numpy as np
import petsc4py  # noqa: F401  (a missing petsc4py is a failure, not a skip)
import pytest

import mol
from mol.backends import petsc_tolerances
from problems.granular import ChannelParams, GranularChannel

from tests.conftest import coarse, max_rel_error

#: Output times through the onset (sqrt(d/g)): from rest to the flow at t = 20.
ONSET_TIMES = [0, 1, 2, 5, 10, 20]
#: BDF of order 4: the channel's PETSc method (problems.granular.app.solver_tuning).
BDF4 = "-ts_type bdf -ts_bdf_order 4"
METHODS = {"bdf": BDF4, "rosw": "-ts_type rosw", "arkimex": "-ts_type arkimex"}


def _err(sol, ref) -> float:
    return max(max_rel_error(sol, ref, key) for key in ("Vs", "Q"))


@pytest.fixture(scope="module")
def small():
    """The coarse channel at 28 deg and its IDA answers: a tight reference and
    IDA itself at the tolerances of the tests (atol = 1e-5 rtol)."""
    ch = GranularChannel(coarse(28.0))
    ref = mol.solve(ch, ONSET_TIMES, method="ida", rtol=1e-9, atol=1e-13)
    assert ref.success, ref.message
    ida = {}
    for rtol in (1e-4, 1e-6):
        sol = mol.solve(ch, ONSET_TIMES, method="ida", rtol=rtol, atol=1e-5 * rtol)
        assert sol.success, sol.message
        ida[rtol] = _err(sol, ref)
    return ch, ref, ida


@pytest.mark.parametrize("name", list(METHODS))
def test_error_per_unit_rtol_is_idas_within_a_factor_3(small, name):
    ch, ref, ida = small
    for rtol in (1e-4, 1e-6):
        sol = mol.solve(ch, ONSET_TIMES, method="petsc", rtol=rtol, atol=1e-5 * rtol,
                        petsc=METHODS[name])
        assert sol.success, sol.message
        err = _err(sol, ref)
        # within a factor 3 above IDA's error; and not bought by a tolerance
        # far tighter than IDA's (more than 10 times more accurate)
        assert err <= 3 * ida[rtol], (rtol, err / rtol, ida[rtol] / rtol)
        assert err >= ida[rtol] / 10, (rtol, err / rtol, ida[rtol] / rtol)


def test_without_the_map_bdf_is_not_tolerance_proportional(small):
    """What the map corrects: BDF 4 as PETSc controls it, at rtol 1e-6, has
    more than 3 times IDA's error."""
    ch, ref, ida = small
    sol = mol.solve(ch, ONSET_TIMES, method="petsc", rtol=1e-6, atol=1e-11,
                    tolerance_map="none", petsc=BDF4)
    assert sol.success, sol.message
    assert sol.info["tolerance_scale"] == 1.0
    assert _err(sol, ref) > 3 * ida[1e-6]


def test_tolerance_scale_follows_the_map():
    pairs = [("ts_type", "bdf"), ("ts_bdf_order", "4")]
    c, e = petsc_tolerances.TOLERANCE_MAP["bdf4"]
    assert petsc_tolerances.scale(pairs, 1e-5) == pytest.approx(c * 1e-2 ** e)
    assert petsc_tolerances.scale(pairs + [("ts_bdf_order", "3")], 1e-5) == 1.0
    assert petsc_tolerances.scale([("ts_type", "rosw"), ("ts_rosw_type", "2p")], 1e-5) == 1.0
    assert petsc_tolerances.scale(pairs, 1e-5, "none") == 1.0
    # a tolerance is loosened only up to rtol 1e-3 (Rosenbrock-W's)
    rosw = [("ts_type", "rosw")]
    assert petsc_tolerances.scale(rosw, 1e-3) == 1.0
    assert 1e-4 * petsc_tolerances.scale(rosw, 1e-4) <= 1e-3
    assert petsc_tolerances.scale(rosw, 1e-2) == 1.0
    with pytest.raises(ValueError, match="tolerance_map"):
        petsc_tolerances.scale(pairs, 1e-5, "cvode")


def test_bad_tolerance_map_is_refused_naming_the_option():
    with pytest.raises(mol.UnknownOptionError, match="tolerance_map"):
        mol.solve(GranularChannel(coarse(28.0)), [0, 1], method="petsc", tolerance_map="x")


def test_counters_are_all_reported(small):
    """Every library counter is a number: steps, rejections, nonlinear
    failures and iterations, linear iterations and linear set-ups (one LU
    factorisation per Jacobian under PETSc's Newton)."""
    ch, _, _ = small
    sol = mol.solve(ch, [0, 1, 2], method="petsc", rtol=1e-5, atol=1e-10)
    st = sol.stats
    assert sol.success, sol.message
    assert st.not_reported == {}
    assert st.n_lin_setups == st.n_jac > 0
    assert st.n_nonlin_iters >= st.n_steps > 0
    assert st.n_lin_iters == st.n_nonlin_iters            # LU: one solve per Newton iteration
    assert st.n_err_test_fails >= 0 and st.n_nonlin_fails >= 0
    gm = mol.solve(ch, [0, 1, 2], method="petsc", rtol=1e-5, atol=1e-10,
                   petsc="-ksp_type gmres -pc_type ilu")
    assert gm.stats.n_lin_setups == gm.stats.n_jac and gm.stats.n_lin_iters > gm.stats.n_nonlin_iters


def test_bdf_through_the_onset_on_the_default_grid():
    """The default graded grid (19 x 160) at 28 deg, from rest to t = 20, at
    rtol 1e-4 and atol 1e-8: Vs and Q as IDA at rtol 1e-7 gives them, to
    a small multiple of rtol."""
    ch = GranularChannel(ChannelParams(28.0))
    ref = mol.solve(ch, ONSET_TIMES, method="ida", rtol=1e-7, atol=1e-10)
    sol = mol.solve(ch, ONSET_TIMES, method="petsc", rtol=1e-4, atol=1e-8, petsc=BDF4)
    assert ref.success and sol.success, (ref.message, sol.message)
    assert sol.stats.n_lin_setups == sol.stats.n_jac
    assert _err(sol, ref) < 1e-4
