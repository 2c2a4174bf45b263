"""The analytic Jacobian of the channel against coloured finite differences, at
states with sliding and stuck wall cells and cells near the free surface."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import pytest

from mol import SparsityPattern, fd_jacobian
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


def _mask(pattern) -> np.ndarray:
    """The pattern as a dense boolean array (the test grids are small)."""
    return pattern.to_csc(np.ones(pattern.nnz)).toarray() != 0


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


def _stencil_from_the_grid(ny: int, nz: int, full: bool) -> np.ndarray:
    """The couplings the finite volumes imply, from the cell indices alone
    (cell ``(i, k)`` is unknown ``k * ny + i``): every face flux depends on the
    two cells beside it through the normal gradient and on their centred
    derivatives along the face, so each cell couples to the 3 x 3 box around
    it; the column beside a side wall takes its y-derivative one-sided over
    three columns, so its z-face fluxes, and hence its rows, also reach the
    third column from the wall at ``k - 1 .. k + 1``.  The wall unknowns are
    eliminated (their Coulomb balance involves the two wall-side columns and
    their z-derivatives, inside the box).  Dense boolean mask ``(n, n)``."""
    n = ny * nz
    mask = np.zeros((n, n), dtype=bool)
    walls = [(ny - 1, -2)] + ([(0, 2)] if full else [])
    for k in range(nz):
        for i in range(ny):
            reach = [(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)]
            reach += [(off, b) for iw, off in walls if i == iw for b in (-1, 0, 1)]
            for a, b in reach:
                if 0 <= i + a < ny and 0 <= k + b < nz:
                    mask[k * ny + i, (k + b) * ny + i + a] = True
    return mask


#: Relative step of the central differences, per column ``h_j = STEP * |u_j|``
#: (the unknowns are 0.1 .. 1 here).
STEP = 1e-5
#: Largest error of the analytic rows, relative to the row's largest entry:
#: the central difference's truncation (STEP^2 ~ 1e-10) and the wall-face
#: Newton's convergence (5e-14 relative, divided by STEP: ~5e-9) allow about
#: 1e-8, measured 1.2e-8; the bound is 1e-6 (100 x the measured value).
FD_TOLERANCE = 1e-6


def _central_differences(system, u: np.ndarray) -> np.ndarray:
    """Dense Jacobian of ``system.rhs`` by central differences, one column at a
    time, with the step scaled to that unknown (no pattern, no colouring)."""
    J = np.empty((u.size, u.size))
    for j in range(u.size):
        h = STEP * max(abs(u[j]), 1e-3)
        up, um = u.copy(), u.copy()
        up[j] += h
        um[j] -= h
        J[:, j] = (system.rhs(0.0, up) - system.rhs(0.0, um)) / (2 * h)
    return J


def _smooth_state(system) -> np.ndarray:
    # every gradient is far above delta, so every entry of the stencil is O(1)
    return np.random.default_rng(3).uniform(0.1, 1.0, system.n)


def _relative_row_error(system, u) -> float:
    analytic = system.pattern.to_csc(system.jacobian(0.0, u)).toarray()
    fd = _central_differences(system, u)
    return float((np.abs(analytic - fd).max(axis=1) / np.abs(fd).max(axis=1)).max())


@pytest.mark.parametrize("full", [False, True], ids=["half", "full"])
def test_jacobian_pattern_is_the_stencil_and_its_values_are_the_derivatives(full):
    """The pattern equals the stencil derived from the grid indices, the
    differences vanish outside it and are non-zero on all of it, and the
    analytic values equal the central differences."""
    p = ChannelParams(28.0, ny=4, nz=8, depth=8, full_channel=full)
    system = GranularChannel(p)
    g = system.grid
    expected = _stencil_from_the_grid(g.ny, g.nz, full)
    np.testing.assert_array_equal(_mask(system.pattern), expected)
    # the wall columns reach beyond the 3 x 3 box: a box pattern would fail
    assert not np.array_equal(_mask(SparsityPattern.box_stencil(g)), expected)

    u = _smooth_state(system)
    fd = _central_differences(system, u)
    scale = np.abs(fd).max()
    # the stencil is complete (nothing couples outside it: round-off of the
    # wall Newton, measured 1.6e-10 of the largest entry) and tight (every entry
    # of it is used: the smallest measured 5e-5 of the largest)
    assert np.abs(fd[~expected]).max() <= 1e-8 * scale
    assert np.abs(fd[expected]).min() >= 1e-6 * scale
    assert _relative_row_error(system, u) <= FD_TOLERANCE


def _dae_stencil_from_the_grid(ny: int, nz: int, full: bool) -> np.ndarray:
    """The DAE form's couplings (unknowns: the cells, then the wall faces, east
    wall first, each top to bottom): the cells as in the ODE form, plus the
    wall cell of row ``k`` on its face ``k`` (the face's flux is the Coulomb
    friction of ``w`` alone); the face ``k`` on itself and, through the normal
    gradient from the two wall-side columns and their z-derivatives, on those
    columns at rows ``k - 1 .. k + 1``."""
    n_cells = ny * nz
    walls = [(ny - 1, -1)] + ([(0, 1)] if full else [])
    n = n_cells + len(walls) * nz
    mask = np.zeros((n, n), dtype=bool)
    mask[:n_cells, :n_cells] = _stencil_from_the_grid(ny, nz, full)
    for j, (i_wall, inward) in enumerate(walls):
        for k in range(nz):
            face = n_cells + j * nz + k
            mask[k * ny + i_wall, face] = mask[face, face] = True
            for i in (i_wall, i_wall + inward):
                for b in (-1, 0, 1):
                    if 0 <= k + b < nz:
                        mask[face, (k + b) * ny + i] = True
    return mask


#: The DAE's rows against central differences: at delta = eps = 1e-3 (the
#: slowest wall faces of this state, w ~ 6e-4, sit on the Coulomb sign's steep
#: part, which the differences must resolve); measured at most 5.4e-6 (balance
#: rows, full channel); the bound is 1e-4.
DAE_FD_TOLERANCE = 1e-4


@pytest.mark.parametrize("constraint", ["closure", "balance"])
@pytest.mark.parametrize("full", [False, True], ids=["half", "full"])
def test_dae_jacobian_pattern_is_the_stencil_with_the_wall_unknowns(full, constraint):
    from problems.granular.model.channel_dae import GranularChannelDAE

    p = ChannelParams(28.0, ny=4, nz=8, depth=8, full_channel=full, delta=1e-3, eps=1e-3)
    dae = GranularChannelDAE(p, constraint=constraint)
    expected = _dae_stencil_from_the_grid(dae.grid.ny, dae.grid.nz, full)
    np.testing.assert_array_equal(_mask(dae.pattern), expected)

    y = dae.consistent_state(_smooth_state(dae.ode))
    fd = _central_differences(dae, y)
    assert np.abs(fd[~expected]).max() <= 1e-8 * np.abs(fd).max()     # measured 0
    analytic = dae.pattern.to_csc(dae.jacobian(0.0, y)).toarray()
    err = np.abs(analytic - fd).max(axis=1) / np.abs(fd).max(axis=1)
    assert err.max() <= DAE_FD_TOLERANCE, float(err.max())


def test_the_difference_check_rejects_a_jacobian_without_the_tangential_derivative(monkeypatch):
    """The same check on a Jacobian that drops d tau / d g_t (the coupling
    through the face-tangential gradient) fails: the check can fail."""
    from problems.granular.model import channel as channel_module

    system = GranularChannel(ChannelParams(28.0, ny=4, nz=8, depth=8))
    u = _smooth_state(system)
    assert _relative_row_error(system, u) <= FD_TOLERANCE
    true_stress = channel_module.shear_stress

    def without_tangential(*args):
        tau, dtn, dtt = true_stress(*args)
        return tau, dtn, 0.0 * dtt

    true_pass = channel_module.kernels.channel_flux_derivatives

    def one_pass_without_tangential(*args):
        # the compiled pass (the Jacobian's path on these operators): its
        # interior faces' d tau / d g_t dropped after the fact
        failed = true_pass(*args)
        n_interior, dgt = args[4], args[-1]
        dgt[:n_interior] = 0.0
        return failed

    monkeypatch.setattr(channel_module, "shear_stress", without_tangential)
    monkeypatch.setattr(channel_module.kernels, "channel_flux_derivatives",
                        one_pass_without_tangential)
    assert _relative_row_error(system, u) > 100 * FD_TOLERANCE
    # and on the numpy reading of the same Jacobian
    system._one_pass = None
    assert _relative_row_error(system, u) > 100 * FD_TOLERANCE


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
