"""The channel's right-hand side and Jacobian are functions of (t, u) alone:
no state carried between calls changes a result, not even at round-off."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular.model.channel import GranularChannel
from problems.granular.model.params import ChannelParams


@pytest.fixture(scope="module")
def states():
    ch = GranularChannel(ChannelParams(28.0, ny=8, nz=24))
    sol = mol.solve(ch, [0.0, 0.5, 3.0], method="ida", keep_fields=True)
    u1, u2 = sol.fields[1], sol.fields[2]
    assert np.abs(u1 - u2).max() > 0.1          # two different flowing states
    return ch.params, u1, u2


@pytest.mark.parametrize("method", ["rhs", "jacobian", "wall_velocity"])
def test_same_state_gives_bit_equal_results_whatever_came_before(states, method):
    params, u1, u2 = states

    def call(ch, u):
        f = getattr(ch, method)
        return f(u) if method == "wall_velocity" else f(1.0, u)

    ch = GranularChannel(params)
    first, _, again = call(ch, u1), call(ch, u2), call(ch, u1)
    assert np.array_equal(first, again)
    # two orders on two fresh channels
    a, b = GranularChannel(params), GranularChannel(params)
    a1, a2 = call(a, u1), call(a, u2)
    b2, b1 = call(b, u2), call(b, u1)
    assert np.array_equal(a1, b1) and np.array_equal(a2, b2)
    # a nearby state in between (what an integrator evaluates) changes nothing
    c = GranularChannel(params)
    call(c, u1 * (1 + 1e-9))
    assert np.array_equal(call(c, u1), first)
