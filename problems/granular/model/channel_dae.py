"""The channel as a semi-explicit index-1 DAE: the wall-face velocities are
unknowns of their own.

Unknowns ``y = [V, w]``: the ``n_cells`` cell velocities (differential, in the
order of :class:`~problems.granular.model.channel.GranularChannel`) followed by the
``n_wall`` wall-face velocities (algebraic; east wall first, then the west wall
of a full channel, each top to bottom).  The equations are

    dV/dt = sin(theta) + D F(V, w) + body        (cells)
        0 = w - W(V)                              (wall faces)

where the wall faces' flux in ``F`` is the Coulomb friction
``source - mu_w P sign_eps(w)`` and ``W(V)`` is the root of the flux balance
at the wall face,

    b(w; V) = tau_n(a1(V) + c w, g_t(V)) + mu_w P sign_eps(w) - source = 0,

(the bulk shear stress through the face, from the wall-face and cell values,
equals the friction), found per face by the ODE form's safeguarded Newton
(:func:`~problems.granular.model.rheology.wall_face_velocity`).  ``db/dw =
c dtau/dg_n + mu_w P dsign/dw > 0``, so the root is unique, the zero set of
``w - W(V)`` is that of the balances, and the DAE has index 1.

Why the solved form and not ``0 = b``: ``b`` is the sum of two sigmoids in
``w``, the Coulomb sign (width ``eps``) and, at a face on the yield front
(``g_n`` and ``g_t`` of the order of ``delta``), the regularised yield
(width about ``delta / c``); there ``db/dw`` runs from 4e5 to 1.2e7 (in units
of ``mu_w P`` per velocity) within 3e-7 of the root.  IDA's modified Newton has
no line search: with the iteration matrix taken on the steep side the
corrections are small while ``b`` is not, steps are accepted off the
constraint (``|b| / (mu_w P)`` up to 0.29), and from there the corrector
cycles about the root until the step size underflows.  ``w - W(V)`` is linear
in ``w`` and has bounded derivatives in ``V`` (``dW/da1`` lies in
``[-1/c, 0]``), so the corrector converges as on the ODE form.  The balance
itself remains available (``constraint="balance"``) and is what
:meth:`GranularChannelDAE.constraint_residual` reports.

The Jacobian is assembled exactly by :class:`mol.FluxJacobian` on extended
operators: the wall faces' normal gradient gets a ``c`` on the ``w`` column, a
selection operator carries ``w`` itself, and the algebraic rows are extra
"faces" whose divergence is the identity onto the ``w`` unknowns.  ``dW/dV``
follows from the implicit function theorem at the root.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from mol import FluxJacobian, SemiDiscreteSystem, SparsityPattern

from . import kernels
from .channel import GranularChannel
from .params import ChannelParams
from .rheology import coulomb_sign, shear_stress, wall_face_velocity

#: The algebraic equations GranularChannelDAE can be given (module docstring).
CONSTRAINTS = ("closure", "balance")


class GranularChannelDAE(SemiDiscreteSystem):
    """The channel model as ``M y' = f(t, y)`` with ``M = diag(1 on cells, 0 on
    wall faces)``; see the module docstring.  Same parameters as
    :class:`GranularChannel`, whose operators it reuses; ``constraint`` is
    the algebraic equation, ``"closure"`` (``0 = w - W(V)``, the default) or
    ``"balance"`` (``0 = b(w; V)``, which IDA's corrector does not get through
    on the yield front: module docstring).  In the solved form IDA goes
    through the onset on the default grid at the seven angles of the paper
    at every rtol from 1e-4 to 1e-8, in as many steps as on the ODE form
    (docs/numerics.md "DAE form")."""

    def __init__(self, params: ChannelParams, body_source=None, wall_source=None,
                 observables=None, theta=None, constraint: str = "closure") -> None:
        if constraint not in CONSTRAINTS:
            raise ValueError(f"constraint must be one of {', '.join(CONSTRAINTS)}, "
                             f"got {constraint!r}")
        self.constraint = constraint
        self.ode = ode = GranularChannel(params, body_source, wall_source, observables, theta)
        self.params = params
        self.grid = ode.grid
        self.n_cells, self.n_wall = ode.n, ode.n_wall
        self.n = ode.n + ode.n_wall
        self.algebraic_mask = np.zeros(self.n, dtype=bool)
        self.algebraic_mask[ode.n:] = True
        self._build_operators()

    # ------------------------------------------------------------ operators
    def _build_operators(self) -> None:
        ode, nc, nw = self.ode, self.n_cells, self.n_wall
        n_faces = ode.Gn.shape[0]
        wall_faces = np.arange(n_faces)[ode.sl_wall]
        w_cols = nc + np.arange(nw)
        select = sp.csr_matrix((np.ones(nw), (wall_faces, np.arange(nw))), shape=(n_faces, nw))
        zero = sp.csr_matrix((n_faces, nw))
        gn = sp.hstack([ode.Gn, select @ sp.diags(ode.wall_c)]).tocsr()     # wall: a1 + c w
        gt = sp.hstack([ode.Gt, zero]).tocsr()
        sw = sp.csr_matrix((np.ones(nw), (wall_faces, w_cols)), shape=(n_faces, self.n))
        self.Gn, self.Gt, self.Sw = gn, gt, sw
        # Faces, then the balances as nw extra "faces" mapped onto the w rows.
        stack = lambda m: sp.vstack([m, m[wall_faces]]).tocsr()  # noqa: E731
        div = sp.bmat([[ode.D * 1.0, None], [None, sp.identity(nw)]]).tocsr()
        ops = [stack(gn), stack(gt), stack(sw)]
        structure = abs(div) @ (abs(ops[0]) + abs(ops[1]) + abs(ops[2])) + sp.identity(self.n)
        structure = structure.tocoo()
        self.pattern = SparsityPattern.from_coo(self.n, structure.row, structure.col)
        self._jac = FluxJacobian(self.pattern, div, ops)
        self._wall_faces = wall_faces
        self._n_faces = n_faces

    def split(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(V, w)`` views of a state."""
        y = np.asarray(y, dtype=float)
        return y[: self.n_cells], y[self.n_cells:]

    # ---------------------------------------------------------------- model
    def _residual_terms(self, y: np.ndarray):
        """What the residual needs, without derivatives (as the ODE form's
        right-hand side: the compiled face stress on the interior faces):
        ``(tau_i, flux_w, balance)``, ``balance`` only with
        ``constraint="balance"`` (else None)."""
        ode, p = self.ode, self.params
        si, sw = ode.sl_interior, ode.sl_wall
        P = ode.P_face
        gn, gt = self.Gn @ y, self.Gt @ y
        tau_i = kernels.face_stress(gn[si], gt[si], P[si], *ode._stress_args)
        friction = p.mu_w * P[sw] * coulomb_sign(self.split(y)[1], p.eps)[0]
        balance = None
        if self.constraint == "balance":
            tau_w = kernels.face_stress(gn[sw], gt[sw], P[sw], *ode._stress_args)
            balance = tau_w + friction - ode.wall_src
        return tau_i, ode.wall_src - friction, balance

    def _terms(self, y: np.ndarray):
        """The face stresses with their derivatives, for the Jacobian and the
        constraint residual."""
        ode, p = self.ode, self.params
        V, w = self.split(y)
        gn, gt = self.Gn @ y, self.Gt @ y
        si, sw = ode.sl_interior, ode.sl_wall
        P = ode.P_face
        tau_i, dtn_i, dtt_i = shear_stress(gn[si], gt[si], P[si], *ode._stress_args)
        tau_w, dtn_w, dtt_w = shear_stress(gn[sw], gt[sw], P[sw], *ode._stress_args)
        s, ds = coulomb_sign(w, p.eps)
        friction = p.mu_w * P[sw]
        flux_w = ode.wall_src - friction * s
        balance = tau_w + friction * s - ode.wall_src
        return (tau_i, dtn_i, dtt_i), (tau_w, dtn_w, dtt_w), (flux_w, balance, friction * ds)

    def _closure(self, y: np.ndarray):
        """``W(V)``, the root of the balances for the cells of ``y`` (the
        Newton iteration started from ``y``'s own ``w``), and its
        derivatives ``dW/da1`` and ``dW/dg_t``: arrays of shape ``(n_wall,)``
        (velocity; velocity per shear rate)."""
        ode, p = self.ode, self.params
        V, w = self.split(y)
        a1, gt = ode._Gn_wall @ V, ode._Gt_wall @ V
        P, c = ode.P_face[ode.sl_wall], ode.wall_c
        W, _, _, _, dW_da1, dW_dgt = wall_face_velocity(
            a1, gt, P, c, p.mu_w, p.eps, ode.wall_src, ode._stress_args, guess=w,
            with_root_derivatives=True)
        return W, dW_da1, dW_dgt

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Cells: ``dV/dt`` (``sqrt(g d) / sqrt(d/g)``); wall faces: ``w -
        W(V)`` (velocity, ``sqrt(g d)``), or with ``constraint="balance"``
        the flux balance residual (stress, ``rho_s g d``).  Shape ``(n,)``."""
        self._follow(t)
        tau_i, flux_w, balance = self._residual_terms(y)
        cells = self.ode.gravity + self.ode.D @ np.concatenate([tau_i, flux_w]) + self.ode.body
        if self.constraint == "closure":
            return np.concatenate([cells, self.split(y)[1] - self._closure(y)[0]])
        return np.concatenate([cells, balance])

    def jacobian(self, t: float, y: np.ndarray) -> np.ndarray:
        """Exact ``d rhs / dy`` as CSC values in :attr:`pattern` order."""
        self._follow(t)
        (_, dtn_i, dtt_i), (_, dtn_w, dtt_w), (_, _, dfric) = self._terms(y)
        n_int = dtn_i.size
        zeros_i, zeros_w = np.zeros(n_int), np.zeros(self.n_wall)
        if self.constraint == "closure":
            # d(w - W(a1, g_t))/dy on the extra faces, whose g_n row is a1 + c w
            _, dW_da1, dW_dgt = self._closure(y)
            alg_gn, alg_gt, alg_sw = -dW_da1, -dW_dgt, 1.0 + self.ode.wall_c * dW_da1
        else:
            alg_gn, alg_gt, alg_sw = dtn_w, dtt_w, dfric
        d_gn = np.concatenate([dtn_i, zeros_w, alg_gn])
        d_gt = np.concatenate([dtt_i, zeros_w, alg_gt])
        d_sw = np.concatenate([zeros_i, -dfric, alg_sw])
        return self._jac.values([d_gn, d_gt, d_sw])

    def _follow(self, t: float) -> None:
        self.ode.follow(t)

    # ------------------------------------------------------- consistency
    def constraint_residual(self, y: np.ndarray) -> np.ndarray:
        """The wall flux balances divided by their scale ``mu_w P`` (so 1e-6
        means the friction is matched to one part in a million), shape
        ``(n_wall,)``."""
        _, _, (_, balance, _) = self._terms(y)
        P = self.ode.P_face[self.ode.sl_wall]
        return balance / (self.params.mu_w * P)

    def consistent_state(self, V: np.ndarray) -> np.ndarray:
        """``[V, w(V)]`` with ``w`` solving the balances (the ODE form's
        closure): a consistent initial state for any cell field ``V``."""
        V = np.asarray(V, dtype=float)
        return np.concatenate([V, self.ode.wall_velocity(V)])

    def initial_state(self) -> np.ndarray:
        """Rest, ``V = 0`` and ``w = 0``: consistent (every balance is 0 = 0)."""
        return np.zeros(self.n)

    # -------------------------------------------------------- observables
    @property
    def observable_names(self) -> tuple[str, ...]:
        return self.ode.observable_names

    def select_observables(self, names=None) -> None:
        self.ode.select_observables(names)

    def observables(self, t: float, y: np.ndarray) -> dict:
        self._follow(t)
        V, w = self.split(y)
        return self.ode.observables_from(V, w)

    @property
    def flow_threshold(self) -> float:
        return self.ode.flow_threshold

    def describe(self) -> dict:
        out = self.ode.describe()
        out.update(model=out["model"] + "; DAE form (wall-face velocities algebraic)",
                   n=self.n, nnz=self.pattern.nnz, n_algebraic=self.n_wall,
                   constraint=self.constraint)
        return out
