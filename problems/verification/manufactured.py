"""A manufactured steady solution of the channel model (known answer 4).

``V_m(y, z) = A (1 - z/H) (1 + B cos(pi y / W))`` on the half channel: even in
``y`` (symmetry holds), zero at the bottom, with a shear rate bounded away from
zero so the solution is smooth where the rheology is.  The body source and the
wall-stress source that make it an exact steady state are computed from the
exact stresses, with no finite differences to pollute the order study.

The body source of each cell is the exact *cell average* of the divergence,
i.e. the exact outward stress integrated over the cell's faces (divergence
theorem, Gauss-Legendre on each face), divided by the cell area.  Point values
would not do: the rheology makes the stress behave like ``z^(3/2)`` at the free
surface (``I ~ 1/sqrt(P)``), and the point value of its divergence in the top
row differs from the cell average by ``O(sqrt(dz))``.
"""
from __future__ import annotations

import math

import numpy as np

from problems.granular.model.channel import GranularChannel
from problems.granular.model.params import ChannelParams
from problems.granular.model.rheology import coulomb_sign, shear_stress

AMPLITUDE = 1.0
MODULATION = 0.5
_GAUSS_POINTS = 24


class ManufacturedSolution:
    """Exact field, its stresses and the sources for ``params`` (half channel)."""

    def __init__(self, params: ChannelParams) -> None:
        if params.full_channel:
            raise ValueError("the manufactured solution is set on the half channel")
        self.p = params
        self.W, self.H = params.width, params.H
        self._pcos = params.phi * math.cos(params.theta)

    def velocity(self, y, z):
        return AMPLITUDE * (1 - z / self.H) * (1 + MODULATION * np.cos(np.pi * y / self.W))

    def _gradient(self, y, z):
        k = np.pi / self.W
        vy = -AMPLITUDE * (1 - z / self.H) * MODULATION * k * np.sin(k * y)
        vz = -AMPLITUDE / self.H * (1 + MODULATION * np.cos(k * y))
        return vy, vz

    def stresses(self, y, z):
        """``(tau_xy, tau_xz)`` of the exact field."""
        p = self.p
        vy, vz = self._gradient(y, z)
        P = self._pcos * z
        args = (p.mu_s, p.mu_2, p.I0, p.delta)
        return shear_stress(vy, vz, P, *args)[0], shear_stress(vz, vy, P, *args)[0]

    def cell_average_divergence(self, grid):
        """Exact cell averages of ``div tau``, shape ``(nz, ny)``: outward
        stresses integrated over each cell's four faces."""
        x, wq = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
        yf, zf = grid.y_faces, grid.z_faces
        # points along each cell's z-extent and y-extent
        hy, hz = grid.y_widths, grid.z_widths
        zq = 0.5 * (zf[:-1, None] + zf[1:, None]) + 0.5 * hz[:, None] * x[None, :]   # (nz, q)
        yq = 0.5 * (yf[:-1, None] + yf[1:, None]) + 0.5 * hy[:, None] * x[None, :]   # (ny, q)
        # y-faces: integral over z of tau_xy at each face y
        txy = self.stresses(yf[None, :, None], zq[:, None, :])[0]              # (nz, ny+1, q)
        fy = 0.5 * hz[:, None] * np.einsum("kiq,q->ki", txy, wq)
        # z-faces: integral over y of tau_xz at each face z (zero at z = 0, P = 0)
        zface = np.maximum(zf, 1e-300)
        txz = self.stresses(yq[None, :, :], zface[:, None, None])[1]            # (nz+1, ny, q)
        fz = 0.5 * hy[None, :] * np.einsum("kiq,q->ki", txz, wq)
        fz[0] = 0.0
        net = (fy[:, 1:] - fy[:, :-1]) + (fz[1:] - fz[:-1])
        return net / np.outer(hz, hy)

    def system(self) -> GranularChannel:
        """The channel with the sources that make ``velocity`` its steady state."""
        base = GranularChannel(self.p)
        g = base.grid
        div = self.cell_average_divergence(g)
        body = -(math.sin(self.p.theta) + div / self.p.phi).ravel()
        zw = g.z_centres
        tau_wall = self.stresses(np.full(zw.shape, 0.5 * self.W), zw)[0]
        v_wall = self.velocity(0.5 * self.W, zw)
        s, _ = coulomb_sign(v_wall, self.p.eps)
        wall = tau_wall + self.p.mu_w * self._pcos * zw * s
        return GranularChannel(self.p, body_source=body, wall_source=wall)
