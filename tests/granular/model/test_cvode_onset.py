"""CVODE through the onset on the default graded grid (19 x 160 cells) at
IDA's tolerances (rtol 1e-4, atol 1e-8): with Newton on the Jacobian at the
current iterate (option ``jacobian="current"``) it goes through
in about IDA's number of steps and agrees with IDA; with the Jacobian CVODE
saves and reuses (``"saved"``) it did not (docs/numerics.md "CVODE through
the onset")."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel

from tests.conftest import coarse, max_rel_error

#: Outputs through the start from rest (sqrt(d/g)); at 28 deg Vs is 1.5e-5 at
#: t = 1e-4 and 0.2 at t = 2.
TIMES = [0.0, 1e-4, 1e-2, 0.1, 0.5, 1.0, 2.0]


@pytest.fixture(scope="module")
def reference_28():
    sol = mol.solve(GranularChannel(ChannelParams(28.0)), TIMES, method="ida",
                    rtol=1e-8, atol=1e-12)
    assert sol.success, sol.message
    return sol


def test_cvode_goes_through_the_onset_at_idas_tolerances(reference_28):
    system = GranularChannel(ChannelParams(28.0))
    cvode = mol.solve(system, TIMES, method="cvode", rtol=1e-4, atol=1e-8, jacobian="current")
    ida = mol.solve(system, TIMES, method="ida", rtol=1e-4, atol=1e-8)
    assert cvode.success, cvode.message
    assert "restarts" not in cvode.info
    # the same method (BDF) at the same tolerances: about the same steps
    assert cvode.stats.n_steps <= 1.5 * ida.stats.n_steps
    # and the same answer, to the accuracy the tolerances give the ODE:
    # at t = 1e-4 atol 1e-8 bounds the relative accuracy of Vs = 1.5e-5 near 1e-3
    for key in ("Vs", "Q"):
        assert max_rel_error(cvode, reference_28, key) < 3e-3, key
        late = np.abs(cvode[key][-3:] - reference_28[key][-3:]) / np.abs(reference_28[key][-3:])
        assert np.max(late) < 50 * 1e-4, key
    # every linear set-up formed a new Jacobian, and CVODE's counts say so
    assert cvode.stats.n_lin_setups is not None and cvode.stats.n_lin_setups <= cvode.stats.n_jac
    assert "current" in cvode.info["linear_solver"]


def test_saved_and_current_jacobians_agree_on_a_small_grid():
    system = GranularChannel(coarse(28.0))
    times = [0.0, 0.5, 1.0, 2.0]
    runs = {jac: mol.solve(system, times, method="cvode", rtol=1e-8, atol=1e-12, jacobian=jac)
            for jac in ("current", "saved")}
    for sol in runs.values():
        assert sol.success, sol.message
    for key in ("Vs", "Q"):
        assert max_rel_error(runs["current"], runs["saved"], key) < 1e-5, key


def test_an_unknown_jacobian_choice_is_refused():
    with pytest.raises(mol.UnknownOptionError, match="jacobian"):
        mol.check_options("cvode", {"jacobian": "lagged"})
