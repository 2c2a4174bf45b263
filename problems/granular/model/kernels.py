"""Compiled kernels of the regularised mu(I) rheology and of the Coulomb wall
closure: the one implementation of each formula, in
``problems/granular/model/_kernels.pyx`` (Cython, compiled when the package is
installed).  The numpy-facing functions of
:mod:`problems.granular.model.rheology` call these.

* ``mu(I)`` and the effective viscosity (the loops' common inline part):
  ``|gdot|_r = sqrt(g_n^2 + g_t^2 + delta^2)``, ``a = I0 sqrt(P)``,
  ``mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)`` with ``I = |gdot|_r /
  sqrt(P)``, written as ``mu_s + (mu_2 - mu_s) |gdot|_r / (a + |gdot|_r)``
  (finite at P = 0);
* :func:`face_stress` / :func:`face_stress_derivatives`: the face shear stress
  without / with its derivatives;
* :func:`wall_newton`: the wall-face velocity from the Coulomb flux balance,
  one safeguarded scalar Newton iteration per wall face.

Every argument per face is a one-dimensional float64 array (any stride; the
results are new contiguous arrays).  What these kernels cost in a run:
docs/performance.md "Speed".

Units as in :mod:`problems.granular.model.rheology`: shear rates in
``sqrt(g/d)``, pressure and stress in ``rho_s g d``, velocity in ``sqrt(g d)``.
"""
from __future__ import annotations

try:
    from . import _kernels
except ImportError as exc:  # pragma: no cover - a source tree that was not installed
    raise ImportError(
        "the compiled kernels (problems/granular/model/_kernels.pyx) are not built: "
        "install the package (pip install -e .), which compiles them") from exc

__all__ = ["face_stress", "face_stress_derivatives", "wall_newton", "channel_rhs"]


def face_stress(gn, gt, P, mu_s, mu_2, I0, delta):
    """``tau_n = mu(I) P g_n / |gdot|_r`` per face (the right-hand side needs
    no derivatives)."""
    return _kernels.face_stress(gn, gt, P, mu_s, mu_2, I0, delta)


def face_stress_derivatives(gn, gt, P, mu_s, mu_2, I0, delta):
    """``(tau_n, dtau_n/dg_n, dtau_n/dg_t)`` per face."""
    return _kernels.face_stress_derivatives(gn, gt, P, mu_s, mu_2, I0, delta)


def wall_newton(a1, gt, P, c, source, mu_w, eps, mu_s, mu_2, I0, delta, guess, use_guess,
                max_iters):
    """Root ``w`` of ``b(w) = tau_n(c w + a1, gt) + mu_w P w / sqrt(w^2 + eps^2)
    - source = 0`` per face (all arguments but the scalars per face), the
    outward wall flux ``source - mu_w P sign_eps(w)`` there and its
    derivatives (implicit-function theorem).

    ``b`` increases with ``w``, so the root is unique; it is bracketed by 0 and
    ``w0 = -a1 / c`` (where ``g_n = 0``) unless a source pushes it out (the
    bracket is then widened).  The start is ``guess`` when ``use_guess`` and
    inside the bracket, else a friction-limited predictor (the sliding wall's
    root ``tau_n = -mu_w P sign(w0)`` with ``mu(I)`` frozen at the tangential
    shear rate), else the bracket's midpoint: a function of the inputs only,
    so equal inputs give bit-equal roots.  Newton steps that leave the bracket
    are replaced by bisection.

    Returns ``(w, flux, dflux_da1, dflux_dgt, dw_da1, dw_dgt, j)``: ``j = -1``
    on success, else the first face whose iteration did not converge within
    ``max_iters`` (or could not be bracketed); the entries from face ``j``
    on are then undefined."""
    return _kernels.wall_newton(a1, gt, P, c, source, mu_w, eps, mu_s, mu_2, I0, delta,
                                guess, use_guess, max_iters)


def channel_rhs(u, gn_csr, gt_csr, d_csr, P, n_interior, c, source, mu_w, eps, mu_s, mu_2,
                I0, delta, max_iters, gravity, body, out):
    """The channel's right-hand side ``gravity + D @ flux + body`` in one
    compiled pass into ``out`` (the same arithmetic in the same order as that
    numpy reading, so bit-equal): ``g_n = Gn u`` and ``g_t = Gt u`` per face,
    :func:`face_stress` on the first ``n_interior`` faces, :func:`wall_newton`
    (no start) on the others, then the divergence ``D``.  ``*_csr``:
    ``(indptr, indices, data)`` of CSR matrices with int32 indices.  Returns
    -1, or the first wall face whose Newton did not converge."""
    return _kernels.channel_rhs(u, gn_csr, gt_csr, d_csr, P, n_interior, c, source, mu_w, eps,
                                mu_s, mu_2, I0, delta, max_iters, gravity, body, out)


def channel_flux_derivatives(u, gn_csr, gt_csr, P, n_interior, c, source, mu_w, eps, mu_s,
                             mu_2, I0, delta, max_iters, dgn, dgt):
    """The derivatives of the channel's face fluxes in ``g_n`` and ``g_t``
    (what its Jacobian is assembled from) in one compiled pass into ``dgn`` and
    ``dgt`` (the same arithmetic in the same order as the numpy reading, so
    bit-equal): ``g_n = Gn u`` and ``g_t = Gt u`` per face, the derivatives of
    :func:`face_stress_derivatives` on the first ``n_interior`` faces and the
    flux derivatives of :func:`wall_newton` (no start) on the others.  Returns
    -1, or the first wall face whose Newton did not converge."""
    return _kernels.channel_flux_derivatives(u, gn_csr, gt_csr, P, n_interior, c, source,
                                             mu_w, eps, mu_s, mu_2, I0, delta, max_iters,
                                             dgn, dgt)
