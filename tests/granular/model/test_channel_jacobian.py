"""The analytic Jacobian of the channel against coloured finite differences, at
states with sliding and stuck wall cells and cells near the free surface."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import pytest

from mol import fd_jacobian
from problems.granular import ChannelParams, GranularChannel, GranularChannelDAE


def _mixed_state(system, rng):
    """Flowing layer on top (sliding walls), creep-level values below (stuck
    walls, rigid bulk), with random perturbations of both sizes."""
    g, p = system.grid, system.params
    Y, Z = np.meshgrid(g.y_centres, g.z_centres)
    zc = 0.45 * p.H
    flow = 0.6 * np.clip(1 - Z / zc, 0, None) ** 2 * (1 + 0.3 * np.cos(np.pi * Y / p.width))
    noise = rng.uniform(-1, 1, Z.shape)
    creep = p.eps * noise * (Z > zc)
    return (flow * (1 + 0.05 * noise) + creep).ravel()


GRADED = dict(spacing=0.5, surface_spacing=0.15, wall_spacing=0.2, centre_spacing=1.0,
              bed_spacing=1.2, growth=1.3)


@pytest.mark.parametrize("grid", ["uniform", "graded"])
@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("reg", [1e-4, 1e-7])
def test_analytic_jacobian_matches_coloured_fd(full, reg, grid):
    sizes = dict(ny=5, nz=14) if grid == "uniform" else GRADED
    p = ChannelParams(30.0, depth=10, delta=reg, eps=reg, full_channel=full, **sizes)
    system = GranularChannel(p)
    rng = np.random.default_rng(7)
    u = _mixed_state(system, rng)
    w = system.wall_velocity(u)
    assert np.any(np.abs(w) < p.eps) and np.any(np.abs(w) > 1e3 * p.eps)  # stuck and sliding

    analytic = system.jacobian(0.0, u)
    # the steps come from the error weights (mol.fd_jacobian): at an atol of
    # a hundredth of the regularisation a stuck cell is stepped on the scale
    # of its tolerance, inside the regularisation width, at either reg
    # (measured: 1.4e-6 to 5.4e-6 of the row scale)
    fd = fd_jacobian(lambda v: system.rhs(0.0, v), u, system.pattern, rtol=1e-4,
                     atol=1e-2 * reg)
    J, F = system.pattern.to_csc(analytic), system.pattern.to_csc(fd)
    row_scale = abs(J).max(axis=1).toarray().ravel()
    err = abs(J - F).max(axis=1).toarray().ravel()
    assert np.all(err <= 1e-5 * row_scale), float((err / row_scale).max())
    # near-surface rows are included and non-trivial
    assert row_scale[: system.grid.ny].min() > 0


def test_jacobian_pattern_comes_from_the_stencil():
    """Every structural entry of the flux operator lies in the box stencil; a
    random state fills entries across all of it."""
    p = ChannelParams(28.0, ny=4, nz=8, depth=8)
    system = GranularChannel(p)
    u = np.random.default_rng(3).uniform(0.1, 1.0, system.n)
    values = system.jacobian(0.0, u)
    assert values.shape == (system.pattern.nnz,)
    assert np.count_nonzero(values) > 0.9 * values.size


@pytest.mark.parametrize("system, former", [
    (GranularChannel(ChannelParams(28.0)), 9),
    (GranularChannelDAE(ChannelParams(28.0)), 10),
    (GranularChannel(ChannelParams(28.0, full_channel=True)), 9),
])
def test_the_column_colouring_is_valid_and_no_larger_than_before(system, former):
    """No row holds two columns of one colour (so one perturbation per colour
    recovers every entry), and the colours are no more than the former
    column-by-column greedy pass used on these patterns (``former``); on the
    ODE form they are the fewest possible, the largest number of entries in
    a row."""
    pattern = system.pattern
    colour = pattern.column_colouring()
    assert colour.shape == (pattern.n,) and colour.min() == 0
    per_row_and_colour = sp.csr_matrix((np.ones(pattern.nnz), (pattern.indices,
                                        colour[pattern.cols])))
    assert per_row_and_colour.max() == 1
    assert colour.max() + 1 <= former
    row_nnz = np.bincount(pattern.indices, minlength=pattern.n).max()
    assert colour.max() + 1 >= row_nnz
    if system.algebraic_mask is None or not np.any(system.algebraic_mask):
        assert colour.max() + 1 == row_nnz
