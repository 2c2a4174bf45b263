"""Compiled kernels (numba) of the regularised mu(I) rheology and of the
Coulomb wall closure: the one implementation of each formula.  The numpy-facing
functions of :mod:`problems.granular.model.rheology` call these.

* :func:`_viscosity`: ``mu(I)`` and the effective viscosity, the one place
  where the rheology's formula is written;
* :func:`face_stress` / :func:`face_stress_derivatives`: the face shear stress
  without / with its derivatives;
* :func:`wall_newton`: the wall-face velocity from the Coulomb flux balance,
  one safeguarded scalar Newton iteration per wall face.

Where numba cannot be imported (``AVAILABLE`` False) the same functions run as
plain Python (slowly); numba is a dependency, so that is a fallback only.
What these kernels cost in a run: docs/performance.md "Speed".

Units as in :mod:`problems.granular.model.rheology`: shear rates in
``sqrt(g/d)``, pressure and stress in ``rho_s g d``, velocity in ``sqrt(g d)``.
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
    P), ``|gdot|_r = sqrt(gn^2 + t2)``, ``t2 = g_t^2 + delta^2`` and ``a = I0
    sqrt(P)``.  ``mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)`` with ``I =
    |gdot|_r / sqrt(P)``, written as ``mu_s + (mu_2 - mu_s) |gdot|_r / (a +
    |gdot|_r)`` (finite at P = 0)."""
    gr = math.sqrt(gn * gn + t2)
    mu = mu_s + (mu_2 - mu_s) * gr / (a + gr)
    dmu = (mu_2 - mu_s) * a / ((a + gr) * (a + gr))
    m = mu / gr
    return gr, m, (dmu - m) / gr


@njit(cache=True, nogil=True)
def face_stress(gn, gt, P, mu_s, mu_2, I0, delta):
    """``tau_n = mu(I) P g_n / |gdot|_r`` per face (the right-hand side needs
    no derivatives)."""
    tau = np.empty(gn.size)
    d2 = delta * delta
    for j in range(gn.size):
        _, m, _ = _viscosity(gn[j], gt[j] * gt[j] + d2, I0 * math.sqrt(P[j]), mu_s, mu_2)
        tau[j] = P[j] * m * gn[j]
    return tau


@njit(cache=True, nogil=True)
def face_stress_derivatives(gn, gt, P, mu_s, mu_2, I0, delta):
    """``(tau_n, dtau_n/dg_n, dtau_n/dg_t)`` per face."""
    n = gn.size
    tau, dtn, dtt = np.empty(n), np.empty(n), np.empty(n)
    d2 = delta * delta
    for j in range(n):
        g, p = gn[j], P[j]
        gr, m, dm = _viscosity(g, gt[j] * gt[j] + d2, I0 * math.sqrt(p), mu_s, mu_2)
        tau[j] = p * m * g
        dtn[j] = p * (m + dm * g * g / gr)
        dtt[j] = p * dm * g * gt[j] / gr
    return tau, dtn, dtt


@njit(cache=True, nogil=True, inline="always")
def _balance(x, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2):
    """The wall balance ``b(w) = tau_n(c w + a1) + mu_w P sign_eps(w) - source``
    and ``db/dw`` at ``w = x``."""
    gn = cj * x + a1j
    gr, mm, dm = _viscosity(gn, t2, a, mu_s, mu_2)
    r = math.sqrt(x * x + eps * eps)
    g = p * mm * gn + mu_w * p * x / r - src
    dg = cj * p * (mm + dm * gn * gn / gr) + mu_w * p * eps * eps / (r * r * r)
    return g, dg


@njit(cache=True, nogil=True, inline="always")
def _predictor(w0, cj, t2, a, mu_w, mu_s, mu_2):
    """A start for the wall Newton from the inputs alone: the root of the
    sliding wall, ``tau_n = -mu_w P sign(w0)``, with ``mu(I)`` frozen at the
    tangential shear rate, i.e. ``g_n / sqrt(g_n^2 + t2) = -sign(w0) mu_w /
    mu``."""
    gr, m, _ = _viscosity(0.0, t2, a, mu_s, mu_2)
    r = mu_w / (m * gr)
    if r >= 1.0:
        return 0.5 * w0
    gn = gr * r / math.sqrt(1.0 - r * r)
    return w0 - math.copysign(gn, w0) / cj


@njit(cache=True, nogil=True)
def wall_newton(a1, gt, P, c, source, mu_w, eps, mu_s, mu_2, I0, delta, guess, use_guess,
                max_iters):
    """Root ``w`` of ``b(w) = tau_n(c w + a1, gt) + mu_w P w / sqrt(w^2 + eps^2)
    - source = 0`` per face (all arguments but the scalars per face), the
    outward wall flux ``source - mu_w P sign_eps(w)`` there and its
    derivatives (implicit-function theorem).

    ``b`` increases with ``w``, so the root is unique; it is bracketed by 0 and
    ``w0 = -a1 / c`` (where ``g_n = 0``) unless a source pushes it out (the
    bracket is then widened).  The start is ``guess`` when ``use_guess`` and
    inside the bracket, else the friction-limited predictor of
    :func:`_predictor`, else the bracket's midpoint: a function of the inputs
    only, so equal inputs give bit-equal roots.

    Returns ``(w, flux, dflux_da1, dflux_dgt, dw_da1, dw_dgt, j)``: ``j = -1``
    on success, else the first face whose iteration did not converge within
    ``max_iters`` (or could not be bracketed)."""
    m = a1.size
    w, flux = np.empty(m), np.empty(m)
    d_a1, d_gt, dw_a1, dw_gt = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    ulp = 2.220446049250313e-16
    for j in range(m):
        cj, a1j, p, src = c[j], a1[j], P[j], source[j]
        a = I0 * math.sqrt(p)
        t2 = gt[j] * gt[j] + delta * delta
        w0 = -a1j / cj
        lo, hi = min(0.0, w0), max(0.0, w0)
        if src != 0.0:                       # only a source can move the root out
            ok = False
            for _ in range(200):
                glo, _ = _balance(lo, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2)
                ghi, _ = _balance(hi, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2)
                if glo <= 0.0 and ghi >= 0.0:
                    ok = True
                    break
                span = max(hi - lo, 1e-3)
                if glo > 0.0:
                    lo -= span
                if ghi < 0.0:
                    hi += span
            if not ok:
                return w, flux, d_a1, d_gt, dw_a1, dw_gt, j
        x = 0.5 * (lo + hi)
        if use_guess and lo <= guess[j] <= hi:
            x = guess[j]
        else:
            xp = _predictor(w0, cj, t2, a, mu_w, mu_s, mu_2)
            if lo < xp < hi:
                x = xp
        noise = 8.0 * ulp * (p * (mu_2 + mu_w) + abs(src))
        done = False
        for _ in range(max_iters):
            g, dg = _balance(x, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2)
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
            # Converged when the step or the bracket is down to a few ulps, or
            # the balance is zero to the round-off of its terms (near a stuck
            # wall it is so steep that it jumps over zero between neighbouring
            # floating-point values of w, hundreds of ulps apart).
            done = (abs(xn - x) <= 5e-14 * scale or hi - lo <= 5e-14 * scale
                    or abs(g) <= noise)
            x = xn
            if done:
                break
        if not done:
            return w, flux, d_a1, d_gt, dw_a1, dw_gt, j
        # flux and derivatives at the root
        gn = cj * x + a1j
        gr, mm, dm = _viscosity(gn, t2, a, mu_s, mu_2)
        dtn = p * (mm + dm * gn * gn / gr)
        dtt = p * dm * gn * gt[j] / gr
        r = math.sqrt(x * x + eps * eps)
        dfric = mu_w * p * eps * eps / (r * r * r)        # d(mu_w P sign_eps)/dw
        dg_dw = cj * dtn + dfric
        w[j] = x
        flux[j] = src - mu_w * p * x / r
        d_a1[j] = dfric * dtn / dg_dw
        d_gt[j] = dfric * dtt / dg_dw
        dw_a1[j] = -dtn / dg_dw
        dw_gt[j] = -dtt / dg_dw
    return w, flux, d_a1, d_gt, dw_a1, dw_gt, -1
