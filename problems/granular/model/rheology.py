"""The regularised mu(I) rheology and the regularised Coulomb wall, vectorised,
with their exact derivatives (for the analytic Jacobian).  The formulas are
written once, in the compiled kernels of :mod:`problems.granular.model.kernels`;
these functions take numpy arrays (broadcast per face) and call them.

Units: shear rates in ``sqrt(g/d)``, pressure and stress in ``rho_s g d``,
velocity in ``sqrt(g d)``.
"""
from __future__ import annotations

import numpy as np

from . import kernels

#: Newton iterations allowed for the wall-face velocity; the safeguarded
#: iteration converges in a handful, this only bounds a pathological case.
WALL_NEWTON_MAX_ITERS = 100


def _per_face(x, shape) -> np.ndarray:
    """``x`` as a contiguous float array of ``shape`` (what the kernels take)."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=float), shape))


def shear_stress(gn, gt, P, mu_s: float, mu_2: float, I0: float, delta: float):
    """Face-normal shear stress ``tau_n = mu(I) P g_n / |gdot|_r`` and its
    derivatives.

    ``g_n`` and ``g_t`` are the velocity gradient components normal and
    tangential to the face; ``|gdot|_r = sqrt(g_n^2 + g_t^2 + delta^2)`` is the
    regularised shear rate and ``I = |gdot|_r / sqrt(P)`` (P >= 0).

    Returns
    -------
    tau, dtau_dgn, dtau_dgt : ndarray
    """
    gn = np.asarray(gn, dtype=float)
    shape = np.broadcast_shapes(gn.shape, np.shape(gt), np.shape(P))
    out = kernels.face_stress_derivatives(_per_face(gn, shape).ravel(),
                                          _per_face(gt, shape).ravel(),
                                          _per_face(P, shape).ravel(), float(mu_s),
                                          float(mu_2), float(I0), float(delta))
    return tuple(x.reshape(shape) for x in out)


def coulomb_sign(v, eps: float):
    """Regularised ``V/|V| -> V/sqrt(V^2 + eps^2)`` and its derivative."""
    r = np.sqrt(v * v + eps * eps)
    return v / r, eps * eps / r ** 3


def wall_face_velocity(a1, gt, P, c, mu_w: float, eps: float, source,
                       stress_args: tuple, guess=None, with_root_derivatives: bool = False):
    """Velocity at the wall face from the Coulomb flux balance, and the
    resulting outward wall flux with its derivatives
    (:func:`~problems.granular.model.kernels.wall_newton`).

    At each wall face the outward normal gradient is ``g_n = c w + a1`` (``w``
    the unknown wall-face velocity, ``a1`` the part from the cells beside the
    wall) and the balance is

        ``tau_n(g_n, g_t) = -mu_w P sign_eps(w) + source``.

    Its left side increases with ``w`` and its right side decreases, so the
    root is unique; it is found by Newton's method safeguarded by bisection
    inside a bracket.  The result depends on the inputs only (no state is
    kept between calls).

    Parameters
    ----------
    a1, gt, P : ndarray, shape ``(m,)``
    c : float or ndarray, shape ``(m,)``
        ``d g_n / d w`` (> 0), per face on a graded grid.
    source : ndarray or float
        Extra outward wall stress (manufactured solutions only; 0 otherwise).
    stress_args : tuple
        ``(mu_s, mu_2, I0, delta)`` for :func:`shear_stress`.
    guess : ndarray, optional
        Starting point (used where inside the bracket); else the kernel's
        predictor from the inputs.
    with_root_derivatives : bool
        Also return ``dw/da1`` and ``dw/dg_t``.

    Returns
    -------
    w, flux, dflux_da1, dflux_dgt[, dw_da1, dw_dgt] : ndarray, shape ``(m,)``
        ``flux`` is the outward wall stress ``tau_n`` at the root.
    """
    a1 = np.ascontiguousarray(a1, dtype=float)
    shape = a1.shape
    use_guess = guess is not None
    w, flux, d_a1, d_gt, dw_a1, dw_gt, failed = kernels.wall_newton(
        a1, _per_face(gt, shape), _per_face(P, shape), _per_face(c, shape),
        _per_face(source, shape), float(mu_w), float(eps), *(float(x) for x in stress_args),
        _per_face(guess, shape) if use_guess else a1, use_guess, WALL_NEWTON_MAX_ITERS)
    if failed >= 0:
        raise FloatingPointError(f"wall-face velocity: Newton did not converge at face {failed}")
    if with_root_derivatives:
        return w, flux, d_a1, d_gt, dw_a1, dw_gt
    return w, flux, d_a1, d_gt
