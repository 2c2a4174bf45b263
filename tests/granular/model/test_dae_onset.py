"""IDA on the DAE form through the onset on the default graded grid (19 x 160
cells, 160 wall faces): the start from rest, where the wall faces' Coulomb
sign (eps = 1e-7) and the yield (delta = 1e-7) switch, at loose and tight
tolerances, against the ODE form (docs/numerics.md "DAE form")."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel, GranularChannelDAE

from tests.conftest import max_rel_error

#: Outputs through the onset (sqrt(d/g)): at 28 deg Vs (sqrt(g d)) is 1.5e-5 at
#: t = 1e-4, 1.3e-3 at 1e-2 and 0.47 at 5.
TIMES = [0.0, 1e-4, 1e-2, 0.1, 0.5, 1.0, 2.0, 5.0]


@pytest.fixture(scope="module")
def reference_28():
    """The ODE form at 28 deg on the default grid, IDA at rtol 1e-8 (its
    error, measured against rtol 1e-10: 1.5e-7, 1/200 of the bound below at
    rtol 1e-6)."""
    sol = mol.solve(GranularChannel(ChannelParams(28.0)), TIMES, method="ida",
                    rtol=1e-8, atol=1e-12)
    assert sol.success, sol.message
    return sol


def _closure_error(dae, sol, rtol, atol):
    """Largest deviation of the integrated w from the closure W(V) of the
    output's cells, in units of ``rtol |W| + atol``."""
    worst = 0.0
    for y in sol.fields[1:]:
        V, w = dae.split(y)
        exact = dae.ode.wall_velocity(V)
        worst = max(worst, float(np.max(np.abs(w - exact) / (rtol * np.abs(exact) + atol))))
    return worst


@pytest.mark.parametrize("rtol", [1e-4, 1e-6])
def test_dae_form_goes_through_the_onset_on_the_default_grid(reference_28, rtol):
    """rtol 1e-4 with atol 1e-8 is IDA's default; atol scales with rtol (at
    t = 1e-4, Vs = 1.5e-5, so atol 1e-8 alone caps the relative error at
    about 7e-4 whatever rtol).  The DAE form finishes without a restart, its
    Vs and Q agree with the ODE form's to a multiple of rtol (measured: 7.4
    rtol at both, the largest at t = 1e-4), its wall unknowns sit on the
    closure."""
    atol = 1e-4 * rtol
    dae = GranularChannelDAE(ChannelParams(28.0))
    assert dae.n_cells == 19 * 160 and dae.n_wall == 160
    sol = mol.solve(dae, TIMES, method="ida", rtol=rtol, atol=atol, keep_fields=True)
    assert sol.success, sol.message
    assert not sol.info.get("restarts"), sol.message
    for key in ("Vs", "Q"):
        assert max_rel_error(sol, reference_28, key) < 30 * rtol, key
    assert _closure_error(dae, sol, rtol, atol) < 50


@pytest.mark.parametrize("angle", [26.1, 32.15])
def test_dae_form_at_rtol_1e8_at_the_extreme_angles(angle):
    """The lowest and highest angle of the paper at rtol 1e-8 (atol 1e-12)
    to t = 2: the DAE and ODE forms, both under IDA, agree to a multiple of
    rtol (measured: 24 rtol at 26.1 deg, 6.7 at 32.15)."""
    rtol, atol = 1e-8, 1e-12
    times = TIMES[:-1]
    p = ChannelParams(angle)
    dae = mol.solve(GranularChannelDAE(p), times, method="ida", rtol=rtol, atol=atol)
    ode = mol.solve(GranularChannel(p), times, method="ida", rtol=rtol, atol=atol)
    assert dae.success, dae.message
    assert ode.success, ode.message
    for key in ("Vs", "Q"):
        assert max_rel_error(dae, ode, key) < 100 * rtol, key
