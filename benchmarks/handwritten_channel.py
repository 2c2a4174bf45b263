"""The granular channel model of docs/model.md, written by hand with numpy and scipy.

What a Python user would write without this product: a textbook cell-centred
finite-volume scheme on a *uniform* grid, a vectorised numpy right-hand side and
``scipy.integrate.solve_ivp(method="BDF")`` given only the Jacobian's sparsity
pattern (scipy builds the Jacobian by grouped finite differences).  It serves as
the baseline of ``benchmarks/bench.py`` and imports nothing from this product.

Units (docs/model.md): lengths in grain diameters d, time in sqrt(d/g), velocity
in sqrt(g d), stress in rho_s g d; the flux per unit width Q is in d sqrt(g d).

Scheme, on the half channel y in [0, W/2] (symmetry plane y = 0, wall y = W/2)
and z in [0, H] (z down from the free surface), ``ny x nz`` cells of sizes
``hy = W / 2 / ny``, ``hz = H / nz``, unknown V at the cell centres:

    dV/dt = sin(theta) + (1/phi) [ (tau_y(e) - tau_y(w)) / hy + (tau_z(s) - tau_z(n)) / hz ]

* interior faces: ``tau_n = mu(I) P g_n / |gdot|_r`` with the two-point normal
  gradient ``g_n``, the tangential gradient the mean of the two cells' centred
  differences, ``|gdot|_r = sqrt(g_n^2 + g_t^2 + delta^2)``, ``I = |gdot|_r / sqrt(P)``
  and ``P = phi cos(theta) z`` at the face's depth;
* free surface z = 0: no stress; symmetry plane: no stress;
* bottom z = H: no slip, ``g_n = (0 - V) / (hz / 2)`` and ``g_t = 0``;
* side wall: the Coulomb stress ``-mu_w P V_w / sqrt(V_w^2 + eps^2)`` with the
  wall velocity ``V_w = (3 V_1 - V_2) / 2`` extrapolated linearly from the two
  cells beside the wall;
* centred differences beside a boundary use ghost values: linear extrapolation
  at the free surface and the wall, the mirror value at the symmetry plane,
  ``-V`` (V = 0 on the face) at the bottom.

Observables: ``Vs`` is the wall velocity extrapolated linearly to z = 0 from the
two top rows, ``Q = hz * sum_k V_w(z_k)`` (midpoint rule over the depth).
"""
from __future__ import annotations

import math
import time

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp

#: The model's parameters (docs/model.md), plain floats.
PAPER = dict(width=19.0, mu_s=math.tan(math.radians(20.9)), mu_2=math.tan(math.radians(32.76)),
             I0=0.279, phi=0.6, mu_w=math.tan(math.radians(13.1)), delta=1e-7, eps=1e-7)


def default_depth(angle_deg, width, mu_s, mu_w):
    """``H = max(2 z_c + 10, 20)`` d rounded up, ``z_c = W (tan theta - mu_s) / mu_w``."""
    zc = width * (math.tan(math.radians(angle_deg)) - mu_s) / mu_w
    return float(math.ceil(max(2.0 * zc + 10.0, 20.0)))


class Channel:
    """The semi-discrete system on a uniform grid of about ``h`` d
    (``ny = ceil(W / 2 / h)``, ``nz = ceil(H / h)``)."""

    def __init__(self, angle_deg, h, depth=None, width=19.0, mu_s=PAPER["mu_s"],
                 mu_2=PAPER["mu_2"], I0=0.279, phi=0.6, mu_w=PAPER["mu_w"], delta=1e-7,
                 eps=1e-7):
        th = math.radians(angle_deg)
        self.H = default_depth(angle_deg, width, mu_s, mu_w) if depth is None else float(depth)
        self.ny = ny = math.ceil(width / 2 / h - 1e-9)
        self.nz = nz = math.ceil(self.H / h - 1e-9)
        self.hy, self.hz = hy, hz = width / 2 / ny, self.H / nz
        self.n = ny * nz
        self.gravity, self.phi = math.sin(th), phi
        self.mu_s, self.mu_2, self.I0, self.mu_w = mu_s, mu_2, I0, mu_w
        self.delta2, self.eps2 = delta * delta, eps * eps
        pc = phi * math.cos(th)
        zc = (np.arange(nz) + 0.5) * hz
        self.P_y = pc * zc[:, None]                               # y-faces, (nz, 1)
        self.P_z = pc * (np.arange(1, nz) * hz)[:, None]          # interior z-faces
        self.P_bottom = pc * self.H
        self.P_wall = pc * zc                                     # wall faces, (nz,)

    def stress(self, gn, gt, P):
        """``mu(I) P g_n / |gdot|_r`` on faces of pressure ``P`` > 0."""
        gr = np.sqrt(gn * gn + gt * gt + self.delta2)
        mu = self.mu_s + (self.mu_2 - self.mu_s) * gr / (self.I0 * np.sqrt(P) + gr)
        return mu * P * gn / gr

    def wall_velocity(self, V):
        """``V_w`` at the wall faces, shape ``(nz,)``; ``V`` has shape ``(nz, ny)``."""
        return 1.5 * V[:, -1] - 0.5 * V[:, -2]

    def rhs(self, t, u):
        V = u.reshape(self.nz, self.ny)
        hy, hz = self.hy, self.hz
        G = np.empty((self.nz + 2, self.ny + 2))                  # V with ghost cells
        G[1:-1, 1:-1] = V
        G[0, 1:-1] = 2 * V[0] - V[1]                              # free surface
        G[-1, 1:-1] = -V[-1]                                      # bottom, V = 0
        G[:, 0] = G[:, 1]                                         # symmetry plane
        G[:, -1] = 2 * G[:, -2] - G[:, -3]                        # side wall
        dz = (G[2:, 1:-1] - G[:-2, 1:-1]) / (2 * hz)              # centred derivatives
        dy = (G[1:-1, 2:] - G[1:-1, :-2]) / (2 * hy)
        ty = np.zeros((self.nz, self.ny + 1))                     # tau_xy on y-faces
        ty[:, 1:-1] = self.stress((V[:, 1:] - V[:, :-1]) / hy, 0.5 * (dz[:, 1:] + dz[:, :-1]),
                                  self.P_y)
        vw = self.wall_velocity(V)
        ty[:, -1] = -self.mu_w * self.P_wall * vw / np.sqrt(vw * vw + self.eps2)
        tz = np.zeros((self.nz + 1, self.ny))                     # tau_xz on z-faces
        tz[1:-1] = self.stress((V[1:] - V[:-1]) / hz, 0.5 * (dy[1:] + dy[:-1]), self.P_z)
        tz[-1] = self.stress(-2 * V[-1] / hz, 0.0, self.P_bottom)
        div = (ty[:, 1:] - ty[:, :-1]) / hy + (tz[1:] - tz[:-1]) / hz
        return (self.gravity + div / self.phi).ravel()

    def sparsity(self):
        """The 9-point (3 x 3 box) stencil: which cells each RHS entry reads."""
        idx = np.arange(self.n).reshape(self.nz, self.ny)
        rows, cols = [], []
        for dk in (-1, 0, 1):
            for di in (-1, 0, 1):
                r = idx[max(0, -dk):self.nz - max(0, dk), max(0, -di):self.ny - max(0, di)]
                rows.append(r.ravel())
                cols.append((r + dk * self.ny + di).ravel())
        r, c = np.concatenate(rows), np.concatenate(cols)
        return sp.csc_matrix((np.ones(r.size), (r, c)), shape=(self.n, self.n))

    def observables(self, u):
        """``(Vs, Q)`` of one state."""
        vw = self.wall_velocity(u.reshape(self.nz, self.ny))
        return 1.5 * vw[0] - 0.5 * vw[1], self.hz * vw.sum()


def solve(angle_deg, h, times, rtol=1e-4, atol=1e-8, **params):
    """Integrate from rest with scipy BDF to the output ``times``; returns a dict
    with ``Vs``, ``Q`` (arrays over ``times``), ``seconds`` (grid set-up, solve
    and observables), the grid ``ny``, ``nz`` and scipy's counters."""
    start = time.perf_counter()
    ch = Channel(angle_deg, h, **params)
    times = np.asarray(times, dtype=float)
    res = solve_ivp(ch.rhs, (times[0], times[-1]), np.zeros(ch.n), method="BDF", t_eval=times,
                    rtol=rtol, atol=atol, jac_sparsity=ch.sparsity())
    if res.status != 0:
        raise RuntimeError(f"scipy BDF failed: {res.message}")
    obs = np.array([ch.observables(res.y[:, j]) for j in range(res.t.size)])
    return {"Vs": obs[:, 0], "Q": obs[:, 1], "seconds": time.perf_counter() - start,
            "ny": ch.ny, "nz": ch.nz, "n": ch.n, "nfev": res.nfev, "njev": res.njev,
            "nlu": res.nlu}


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="the hand-written channel solver")
    ap.add_argument("--angle", type=float, default=28.0)
    ap.add_argument("--h", type=float, default=0.5, help="cell size in d")
    ap.add_argument("--t-end", type=float, default=200.0)
    ap.add_argument("--rtol", type=float, default=1e-4)
    ap.add_argument("--atol", type=float, default=1e-8)
    a = ap.parse_args()
    ts = [t for t in (0, 0.5, 1, 2, 5, 10, 20, 50, 100, 150, 200) if t < a.t_end] + [a.t_end]
    out = solve(a.angle, a.h, ts, a.rtol, a.atol)
    print(f"{out['ny']}x{out['nz']} cells, {out['seconds']:.2f} s, {out['nfev']} RHS, "
          f"{out['njev']} Jacobians, {out['nlu']} LU")
    for t, vs, q in zip(ts, out["Vs"], out["Q"]):
        print(f"t = {t:6g}  Vs = {vs:.6f}  Q = {q:.6f}")
