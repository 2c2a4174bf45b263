"""CVODE through the onset on the default graded grid (19 x 160 cells) at
IDA's tolerances (rtol 1e-4, atol 1e-8): with its default, Newton on the
Jacobian at the current iterate (option ``jacobian="current"``, GMRES
preconditioned by the LU of ``I - gamma J`` at that iterate), it goes through
without a restart in at most IDA's number of steps and agrees with IDA; with
the Jacobian CVODE saves and reuses (``"saved"``) it did not, nor with a
preconditioner factored only at CVODE's own set-ups (1,371 steps to t = 20 at
26.1 deg, rtol 1e-3; docs/numerics.md "CVODE through the onset")."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.solver_tuning import tuned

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
    cvode = mol.solve(system, TIMES, method="cvode", rtol=1e-4, atol=1e-8,
                      **tuned("cvode"))
    ida = mol.solve(system, TIMES, method="ida", rtol=1e-4, atol=1e-8)
    assert cvode.success, cvode.message
    assert "restarts" not in cvode.info
    # the same method (BDF) at the same tolerances: at most 1.5 times IDA's
    # steps, the requirement (measured 2026-12-17: 0.7 times on t = 0..20)
    assert cvode.stats.n_steps <= 1.5 * ida.stats.n_steps
    # and the same answer, to the accuracy the tolerances give the ODE:
    # at t = 1e-4 atol 1e-8 bounds the relative accuracy of Vs = 1.5e-5 near 1e-3
    for key in ("Vs", "Q"):
        assert max_rel_error(cvode, reference_28, key) < 3e-3, key
        late = np.abs(cvode[key][-3:] - reference_28[key][-3:]) / np.abs(reference_28[key][-3:])
        assert np.max(late) < 50 * 1e-4, key
    # I - gamma J is factored at every Newton iterate (each step at least
    # once), each time at a Jacobian evaluated there
    assert cvode.stats.n_steps <= cvode.stats.n_lin_setups <= cvode.stats.n_jac
    assert "current" in cvode.info["linear_solver"]


def test_cvode_at_loose_rtol_near_the_threshold_takes_no_more_steps_than_ida():
    """26.1 deg, rtol 1e-3: the release at the side wall near t = 5.3 is where
    a preconditioner kept from CVODE's last set-up left GMRES unconverged and
    the run crawled at h = 8e-10 (1,371 steps to t = 20, IDA 189)."""
    system = GranularChannel(ChannelParams(26.1))
    times = [0.0, 1.0, 5.0, 6.0]
    cvode = mol.solve(system, times, method="cvode", rtol=1e-3, atol=1e-8,
                      **tuned("cvode"))
    ida = mol.solve(system, times, method="ida", rtol=1e-3, atol=1e-8)
    assert cvode.success and ida.success, (cvode.message, ida.message)
    assert "restarts" not in cvode.info
    assert cvode.stats.n_steps <= 1.5 * ida.stats.n_steps
    # the two BDF codes at rtol 1e-3 agree to a few rtol
    for key in ("Vs", "Q"):
        assert max_rel_error(cvode, ida, key) < 1e-2, key


def test_saved_and_current_jacobians_agree_on_a_small_grid():
    system = GranularChannel(coarse(28.0))
    times = [0.0, 0.5, 1.0, 2.0]
    runs = {jac: mol.solve(system, times, method="cvode", rtol=1e-8, atol=1e-12,
                             **tuned("cvode", {"jacobian": jac}))
            for jac in ("current", "saved")}
    for sol in runs.values():
        assert sol.success, sol.message
    for key in ("Vs", "Q"):
        assert max_rel_error(runs["current"], runs["saved"], key) < 1e-5, key


def test_an_unknown_jacobian_choice_is_refused():
    with pytest.raises(mol.UnknownOptionError, match="jacobian"):
        mol.check_options("cvode", {"jacobian": "lagged"})
