"""Every method of the channel on a patch (LocalChannel, built from the whole
channel's operators restricted to the patch) equals the whole channel's
restricted to that patch: the first rows, the last rows, a single row, the
whole grid as one patch and a block away from the walls, in a half and a
full channel."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from mol.distributed import Patch, stencil_reach
from problems.granular.model.channel import GranularChannel
from problems.granular.model.params import ChannelParams

NZ = 16
#: (y_range, z_range) of the patches; None: up to the last column
PATCHES = [((0, None), (0, NZ)), ((0, None), (0, 3)), ((0, None), (13, NZ)),
           ((0, None), (7, 8)), ((3, 9), (2, 10)), ((6, None), (0, 1))]


@pytest.fixture(scope="module", params=[False, True], ids=["half", "full"])
def flowing(request):
    ch = GranularChannel(ChannelParams(angle_deg=28.0, ny=12, nz=NZ,
                                       full_channel=request.param))
    u = mol.solve(ch, [0.0, 3.0], method="ida", rtol=1e-8, atol=1e-10).u_final
    assert u.max() > 0.1                       # a flowing state
    return ch, u


def patch_of(ch, y, z):
    ny = ch.grid.ny
    y = (y[0], ny if y[1] is None else y[1])
    width = stencil_reach(ch.pattern, ny)
    seen_y = (max(y[0] - width, 0), min(y[1] + width, ny))
    seen_z = (max(z[0] - width, 0), min(z[1] + width, NZ))
    return Patch(ny, NZ, y, z, seen_y, seen_z, 0, 1)


def whole_face_parts(ch, u):
    """The whole channel's outward stress per face, as ``(bottom, wall, zfaces)``
    arrays: ``(ny,)``, ``(n_wall,)``, ``(nz - 1, ny)``."""
    flux = ch._fluxes(u, False)[0]
    return (flux[ch.sl_bottom], flux[ch.sl_wall], flux[ch.sl_zfaces].reshape(NZ - 1, ch.grid.ny))


@pytest.mark.parametrize("y, z", PATCHES)
def test_each_method_on_a_patch_is_the_whole_channels_restricted(flowing, y, z):
    ch, u = flowing
    patch = patch_of(ch, y, z)
    local = ch.distributed(patch)
    seen, owned = patch.seen, patch.owned
    us = u[seen]
    g = ch.grid
    (i0, i1), (k0, k1) = patch.y_range, patch.z_range

    np.testing.assert_allclose(local.rhs(1.0, us), ch.rhs(1.0, u)[owned], rtol=1e-13, atol=1e-13)

    J = ch.pattern.to_csc(ch.jacobian(1.0, u)).toarray()
    Jl = np.zeros((patch.n_seen, patch.n_seen))
    np.add.at(Jl, (local.jacobian_rows, local.jacobian_cols), local.jacobian(1.0, us))
    pos = patch.owned_in_seen()
    np.testing.assert_allclose(Jl[pos], J[np.ix_(owned, seen)], rtol=1e-13,
                               atol=1e-13 * np.abs(J).max())
    others = np.setdiff1d(np.arange(patch.n_seen), pos)
    assert not Jl[others].any()                  # only the owned rows

    # wall faces of the owned rows: east wall (column ny - 1) first, then west (column 0)
    wall_ids = []
    if i1 == g.ny:
        wall_ids += list(range(k0, k1))
    if ch.params.full_channel and i0 == 0:
        wall_ids += list(range(NZ + k0, NZ + k1))
    w = ch.wall_velocity(u)
    np.testing.assert_allclose(local.wall_velocity(us), w[wall_ids], rtol=1e-14, atol=1e-16)

    bottom, wall, zf = whole_face_parts(ch, u)
    forces = local.boundary_forces(us)
    hz = np.tile(g.z_widths, 2)
    expect_wall = wall[wall_ids] @ hz[wall_ids]
    expect_bottom = bottom[i0:i1] @ g.y_widths[i0:i1] if k1 == NZ else 0.0
    assert forces["wall"] == pytest.approx(expect_wall, rel=1e-13, abs=1e-13)
    assert forces["bottom"] == pytest.approx(expect_bottom, rel=1e-13, abs=1e-13)

    rows = np.arange(max(k0 - 1, 0), min(k1, NZ - 1))          # z-face rows touching the patch
    depth, shear = local.width_averaged_shear(us)
    np.testing.assert_array_equal(depth, g.z_faces[1:-1][rows])
    np.testing.assert_allclose(shear, zf[rows, i0:i1] @ g.y_widths[i0:i1] / g.y_widths.sum(),
                               rtol=1e-13, atol=1e-14)

    np.testing.assert_allclose(local.shear_rate_cells(us), ch.shear_rate_cells(u)[k0:k1, i0:i1],
                               rtol=1e-14, atol=1e-16)
    with pytest.raises(TypeError, match="observable_parts"):
        local.observables(1.0, us)


def test_the_patches_of_a_partition_add_up_to_the_whole_channels_forces(flowing):
    """Rows 0, 1..6, 7..15 in two column blocks: the boundary forces and the
    width-averaged shear of the patches sum to the whole channel's."""
    ch, u = flowing
    forces = {"wall": 0.0, "bottom": 0.0}
    shear = np.zeros(NZ - 1)
    for z in ((0, 1), (1, 7), (7, NZ)):
        for y in ((0, 5), (5, None)):
            patch = patch_of(ch, y, z)
            local = ch.distributed(patch)
            for k, v in local.boundary_forces(u[patch.seen]).items():
                forces[k] += v
            depth, s = local.width_averaged_shear(u[patch.seen])
            rows = np.searchsorted(ch.grid.z_faces[1:-1], depth)
            # a z-face row between two patches is counted by both
            shared = np.isin(rows, [z[0] - 1])
            shear[rows[~shared]] += s[~shared]
    whole = ch.boundary_forces(u)
    assert forces["wall"] == pytest.approx(whole["wall"], rel=1e-12)
    assert forces["bottom"] == pytest.approx(whole["bottom"], rel=1e-12)
    assert whole["wall"] < 0 and whole["bottom"] < 0              # both resist the flow
    np.testing.assert_allclose(shear, ch.width_averaged_shear(u)[1], rtol=1e-12, atol=1e-14)
