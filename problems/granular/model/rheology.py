"""The regularised mu(I) rheology and the regularised Coulomb wall, pointwise
and vectorised, with their exact derivatives (for the analytic Jacobian).

Units: shear rates in ``sqrt(g/d)``, pressure and stress in ``rho_s g d``,
velocity in ``sqrt(g d)``.
"""
from __future__ import annotations

import numpy as np

from . import kernels

#: Newton iterations allowed for the wall-face velocity; the safeguarded
#: iteration converges in a handful, this only bounds a pathological case.
WALL_NEWTON_MAX_ITERS = 100


def mu_of_I(I, mu_s: float, mu_2: float, I0: float):
    """``mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)``."""
    I = np.asarray(I, dtype=float)
    return mu_s + (mu_2 - mu_s) * I / (I0 + I)


def shear_stress(gn, gt, P, mu_s: float, mu_2: float, I0: float, delta: float):
    """Face-normal shear stress ``tau_n = mu(I) P g_n / |gdot|_r`` and its
    derivatives.

    ``g_n`` and ``g_t`` are the velocity gradient components normal and
    tangential to the face; ``|gdot|_r = sqrt(g_n^2 + g_t^2 + delta^2)`` is the
    regularised shear rate and ``I = |gdot|_r / sqrt(P)`` (P > 0).

    Returns
    -------
    tau, dtau_dgn, dtau_dgt : ndarray
    """
    gr = np.sqrt(gn * gn + gt * gt + delta * delta)
    a = I0 * np.sqrt(P)
    mu = mu_s + (mu_2 - mu_s) * gr / (a + gr)
    dmu = (mu_2 - mu_s) * a / (a + gr) ** 2          # d mu / d |gdot|_r
    m = mu / gr                                       # effective viscosity / P
    dm = (dmu - m) / gr                               # d m / d |gdot|_r
    tau = P * m * gn
    dtau_dgn = P * (m + dm * gn * gn / gr)
    dtau_dgt = P * dm * gn * gt / gr
    return tau, dtau_dgn, dtau_dgt


def coulomb_sign(v, eps: float):
    """Regularised ``V/|V| -> V/sqrt(V^2 + eps^2)`` and its derivative."""
    r = np.sqrt(v * v + eps * eps)
    return v / r, eps * eps / r ** 3


def wall_face_velocity(a1, gt, P, c: float, mu_w: float, eps: float, source,
                       stress_args: tuple, guess=None, compiled: bool = True):
    """Velocity at the wall face from the Coulomb flux balance, and the
    resulting outward wall flux with its derivatives.

    At each wall face the outward normal gradient is ``g_n = c w + a1`` (``w``
    the unknown wall-face velocity, ``a1`` the part from the cells beside the
    wall) and the balance is

        ``tau_n(g_n, g_t) = -mu_w P sign_eps(w) + source``.

    Its left side increases with ``w`` and its right side decreases, so the
    root is unique; it is found by Newton's method safeguarded by bisection
    inside a bracket.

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
        Starting point (e.g. the previous solution); used when inside the bracket.
    compiled : bool
        Use the numba kernel (:mod:`~problems.granular.model.kernels`) when
        there is no source; ``False`` forces the numpy iteration.

    Returns
    -------
    w, flux, dflux_da1, dflux_dgt : ndarray, shape ``(m,)``
        ``flux`` is the outward wall stress ``tau_n`` at the root.
    """
    a1 = np.asarray(a1, dtype=float)
    gt = np.broadcast_to(np.asarray(gt, dtype=float), a1.shape)
    P = np.broadcast_to(np.asarray(P, dtype=float), a1.shape)
    c = np.ascontiguousarray(np.broadcast_to(np.asarray(c, dtype=float), a1.shape))
    source = np.broadcast_to(np.asarray(source, dtype=float), a1.shape)
    if compiled and kernels.AVAILABLE and not np.any(source):
        w, flux, d_a1, d_gt, failed = kernels.wall_newton(
            a1, np.ascontiguousarray(gt), np.ascontiguousarray(P), c, float(mu_w),
            float(eps), *(float(x) for x in stress_args),
            a1 if guess is None else np.asarray(guess, dtype=float), guess is not None,
            WALL_NEWTON_MAX_ITERS)
        if failed >= 0:
            raise FloatingPointError("wall-face velocity: Newton did not converge")
        return w, flux, d_a1, d_gt

    def balance(w, idx):
        tau, dtn, _ = shear_stress(c[idx] * w + a1[idx], gt[idx], P[idx], *stress_args)
        s, ds = coulomb_sign(w, eps)
        return tau + mu_w * P[idx] * s - source[idx], c[idx] * dtn + mu_w * P[idx] * ds

    # Bracket: w0 makes g_n = 0.  With no source the root lies between 0 and w0
    # (g(0) and g(w0) have opposite signs by construction); only a source can
    # push it outside, so only then is the bracket checked and widened.
    w0 = -a1 / c
    lo, hi = np.minimum(0.0, w0), np.maximum(0.0, w0)
    if np.any(source != 0):
        all_idx = np.arange(a1.size)
        for _ in range(200):
            glo, _ = balance(lo, all_idx)
            ghi, _ = balance(hi, all_idx)
            bad_lo, bad_hi = glo > 0, ghi < 0
            if not (bad_lo.any() or bad_hi.any()):
                break
            span = np.maximum(hi - lo, 1e-3)
            lo = np.where(bad_lo, lo - span, lo)
            hi = np.where(bad_hi, hi + span, hi)
        else:
            raise FloatingPointError("wall-face velocity: no bracket for the Coulomb balance")

    w = 0.5 * (lo + hi)
    if guess is not None:
        inside = (guess >= lo) & (guess <= hi)
        w = np.where(inside, guess, w)
    active = np.arange(a1.size)
    for _ in range(WALL_NEWTON_MAX_ITERS):
        wa = w[active]
        g, dg = balance(wa, active)
        neg = g < 0
        lo[active] = np.where(neg, wa, lo[active])
        hi[active] = np.where(neg, hi[active], wa)
        w_new = wa - g / dg
        inside = (w_new >= lo[active]) & (w_new <= hi[active])
        w_new = np.where(inside, w_new, 0.5 * (lo[active] + hi[active]))
        w_new = np.where(g == 0, wa, w_new)
        w[active] = w_new
        scale = np.abs(w_new) + eps
        # Converged when the step or the bracket is down to a few ulps, or the
        # balance is zero to the round-off of its terms (near a stuck wall the
        # balance is so steep that it jumps over zero between neighbouring
        # floating-point values of w, hundreds of ulps apart).
        noise = 8 * np.finfo(float).eps * (P[active] * (stress_args[1] + mu_w) + np.abs(source[active]))
        done = ((np.abs(w_new - wa) <= 5e-14 * scale) | (hi[active] - lo[active] <= 5e-14 * scale)
                | (np.abs(g) <= noise))
        active = active[~done]
        if active.size == 0:
            break
    else:
        raise FloatingPointError("wall-face velocity: Newton did not converge")
    return _wall_flux(w, a1, gt, P, c, mu_w, eps, source, stress_args)


def _wall_flux(w, a1, gt, P, c, mu_w, eps, source, stress_args):
    """The outward wall flux at the root ``w`` and its derivatives (implicit
    function theorem)."""
    tau, dtn, dtt = shear_stress(c * w + a1, gt, P, *stress_args)
    s, ds = coulomb_sign(w, eps)
    dg_dw = c * dtn + mu_w * P * ds
    dw_da1 = -dtn / dg_dw
    dw_dgt = -dtt / dg_dw
    flux = source - mu_w * P * s
    dflux_dw = -mu_w * P * ds
    return w, flux, dflux_dw * dw_da1, dflux_dw * dw_dgt
