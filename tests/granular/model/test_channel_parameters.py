"""The channel's derivatives in its friction coefficients
(problems.granular.model.channel_parameters): on a fixed grid, the shifted
channel is the channel built at the shifted value, and d rhs / dp is the
derivative of the built channels' right-hand sides."""
from __future__ import annotations

import numpy as np
import pytest

from problems.granular import GranularChannel

from tests.conftest import coarse, flowing_state

NAMES = ("mu_w", "mu_s", "mu_2", "I0")


@pytest.fixture(scope="module")
def fixed():
    """28 deg on a coarse grid with its depth fixed (the fit's grid rule),
    and a flowing state."""
    p = coarse(28.0)
    p = p.with_(depth=p.H)
    return p, flowing_state(p, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_a_shifted_channel_is_the_channel_built_at_the_shifted_value(fixed, name):
    p, u = fixed
    channel = GranularChannel(p)
    channel.differentiate_in(NAMES)
    value = getattr(p, name) * 1.05
    built = GranularChannel(p.with_(**{name: value}))
    assert np.array_equal(channel._with(name, value).rhs(0.0, u), built.rhs(0.0, u))
    assert np.array_equal(channel._with(name, value).wall_velocity(u), built.wall_velocity(u))


def test_rhs_parameter_jacobian_is_the_derivative_of_built_channels(fixed):
    """Each column against a central difference of channels built at p (1 +-
    1e-3): the two agree to the wider difference's truncation, ~(1e-3)^2 of
    the column's largest value (measured 2e-9 to 1.2e-6; the bound 1e-4)."""
    p, u = fixed
    channel = GranularChannel(p)
    channel.differentiate_in(NAMES)
    jac = channel.rhs_parameter_jacobian(0.0, u)
    assert jac.shape == (channel.n, len(NAMES))
    for j, name in enumerate(NAMES):
        h = 1e-3 * getattr(p, name)
        up = GranularChannel(p.with_(**{name: getattr(p, name) + h})).rhs(0.0, u)
        down = GranularChannel(p.with_(**{name: getattr(p, name) - h})).rhs(0.0, u)
        ref = (up - down) / (2 * h)
        assert np.max(np.abs(ref)) > 0
        assert np.max(np.abs(jac[:, j] - ref)) <= 1e-4 * np.max(np.abs(ref)), name


def test_an_unknown_parameter_is_refused():
    channel = GranularChannel(coarse(28.0))
    with pytest.raises(ValueError, match="parameter 'phi': allowed one or more of mu_w, mu_s"):
        channel.differentiate_in(("phi",))
