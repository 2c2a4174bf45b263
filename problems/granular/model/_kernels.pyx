# cython: language_level=3, boundscheck=False, wraparound=False, cdivision=True
# cython: initializedcheck=False
"""The compiled loops behind :mod:`problems.granular.model.kernels`: the
regularised mu(I) stress per face and the wall-face Newton.  Compiled when the
package is installed (``pip install``), so a run loads them as a shared library
in about a millisecond, with no compiler at run time.

Each formula is written once, here, in the same order of operations as the
docstrings of :mod:`problems.granular.model.kernels` state.  C division
(``cdivision``): a zero denominator gives inf or NaN, which the Newton's
bracket test rejects, instead of raising.
"""
import numpy as np

from libc.math cimport sqrt, copysign, fabs


def _same_length(Py_ssize_t n, names, *arrays):
    """Every per-face array as long as the first (the loops read them
    unchecked): a ValueError naming the first that is not."""
    for name, a in zip(names, arrays):
        if a.shape[0] != n:
            raise ValueError(f"{name} has {a.shape[0]} faces: allowed {n}, as many as the "
                             f"first per-face argument")


cdef inline void _viscosity(double gn, double t2, double a, double mu_s, double mu_2,
                            double *gr, double *m, double *dm_dgr) noexcept nogil:
    """``|gdot|_r = sqrt(gn^2 + t2)``, ``m = mu(I) / |gdot|_r`` and
    ``dm/d|gdot|_r``, with ``mu = mu_s + (mu_2 - mu_s) |gdot|_r / (a + |gdot|_r)``."""
    cdef double g = sqrt(gn * gn + t2)
    cdef double mu = mu_s + (mu_2 - mu_s) * g / (a + g)
    cdef double dmu = (mu_2 - mu_s) * a / ((a + g) * (a + g))
    cdef double mm = mu / g
    gr[0] = g
    m[0] = mm
    dm_dgr[0] = (dmu - mm) / g


cdef inline void _stress(const double[:] gn, const double[:] gt, const double[:] P,
                         double mu_s, double mu_2, double I0, double delta,
                         double[::1] tau) noexcept nogil:
    """``tau_n`` on the first ``tau.shape[0]`` faces."""
    cdef Py_ssize_t j
    cdef double d2 = delta * delta, gr, m, dm
    for j in range(tau.shape[0]):
        _viscosity(gn[j], gt[j] * gt[j] + d2, I0 * sqrt(P[j]), mu_s, mu_2, &gr, &m, &dm)
        tau[j] = P[j] * m * gn[j]


def face_stress(const double[:] gn, const double[:] gt, const double[:] P,
                double mu_s, double mu_2, double I0, double delta):
    cdef Py_ssize_t n = gn.shape[0]
    _same_length(n, ("gt", "P"), gt, P)
    tau_arr = np.empty(n)
    cdef double[::1] tau = tau_arr
    with nogil:
        _stress(gn, gt, P, mu_s, mu_2, I0, delta, tau)
    return tau_arr


cdef inline void _stress_derivatives(const double[:] gn, const double[:] gt, const double[:] P,
                                     double mu_s, double mu_2, double I0, double delta,
                                     double[::1] tau, double[::1] dtn,
                                     double[::1] dtt) noexcept nogil:
    """``tau_n`` and its derivatives in ``g_n`` and ``g_t`` on the first
    ``dtn.shape[0]`` faces (``tau`` of that length too, or empty: not kept)."""
    cdef Py_ssize_t j
    cdef bint keep = tau.shape[0] > 0
    cdef double d2 = delta * delta, g, p, gr, m, dm
    for j in range(dtn.shape[0]):
        g = gn[j]
        p = P[j]
        _viscosity(g, gt[j] * gt[j] + d2, I0 * sqrt(p), mu_s, mu_2, &gr, &m, &dm)
        if keep:
            tau[j] = p * m * g
        dtn[j] = p * (m + dm * g * g / gr)
        dtt[j] = p * dm * g * gt[j] / gr


def face_stress_derivatives(const double[:] gn, const double[:] gt, const double[:] P,
                            double mu_s, double mu_2, double I0, double delta):
    cdef Py_ssize_t n = gn.shape[0]
    _same_length(n, ("gt", "P"), gt, P)
    tau_arr, dtn_arr, dtt_arr = np.empty(n), np.empty(n), np.empty(n)
    cdef double[::1] tau = tau_arr, dtn = dtn_arr, dtt = dtt_arr
    with nogil:
        _stress_derivatives(gn, gt, P, mu_s, mu_2, I0, delta, tau, dtn, dtt)
    return tau_arr, dtn_arr, dtt_arr


cdef inline void _balance(double x, double cj, double a1j, double t2, double a, double p,
                          double src, double mu_w, double eps, double mu_s, double mu_2,
                          double *g, double *dg) noexcept nogil:
    """The wall balance ``b(w)`` and ``db/dw`` at ``w = x``."""
    cdef double gn = cj * x + a1j, gr, mm, dm
    _viscosity(gn, t2, a, mu_s, mu_2, &gr, &mm, &dm)
    cdef double r = sqrt(x * x + eps * eps)
    g[0] = p * mm * gn + mu_w * p * x / r - src
    dg[0] = cj * p * (mm + dm * gn * gn / gr) + mu_w * p * eps * eps / (r * r * r)


cdef inline double _predictor(double w0, double cj, double t2, double a, double mu_w,
                              double mu_s, double mu_2) noexcept nogil:
    """The sliding-wall root with mu(I) frozen at the tangential shear rate."""
    cdef double gr, m, dm
    _viscosity(0.0, t2, a, mu_s, mu_2, &gr, &m, &dm)
    cdef double r = mu_w / (m * gr)
    if r >= 1.0:
        return 0.5 * w0
    cdef double gn = gr * r / sqrt(1.0 - r * r)
    return w0 - copysign(gn, w0) / cj


cdef Py_ssize_t _wall_newton(const double[:] a1, const double[:] gt, const double[:] P,
                             const double[:] c, const double[:] source, double mu_w,
                             double eps, double mu_s, double mu_2, double I0, double delta,
                             const double[:] guess, bint use_guess, int max_iters,
                             double[::1] w, double[::1] flux, double[::1] d_a1,
                             double[::1] d_gt, double[::1] dw_a1,
                             double[::1] dw_gt) noexcept nogil:
    """The loop of :func:`wall_newton`; -1, or the first face that failed."""
    cdef Py_ssize_t m = a1.shape[0], j
    cdef int it, k
    cdef double ulp = 2.220446049250313e-16
    cdef double cj, a1j, p, src, a, t2, w0, lo, hi, glo, ghi, dgl, span, x, xp
    cdef double noise, g, dg, xn, scale, gn, gr, mm, dm, dtn, dtt, r, dfric, dg_dw
    cdef bint ok, done
    for j in range(m):
        cj = c[j]
        a1j = a1[j]
        p = P[j]
        src = source[j]
        a = I0 * sqrt(p)
        t2 = gt[j] * gt[j] + delta * delta
        w0 = -a1j / cj
        lo = w0 if w0 < 0.0 else 0.0
        hi = w0 if w0 > 0.0 else 0.0
        if src != 0.0:                       # only a source can move the root out
            ok = False
            for k in range(200):
                _balance(lo, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2, &glo, &dgl)
                _balance(hi, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2, &ghi, &dgl)
                if glo <= 0.0 and ghi >= 0.0:
                    ok = True
                    break
                span = hi - lo if hi - lo > 1e-3 else 1e-3
                if glo > 0.0:
                    lo -= span
                if ghi < 0.0:
                    hi += span
            if not ok:
                return j
        x = 0.5 * (lo + hi)
        if use_guess and lo <= guess[j] <= hi:
            x = guess[j]
        else:
            xp = _predictor(w0, cj, t2, a, mu_w, mu_s, mu_2)
            if lo < xp < hi:
                x = xp
        noise = 8.0 * ulp * (p * (mu_2 + mu_w) + fabs(src))
        done = False
        for it in range(max_iters):
            _balance(x, cj, a1j, t2, a, p, src, mu_w, eps, mu_s, mu_2, &g, &dg)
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
            scale = fabs(xn) + eps
            # Converged when the step or the bracket is down to a few ulps, or
            # the balance is zero to the round-off of its terms (near a stuck
            # wall it is so steep that it jumps over zero between neighbouring
            # floating-point values of w, hundreds of ulps apart).
            done = (fabs(xn - x) <= 5e-14 * scale or hi - lo <= 5e-14 * scale
                    or fabs(g) <= noise)
            x = xn
            if done:
                break
        if not done:
            return j
        # flux and derivatives at the root
        gn = cj * x + a1j
        _viscosity(gn, t2, a, mu_s, mu_2, &gr, &mm, &dm)
        dtn = p * (mm + dm * gn * gn / gr)
        dtt = p * dm * gn * gt[j] / gr
        r = sqrt(x * x + eps * eps)
        dfric = mu_w * p * eps * eps / (r * r * r)        # d(mu_w P sign_eps)/dw
        dg_dw = cj * dtn + dfric
        w[j] = x
        flux[j] = src - mu_w * p * x / r
        d_a1[j] = dfric * dtn / dg_dw
        d_gt[j] = dfric * dtt / dg_dw
        dw_a1[j] = -dtn / dg_dw
        dw_gt[j] = -dtt / dg_dw
    return -1


def wall_newton(const double[:] a1, const double[:] gt, const double[:] P, const double[:] c,
                const double[:] source, double mu_w, double eps, double mu_s, double mu_2,
                double I0, double delta, const double[:] guess, bint use_guess,
                int max_iters):
    cdef Py_ssize_t m = a1.shape[0]
    _same_length(m, ("gt", "P", "c", "source"), gt, P, c, source)
    if use_guess:
        _same_length(m, ("guess",), guess)
    out = [np.empty(m) for _ in range(6)]
    cdef double[::1] w = out[0], flux = out[1], d_a1 = out[2], d_gt = out[3]
    cdef double[::1] dw_a1 = out[4], dw_gt = out[5]
    cdef Py_ssize_t failed
    with nogil:
        failed = _wall_newton(a1, gt, P, c, source, mu_w, eps, mu_s, mu_2, I0, delta, guess,
                              use_guess, max_iters, w, flux, d_a1, d_gt, dw_a1, dw_gt)
    return (*out, failed)


cdef inline void _csr_times(const int[:] ptr, const int[:] idx, const double[:] val,
                            const double[:] x, double[::1] y) noexcept nogil:
    """``y = A x`` for the CSR matrix ``(ptr, idx, val)``, each row summed
    from 0.0 in its stored order (as scipy's CSR product does)."""
    cdef Py_ssize_t i, jj
    cdef double s
    for i in range(ptr.shape[0] - 1):
        s = 0.0
        for jj in range(ptr[i], ptr[i + 1]):
            s = s + val[jj] * x[idx[jj]]
        y[i] = s


def channel_rhs(const double[:] u, gn_csr, gt_csr, d_csr, const double[:] P,
                Py_ssize_t n_interior, const double[:] c, const double[:] source,
                double mu_w, double eps, double mu_s, double mu_2, double I0, double delta,
                int max_iters, double gravity, const double[:] body, double[::1] out):
    """The channel's right-hand side in one pass, the same arithmetic in the
    same order as its numpy reading ``gravity + D @ flux + body``: the
    face gradients ``g_n = Gn u``, ``g_t = Gt u``; the stress on the first
    ``n_interior`` faces; the wall Newton on the others (their ``g_n`` the
    cells' part ``a1``); then the divergence.  ``*_csr``: ``(indptr,
    indices, data)`` with int32 indices.  Returns -1, or the first wall face
    whose Newton failed (``out`` is then undefined)."""
    cdef const int[:] gp = gn_csr[0], gi = gn_csr[1], tp = gt_csr[0], ti = gt_csr[1]
    cdef const int[:] dp = d_csr[0], di = d_csr[1]
    cdef const double[:] gv = gn_csr[2], tv = gt_csr[2], dv = d_csr[2]
    cdef Py_ssize_t faces = gp.shape[0] - 1, m = faces - n_interior, i
    if tp.shape[0] - 1 != faces or P.shape[0] != faces or dp.shape[0] - 1 != out.shape[0]:
        raise ValueError("channel_rhs: the operators' shapes do not match")
    _same_length(m, ("c", "source"), c, source)
    _same_length(out.shape[0], ("body",), body)
    gn_arr, gt_arr, flux_arr, rest = np.empty(faces), np.empty(faces), np.empty(faces), \
        np.empty((5, m))
    cdef double[::1] gn = gn_arr, gt = gt_arr, flux = flux_arr
    cdef double[:, ::1] r = rest
    cdef Py_ssize_t failed
    with nogil:
        _csr_times(gp, gi, gv, u, gn)
        _csr_times(tp, ti, tv, u, gt)
        _stress(gn, gt, P, mu_s, mu_2, I0, delta, flux[:n_interior])
        failed = _wall_newton(gn[n_interior:], gt[n_interior:], P[n_interior:], c, source,
                              mu_w, eps, mu_s, mu_2, I0, delta, gn[n_interior:], False,
                              max_iters, r[0], flux[n_interior:], r[1], r[2], r[3], r[4])
        if failed < 0:
            _csr_times(dp, di, dv, flux, out)
            for i in range(out.shape[0]):
                out[i] = (gravity + out[i]) + body[i]
    return failed


def channel_flux_derivatives(const double[:] u, gn_csr, gt_csr, const double[:] P,
                             Py_ssize_t n_interior, const double[:] c, const double[:] source,
                             double mu_w, double eps, double mu_s, double mu_2, double I0,
                             double delta, int max_iters, double[::1] dgn, double[::1] dgt):
    """The derivatives of the channel's face fluxes in the face gradients, in
    one pass into ``dgn`` and ``dgt`` (the same arithmetic in the same order as
    its numpy reading, so bit-equal): ``g_n = Gn u``, ``g_t = Gt u``; the
    stress's derivatives on the first ``n_interior`` faces; the wall
    Newton's flux derivatives on the others.  Returns -1, or the first wall
    face whose Newton failed (the outputs are then undefined)."""
    cdef const int[:] gp = gn_csr[0], gi = gn_csr[1], tp = gt_csr[0], ti = gt_csr[1]
    cdef const double[:] gv = gn_csr[2], tv = gt_csr[2]
    cdef Py_ssize_t faces = gp.shape[0] - 1, m = faces - n_interior
    if (tp.shape[0] - 1 != faces or P.shape[0] != faces or dgn.shape[0] != faces
            or dgt.shape[0] != faces):
        raise ValueError("channel_flux_derivatives: the operators' shapes do not match")
    _same_length(m, ("c", "source"), c, source)
    gn_arr, gt_arr, rest = np.empty(faces), np.empty(faces), np.empty((5, m))
    cdef double[::1] gn = gn_arr, gt = gt_arr, none = np.empty(0)
    cdef double[:, ::1] r = rest
    cdef Py_ssize_t failed
    with nogil:
        _csr_times(gp, gi, gv, u, gn)
        _csr_times(tp, ti, tv, u, gt)
        _stress_derivatives(gn, gt, P, mu_s, mu_2, I0, delta, none, dgn[:n_interior],
                            dgt[:n_interior])
        failed = _wall_newton(gn[n_interior:], gt[n_interior:], P[n_interior:], c, source,
                              mu_w, eps, mu_s, mu_2, I0, delta, gn[n_interior:], False,
                              max_iters, r[0], r[1], dgn[n_interior:], dgt[n_interior:],
                              r[2], r[3])
    return failed
