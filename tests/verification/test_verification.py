"""Known answers 1 and 4: Bagnold's profile without walls and a manufactured
solution, each with the order of accuracy measured under grid refinement."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.verification.bagnold import bagnold_profile
from problems.verification.manufactured import ManufacturedSolution

from tests.conftest import fit_order


def test_bagnold_steady_profile_without_walls():
    H, angle = 10.0, 28.0
    errs, vs_errs, hs = [], [], []
    for nz in (10, 20, 40, 80):
        p = ChannelParams(angle, width=4, depth=H, ny=2, nz=nz, mu_w=0.0)
        system = GranularChannel(p)
        z = system.grid.z_centres
        exact = bagnold_profile(z, H, angle, p.mu_s, p.mu_2, p.I0, p.phi)
        res = mol.steady_state(system, np.repeat(0.9 * exact, system.grid.ny))
        assert res.converged
        V = res.u.reshape(nz, -1)
        assert np.ptp(V, axis=1).max() < 1e-10 * exact[0]          # 1-D: uniform in y
        errs.append(np.abs(V[:, 0] - exact).mean() / exact[0])
        vs_exact = bagnold_profile(0.0, H, angle, p.mu_s, p.mu_2, p.I0, p.phi)
        vs_errs.append(abs(system.observables(0, res.u)["Vs"] - vs_exact) / vs_exact)
        hs.append(H / nz)
    # measured: mean error order 1.9, surface velocity order 1.5 (the exact
    # profile has z^(3/2) at the free surface, so 1.5 is what any scheme gets)
    assert fit_order(hs, errs) > 1.8
    assert fit_order(hs, vs_errs) > 1.4
    assert errs[-1] < 1e-5


def _manufactured_errors(params):
    m = ManufacturedSolution(params)
    system = m.system()
    g = system.grid
    Y, Z = np.meshgrid(g.y_centres, g.z_centres)
    exact = m.velocity(Y, Z).ravel()
    res = mol.steady_state(system, exact)
    assert res.converged
    obs = system.observables(0, res.u)
    W = params.width
    return {"max": np.abs(res.u - exact).max(),
            "wall": np.abs(obs["V_wall"] - m.velocity(0.5 * W, g.z_centres)).max(),
            "Vs": abs(obs["Vs"] - m.velocity(0.5 * W, 0.0)),
            "Q": abs(obs["Q"] - 0.5 * params.H * m.velocity(0.5 * W, 0.0))}   # linear in z


@pytest.mark.parametrize("graded", [False, True])
def test_manufactured_solution_converges_at_second_order(graded):
    """Every boundary active: the Coulomb wall (sliding), the free surface, the
    symmetry plane, the bottom.  Measured orders of the last two grids
    (uniform / graded): max norm 1.88 / 1.96, wall profile 1.90 / 1.98, Vs
    1.91 / 1.98, Q 1.93 / 1.98.  The stress of the mu(I) rheology carries
    P^(3/2) terms at the free surface, whose truncation error in the top rows
    is of order 3/2: on the uniform grid the coarser levels are still short of
    the asymptotic 2 (one level further, 64 -> 128 cells, measured once: 1.91,
    1.94, 1.95, 1.96); the grid graded toward the surface and the wall is at 2
    from the first level on."""
    errs, hs = {}, []
    for n in (8, 16, 32, 64):
        base = ChannelParams(28.0, width=8, depth=8, ny=n, nz=2 * n)
        if graded:                        # fine at the wall and the surface, growth <= 1.25
            h = 4.0 / n
            base = ChannelParams(28.0, width=8, depth=8, spacing=h, surface_spacing=h / 4,
                                 wall_spacing=h / 4, centre_spacing=h, bed_spacing=h,
                                 growth=1.25 ** (8 / n))
        for key, e in _manufactured_errors(base).items():
            errs.setdefault(key, []).append(e)
        hs.append(4.0 / n)
    for key, e in errs.items():
        last = np.log2(e[-2] / e[-1])
        assert last > (1.9 if graded else 1.85), (key, last, e)
        assert fit_order(hs, e) > (1.9 if graded else 1.75), (key, fit_order(hs, e))