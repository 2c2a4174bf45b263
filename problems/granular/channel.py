"""Finite-volume semi-discretisation of the granular channel (SPEC.md).

Cell-centred finite volumes on ``y in [0, W/2]`` (symmetry face at ``y = 0``)
or on ``[-W/2, W/2]``, ``z in [0, H]`` (z down from the free surface).  Each
cell obeys

    dV/dt = sin(theta) + (1/phi) * sum over its faces of (outward stress) * (face length / area)

Faces and their fluxes (outward stress ``tau . n``):

* interior y-faces and z-faces: ``tau_n(g_n, g_t)`` with the normal gradient a
  two-point difference and the tangential gradient the mean of the two cells'
  centred differences (box stencil of width 1);
* bottom faces (``z = H``, no slip): the normal gradient from the wall value
  0 and the two cells above it (second order), tangential gradient 0 (V = 0
  along the bottom);
* side-wall faces: the Coulomb friction ``-mu_w P sign_eps(V_w)``, where the
  wall-face velocity ``V_w`` solves the flux balance ``tau_n = -mu_w P
  sign_eps(V_w)`` with ``g_n = (8 V_w - 9 V_1 + V_2) / (3 dy)``
  (:func:`~problems.granular.rheology.wall_face_velocity`).  The same ``V_w``
  gives the observables at the wall face;
* free surface (``P = 0``) and symmetry faces: zero flux.

Every flux is a pointwise function of two linear stencils of the cell values,
so the Jacobian is assembled exactly by :class:`mol.FluxJacobian`.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from mol import FluxJacobian, Grid2D, SemiDiscreteSystem, SparsityPattern

from .observables import OBSERVABLE_NAMES, selected_observables, wall_observables
from .params import ChannelParams
from . import kernels
from .rheology import shear_stress, wall_face_velocity


class _Rows:
    """Accumulates COO triplets of a sparse operator, one face (row) at a time."""

    def __init__(self, ncols: int) -> None:
        self.ncols = ncols
        self.r: list[np.ndarray] = []
        self.c: list[np.ndarray] = []
        self.v: list[np.ndarray] = []

    def add(self, rows, cols, vals) -> None:
        rows, cols = np.broadcast_arrays(np.asarray(rows), np.asarray(cols))
        self.r.append(rows.ravel())
        self.c.append(cols.ravel())
        self.v.append(np.broadcast_to(np.asarray(vals, dtype=float), rows.shape).ravel())

    def matrix(self, nrows: int) -> sp.csr_matrix:
        m = sp.coo_matrix((np.concatenate(self.v), (np.concatenate(self.r), np.concatenate(self.c))),
                          shape=(nrows, self.ncols)).tocsr()
        m.sum_duplicates()
        return m


class GranularChannel(SemiDiscreteSystem):
    """The semi-discrete channel model ``dV/dt = f(t, V)``.

    Parameters
    ----------
    params : ChannelParams
    body_source : ndarray, shape ``(n,)``, optional
        Extra acceleration added to every cell (manufactured solutions).
    wall_source : ndarray, shape ``(n_wall_faces,)``, optional
        Extra outward wall stress (manufactured solutions).
    """

    observable_names = OBSERVABLE_NAMES

    def __init__(self, params: ChannelParams, body_source=None, wall_source=None,
                 observables=None, ramp=None) -> None:
        self.params = p = params
        self.select_observables(observables)
        half_width = 0.5 * p.width
        ny = p.cells_y * (2 if p.full_channel else 1)
        y_lo = -half_width if p.full_channel else 0.0
        self.grid = g = Grid2D(ny, p.cells_z, y_lo, half_width, 0.0, p.H)
        self.n = g.n
        self.pattern = SparsityPattern.box_stencil(g, 1)
        self._build_operators()
        self._stress_args = (p.mu_s, p.mu_2, p.I0, p.delta)
        self.body = np.zeros(self.n) if body_source is None else np.asarray(body_source, float)
        self.wall_src = (np.zeros(self.n_wall) if wall_source is None
                         else np.asarray(wall_source, float))
        self._gravity = math.sin(p.theta)
        self._w_guess = None
        self.ramp = ramp                 # theta(t), an AngleRamp, or None: constant
        if ramp is not None:
            ramp.attach(self, self.P_face)

    # ------------------------------------------------------------ operators
    def _build_operators(self) -> None:
        p, g = self.params, self.grid
        ny, nz, dy, dz = g.ny, g.nz, g.dy, g.dz
        idx = np.arange(g.n).reshape(nz, ny)          # idx[k, i]
        pcos = p.phi * math.cos(p.theta)
        z = g.z_centres

        # Cell-centred derivatives, used for the tangential gradients.
        dz_op = _Rows(g.n)
        dz_op.add(idx[0], idx[1], 1 / dz)             # top row: one-sided
        dz_op.add(idx[0], idx[0], -1 / dz)
        dz_op.add(idx[1:-1], idx[2:], 0.5 / dz)
        dz_op.add(idx[1:-1], idx[:-2], -0.5 / dz)
        dz_op.add(idx[-1], idx[-2], -1 / (3 * dz))    # bottom row: uses V = 0 at z = H
        dz_op.add(idx[-1], idx[-1], -1 / dz)
        Dz = dz_op.matrix(g.n)

        dy_op = _Rows(g.n)
        dy_op.add(idx[:, 1:-1], idx[:, 2:], 0.5 / dy)
        dy_op.add(idx[:, 1:-1], idx[:, :-2], -0.5 / dy)
        dy_op.add(idx[:, -1], idx[:, -1], 1 / dy)     # wall column: one-sided
        dy_op.add(idx[:, -1], idx[:, -2], -1 / dy)
        if p.full_channel:
            dy_op.add(idx[:, 0], idx[:, 1], 1 / dy)
            dy_op.add(idx[:, 0], idx[:, 0], -1 / dy)
        else:                                          # mirror ghost V(-dy/2) = V(dy/2)
            dy_op.add(idx[:, 0], idx[:, 1], 0.5 / dy)
            dy_op.add(idx[:, 0], idx[:, 0], -0.5 / dy)
        Dy = dy_op.matrix(g.n)
        self.Dy_cell, self.Dz_cell = Dy, Dz

        gn, gt = _Rows(g.n), _Rows(g.n)
        pressure, face = [], 0
        div_r, div_c, div_v = [], [], []

        def new_faces(count):
            nonlocal face
            f = np.arange(face, face + count)
            face += count
            return f

        # interior y-faces between (i, k) and (i+1, k)
        left, right = idx[:, :-1].ravel(), idx[:, 1:].ravel()
        f = new_faces(left.size)
        gn.r += [f, f]; gn.c += [right, left]; gn.v += [np.full(f.size, 1 / dy), np.full(f.size, -1 / dy)]
        tmp = (0.5 * (Dz[left] + Dz[right])).tocoo()
        gt.r.append(f[tmp.row]); gt.c.append(tmp.col); gt.v.append(tmp.data)
        pressure.append(pcos * np.repeat(z, ny - 1))
        div_r += [left, right]; div_c += [f, f]; div_v += [np.full(f.size, 1 / dy), np.full(f.size, -1 / dy)]
        self.sl_yfaces = slice(f[0], f[-1] + 1)

        # interior z-faces between (i, k) and (i, k+1)
        up, down = idx[:-1].ravel(), idx[1:].ravel()
        f = new_faces(up.size)
        gn.r += [f, f]; gn.c += [down, up]; gn.v += [np.full(f.size, 1 / dz), np.full(f.size, -1 / dz)]
        tmp = (0.5 * (Dy[up] + Dy[down])).tocoo()
        gt.r.append(f[tmp.row]); gt.c.append(tmp.col); gt.v.append(tmp.data)
        pressure.append(pcos * np.repeat(g.z_faces[1:-1], ny))
        self.sl_zfaces = slice(f[0], f[-1] + 1)
        div_r += [up, down]; div_c += [f, f]; div_v += [np.full(f.size, 1 / dz), np.full(f.size, -1 / dz)]

        # bottom faces (outward +z), V = 0 on the face: g_n = (8*0 - 9 V1 + V2) / (3 dz)
        c1, c2 = idx[-1], idx[-2]
        f = new_faces(ny)
        gn.r += [f, f]; gn.c += [c1, c2]; gn.v += [np.full(ny, -3 / dz), np.full(ny, 1 / (3 * dz))]
        pressure.append(np.full(ny, pcos * p.H))
        div_r.append(c1); div_c.append(f); div_v.append(np.full(ny, 1 / dz))
        self.sl_bottom = slice(f[0], f[-1] + 1)
        self.sl_interior = slice(0, f[-1] + 1)

        # side-wall faces (outward normal), east first then west (full channel)
        walls = [(idx[:, -1], idx[:, -2])]
        if p.full_channel:
            walls.append((idx[:, 0], idx[:, 1]))
        wall_start = face
        for c1, c2 in walls:
            f = new_faces(nz)
            # a1 = (-9 V1 + V2) / (3 dy): the cells' part of the outward gradient
            gn.r += [f, f]; gn.c += [c1, c2]; gn.v += [np.full(nz, -3 / dy), np.full(nz, 1 / (3 * dy))]
            tmp = Dz[c1].tocoo()
            gt.r.append(f[tmp.row]); gt.c.append(tmp.col); gt.v.append(tmp.data)
            pressure.append(pcos * z)
            div_r.append(c1); div_c.append(f); div_v.append(np.full(nz, 1 / dy))
        self.sl_wall = slice(wall_start, face)
        self.n_wall = face - wall_start
        self.wall_c = 8.0 / (3.0 * dy)

        n_faces = face
        self.Gn = gn.matrix(n_faces)
        self.Gt = gt.matrix(n_faces)
        # The wall rows alone: the observables need only the wall faces.
        self._Gn_wall = self.Gn[self.sl_wall]
        self._Gt_wall = self.Gt[self.sl_wall]
        D = sp.coo_matrix((np.concatenate(div_v), (np.concatenate(div_r), np.concatenate(div_c))),
                          shape=(g.n, n_faces)).tocsr()
        self.D = D / p.phi
        self.P_face = np.concatenate(pressure)
        self._jac = FluxJacobian(self.pattern, self.D, [self.Gn, self.Gt])

    # ---------------------------------------------------------------- model
    def _fluxes(self, u: np.ndarray, with_derivatives: bool):
        gn, gt = self.Gn @ u, self.Gt @ u
        si, sw = self.sl_interior, self.sl_wall
        if with_derivatives or not kernels.AVAILABLE:
            tau, dtn, dtt = shear_stress(gn[si], gt[si], self.P_face[si], *self._stress_args)
        else:
            tau = kernels.face_stress(gn[si], gt[si], self.P_face[si], *self._stress_args)
        w, fw, dfw_a, dfw_t = self._wall_closure(gn[sw], gt[sw])
        self._w_guess = w
        flux = np.concatenate([tau, fw])
        if not with_derivatives:
            return flux, w
        return flux, w, np.concatenate([dtn, dfw_a]), np.concatenate([dtt, dfw_t])

    def rhs(self, t: float, u: np.ndarray) -> np.ndarray:
        """``dV/dt`` in ``sqrt(g d) / sqrt(d/g)``, shape ``(n,)``."""
        if self.ramp is not None:
            self.ramp.apply(self, t)
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        return self._gravity + self.D @ flux + self.body

    def jacobian(self, t: float, u: np.ndarray) -> np.ndarray:
        """Exact ``d rhs / dV`` as CSC values in :attr:`pattern` order."""
        if self.ramp is not None:
            self.ramp.apply(self, t)
        _, _, dgn, dgt = self._fluxes(np.asarray(u, dtype=float), True)
        return self._jac.values([dgn, dgt])

    def wall_velocity(self, u: np.ndarray) -> np.ndarray:
        """Wall-face velocity ``V_w`` of every wall face (east wall first), shape
        ``(n_wall,)``."""
        u = np.asarray(u, dtype=float)
        return self._wall_closure(self._Gn_wall @ u, self._Gt_wall @ u)[0]

    def _wall_closure(self, a1: np.ndarray, gt: np.ndarray):
        """The Coulomb balance at every wall face, from the cells' part of the
        normal gradient ``a1`` and the tangential gradient ``gt`` there:
        ``(w, flux, dflux_da1, dflux_dgt)``, started from the last RHS's root."""
        p = self.params
        return wall_face_velocity(a1, gt, self.P_face[self.sl_wall], self.wall_c, p.mu_w, p.eps,
                                  self.wall_src, self._stress_args, guess=self._w_guess)

    def boundary_forces(self, u: np.ndarray) -> dict:
        """Integrated outward stresses (force per unit length in x, in
        ``rho_s g d^2``): ``wall`` and ``bottom``."""
        g = self.grid
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        bottom = flux[self.sl_bottom].sum() * g.dy
        wall = flux[self.sl_wall].sum() * g.dz
        return {"wall": float(wall), "bottom": float(bottom)}

    def width_averaged_shear(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``<tau_xz>`` averaged over the width on the interior z-faces, with the
        face depths: arrays of shape ``(nz - 1,)`` (stress in rho_s g d)."""
        g = self.grid
        flux, _ = self._fluxes(np.asarray(u, dtype=float), False)
        tz = flux[self.sl_zfaces].reshape(g.nz - 1, g.ny)
        return g.z_faces[1:-1], tz.mean(axis=1)

    def shear_rate_cells(self, u: np.ndarray) -> np.ndarray:
        """``|gdot|`` at cell centres (unregularised), shape ``(nz, ny)``."""
        gy, gz = self.Dy_cell @ u, self.Dz_cell @ u
        return np.hypot(gy, gz).reshape(self.grid.nz, self.grid.ny)

    def select_observables(self, names=None) -> None:
        """Compute only ``names`` (plus ``Vs`` and ``Q``, which every verdict
        needs) at each output; ``None`` computes all of :data:`OBSERVABLE_NAMES`."""
        self.observable_names = selected_observables(names)

    def observables(self, t: float, u: np.ndarray) -> dict:
        if self.ramp is not None:
            self.ramp.apply(self, t)
        return self.observables_from(u, self.wall_velocity(u))

    def observables_from(self, u: np.ndarray, wall: np.ndarray) -> dict:
        """Observables of the cell field ``u`` with wall-face velocities
        ``wall`` (shape ``(n_wall,)``, east wall first)."""
        g = self.grid
        w = np.asarray(wall)[: g.nz]                   # east wall
        V = np.asarray(u).reshape(g.nz, g.ny)
        if g.ny == 1:                                  # the 1-D column
            centre = V[:, 0]
        elif self.params.full_channel:
            m = g.ny // 2                              # centre is the face between m-1 and m
            centre = (-V[:, m - 2] + 9 * V[:, m - 1] + 9 * V[:, m] - V[:, m + 1]) / 16
        else:
            centre = (9 * V[:, 0] - V[:, 1]) / 8       # even extrapolation to y = 0
        want = self.observable_names
        obs = wall_observables(w, g.z_centres, g.dz, self.flow_threshold,
                               with_tail="lambda" in want)
        obs["V_wall"] = w
        obs["V_centre"] = centre
        if "z_front" in want:
            obs["z_front"] = front_depth(self.shear_rate_cells(u), g.z_centres)
        return {k: obs[k] for k in want}

    @property
    def flow_threshold(self) -> float:
        """:attr:`ChannelParams.flow_threshold` (creep level, sqrt(g d))."""
        return self.params.flow_threshold

    def describe(self) -> dict:
        return {"model": "granular channel, mu(I) rheology, Coulomb side walls",
                "params": self.params.describe(),
                "angle_ramp": None if self.ramp is None else self.ramp.describe(), "grid": self.grid.describe(),
                "n": self.n, "nnz": self.pattern.nnz,
                "flow_threshold": self.flow_threshold,
                "front_shear_rate_threshold": FRONT_SHEAR_RATE}


#: Shear rate (in sqrt(g/d)) below which a cell counts as rigid for the
#: flowing/static frontier z_f; far above the creep rate (~delta), far below
#: the flowing rates (> 1e-2 from t = 0.5 on).
FRONT_SHEAR_RATE = 1e-3


def front_depth(shear: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Depth ``z_f(y)`` below which every cell has ``|gdot| < FRONT_SHEAR_RATE``,
    linearly interpolated in ``ln |gdot|`` between the last flowing and the
    first rigid centre (0 where nothing flows; ``z[-1]`` where the bottom row
    still flows).  ``shear`` has shape ``(nz, ny)``; vectorised over columns."""
    nz, ny = shear.shape
    flowing = shear >= FRONT_SHEAR_RATE
    any_flow = flowing.any(axis=0)
    deepest = nz - 1 - np.argmax(flowing[::-1], axis=0)        # last flowing row
    below = np.minimum(deepest + 1, nz - 1)
    cols = np.arange(ny)
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = np.log(shear[deepest, cols])
        s1 = np.log(np.maximum(shear[below, cols], 1e-300))
        frac = np.where(s0 > s1, (s0 - math.log(FRONT_SHEAR_RATE)) / (s0 - s1), 0.0)
    zf = z[deepest] + frac * (z[below] - z[deepest])
    zf = np.where(deepest == nz - 1, z[-1], zf)
    return np.where(any_flow, zf, 0.0)
