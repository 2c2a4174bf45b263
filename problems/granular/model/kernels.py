"""Compiled kernels of the right-hand side (numba): the wall-face Newton
iteration, one scalar loop per wall face instead of a dozen numpy operations
per iteration on short arrays, and the face stress without derivatives.

It solves the same safeguarded Newton iteration as the numpy path in
:func:`problems.granular.model.rheology.wall_face_velocity` (same bracket, same
steps, same stopping tests), for the case without a manufactured wall source.
On the default grid it is what the right-hand side spent most of its time in
(0.5 s of a 1.3 s run; see docs/performance.md "Speed").  ``AVAILABLE`` is False where
numba cannot be imported; the numpy path is then used.

Units as in :mod:`problems.granular.model.rheology`.
"""
from __future__ import annotations

import math

import numpy as np

try:
    from numba import njit
    AVAILABLE = True
except ImportError:                       # pragma: no cover - numba is a dependency
    AVAILABLE = False

    def njit(*args, **kwargs):
        return lambda f: f


@njit(cache=True, nogil=True, inline="always")
def _viscosity(gn, t2, a, mu_s, mu_2):
    """``(|gdot|_r, m, dm/d|gdot|_r)`` with ``m = mu(I) / |gdot|_r`` (per unit
    P), ``t2 = g_t^2 + delta^2`` and ``a = I0 sqrt(P)``."""
    gr = math.sqrt(gn * gn + t2)
    mu = mu_s + (mu_2 - mu_s) * gr / (a + gr)
    dmu = (mu_2 - mu_s) * a / ((a + gr) * (a + gr))
    m = mu / gr
    return gr, m, (dmu - m) / gr


@njit(cache=True, nogil=True)
def wall_newton(a1, gt, P, c, mu_w, eps, mu_s, mu_2, I0, delta, guess, use_guess, max_iters):
    """Root ``w`` of ``tau_n(c w + a1, gt) + mu_w P w / sqrt(w^2 + eps^2) = 0``
    per face (``c`` per face too), the outward wall flux ``-mu_w P sign_eps(w)`` there and its
    derivatives in ``a1`` and ``gt`` (implicit-function theorem).  Returns
    ``(w, flux, dflux_da1, dflux_dgt, j)``: ``j = -1`` on success, else the
    first face whose iteration did not converge within ``max_iters``."""
    m = a1.size
    w = np.empty(m)
    flux = np.empty(m)
    d_a1 = np.empty(m)
    d_gt = np.empty(m)
    ulp = 2.220446049250313e-16
    for j in range(m):
        cj = c[j]
        w0 = -a1[j] / cj
        lo = min(0.0, w0)
        hi = max(0.0, w0)
        x = 0.5 * (lo + hi)
        if use_guess and lo <= guess[j] <= hi:
            x = guess[j]
        p = P[j]
        a = I0 * math.sqrt(p)
        t2 = gt[j] * gt[j] + delta * delta
        noise = 8.0 * ulp * p * (mu_2 + mu_w)
        done = False
        for _ in range(max_iters):
            gn = cj * x + a1[j]
            gr, mm, dm = _viscosity(gn, t2, a, mu_s, mu_2)
            r = math.sqrt(x * x + eps * eps)
            g = p * mm * gn + mu_w * p * x / r
            dg = cj * p * (mm + dm * gn * gn / gr) + mu_w * p * eps * eps / (r * r * r)
            if g < 0.0:
                lo = x
            else:
                hi = x
            if g == 0.0:
                xn = x
            else:
                xn = x - g / dg
                if not (lo <= xn <= hi):
                    xn = 0.5 * (lo + hi)
            scale = abs(xn) + eps
            done = (abs(xn - x) <= 5e-14 * scale or hi - lo <= 5e-14 * scale
                    or abs(g) <= noise)
            x = xn
            if done:
                break
        if not done:
            return w, flux, d_a1, d_gt, j
        # flux and derivatives at the root
        gn = cj * x + a1[j]
        gr, mm, dm = _viscosity(gn, t2, a, mu_s, mu_2)
        dtn = p * (mm + dm * gn * gn / gr)
        dtt = p * dm * gn * gt[j] / gr
        r = math.sqrt(x * x + eps * eps)
        dfric = mu_w * p * eps * eps / (r * r * r)        # d(mu_w P sign_eps)/dw
        dg_dw = cj * dtn + dfric
        w[j] = x
        flux[j] = -mu_w * p * x / r
        d_a1[j] = dfric * dtn / dg_dw
        d_gt[j] = dfric * dtt / dg_dw
    return w, flux, d_a1, d_gt, -1


@njit(cache=True, nogil=True)
def face_stress(gn, gt, P, mu_s, mu_2, I0, delta):
    """``tau_n = mu(I) P g_n / |gdot|_r`` per face, as
    :func:`~problems.granular.model.rheology.shear_stress` without its derivatives
    (the right-hand side needs none)."""
    tau = np.empty(gn.size)
    d2 = delta * delta
    for j in range(gn.size):
        _, m, _ = _viscosity(gn[j], gt[j] * gt[j] + d2, I0 * math.sqrt(P[j]), mu_s, mu_2)
        tau[j] = P[j] * m * gn[j]
    return tau
