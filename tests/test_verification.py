"""Known answers 1 and 4: Bagnold's profile without walls and a manufactured
solution, each with the order of accuracy measured under grid refinement."""
from __future__ import annotations

import numpy as np

import mol
from problems.granular import ChannelParams, GranularChannel
from problems.verification.bagnold import bagnold_profile
from problems.verification.manufactured import ManufacturedSolution

from .conftest import fit_order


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


def test_manufactured_solution_converges_at_second_order():
    errs = {"max": [], "wall": [], "Vs": [], "Q": []}
    hs = []
    for n in (4, 8, 16, 32):
        p = ChannelParams(28.0, width=8, depth=8, ny=n, nz=2 * n)
        m = ManufacturedSolution(p)
        system = m.system()
        g = system.grid
        Y, Z = np.meshgrid(g.y_centres, g.z_centres)
        exact = m.velocity(Y, Z).ravel()
        res = mol.steady_state(system, exact)
        assert res.converged
        obs = system.observables(0, res.u)
        wall_exact = m.velocity(0.5 * p.width, g.z_centres)
        errs["max"].append(np.abs(res.u - exact).max())
        errs["wall"].append(np.abs(obs["V_wall"] - wall_exact).max())
        errs["Vs"].append(abs(obs["Vs"] - m.velocity(0.5 * p.width, 0.0)))
        q_exact = 0.5 * p.H * m.velocity(0.5 * p.width, 0.0)        # linear in z
        errs["Q"].append(abs(obs["Q"] - q_exact))
        hs.append(g.dy)
    for key, e in errs.items():
        assert fit_order(hs, e) > 1.85, (key, fit_order(hs, e))
