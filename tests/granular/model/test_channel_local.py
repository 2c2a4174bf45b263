"""The channel restricted to patches (LocalChannel), in one process: the
patches' right-hand sides, Jacobian rows and observable parts put together
equal the whole channel's, for splits along y and z and at the walls."""
from __future__ import annotations

import math

import numpy as np
import pytest

import mol
from mol.distributed import Patch, stencil_reach
from problems.granular.model.channel import GranularChannel
from problems.granular.model.params import ChannelParams

NY, NZ = 12, 16


@pytest.fixture(scope="module")
def flowing():
    ch = GranularChannel(ChannelParams(angle_deg=28.0, ny=NY, nz=NZ))
    u = mol.solve(ch, [0.0, 3.0], method="ida", rtol=1e-8, atol=1e-10).u_final
    return ch, u


def _patches(ly, lz, width):
    yb, zb = np.cumsum([0, *ly]), np.cumsum([0, *lz])
    out = []
    for b in range(len(lz)):
        for a in range(len(ly)):
            y, z = (int(yb[a]), int(yb[a + 1])), (int(zb[b]), int(zb[b + 1]))
            seen_y = (max(y[0] - width, 0), min(y[1] + width, NY))
            seen_z = (max(z[0] - width, 0), min(z[1] + width, NZ))
            out.append(Patch(NY, NZ, y, z, seen_y, seen_z, len(out), len(ly) * len(lz)))
    return out


@pytest.mark.parametrize("ly, lz", [((12,), (16,)), ((6, 6), (16,)), ((12,), (8, 8)),
                                    ((10, 2), (2, 14)), ((2, 4, 6), (3, 13))])
def test_patches_put_together_equal_the_whole_channel(flowing, ly, lz):
    ch, u = flowing
    width = stencil_reach(ch.pattern, NY)
    assert width == 2                       # the side wall's one-sided stencils
    f = np.empty(ch.n)
    J = np.zeros((ch.n, ch.n))
    sums, maxima = 0.0, -np.inf
    for patch in _patches(ly, lz, width):
        local = ch.distributed(patch)
        seen = u[patch.seen]
        f[patch.owned] = local.rhs(1.0, seen)
        vals = local.jacobian(1.0, seen)
        np.add.at(J, (patch.seen[local.jacobian_rows], patch.seen[local.jacobian_cols]), vals)
        s, m = local.observable_parts(1.0, seen)
        sums, maxima = sums + s, np.maximum(maxima, m)
    whole = GranularChannel(ch.params)
    assert np.allclose(f, whole.rhs(1.0, u), rtol=1e-12, atol=1e-13)
    ref = whole.pattern.to_csc(whole.jacobian(1.0, u)).toarray()
    assert np.allclose(J, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    obs = ch.distributed(_patches(ly, lz, width)[0]).observables_from_parts(1.0, sums, maxima)
    expect = whole.observables(1.0, u)
    for k, v in expect.items():
        got, want = np.asarray(obs[k], float), np.asarray(v, float)
        both_nan = np.isnan(got) & np.isnan(want)
        assert np.allclose(got[~both_nan], want[~both_nan], rtol=1e-11, atol=1e-13), k
