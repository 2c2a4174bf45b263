"""The one implementation of mu(I) and of the wall Newton (the compiled kernels,
through :mod:`problems.granular.model.rheology`) against the formulas of the
model (docs/model.md; mu(I) as written in the paper's model)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from problems.granular.model.params import ChannelParams
from problems.granular.model.rheology import shear_stress, wall_face_velocity

PARAMS = ChannelParams(28.0)
ARGS = (PARAMS.mu_s, PARAMS.mu_2, PARAMS.I0, PARAMS.delta)


def mu_closed_form(I, mu_s=PARAMS.mu_s, mu_2=PARAMS.mu_2, I0=PARAMS.I0):
    """``mu(I) = mu_s + (mu_2 - mu_s) / (I0 / I + 1)``, the model's form."""
    return mu_s + (mu_2 - mu_s) / (I0 / I + 1.0)


@pytest.mark.parametrize("I", [1e-6, 1e-3, 0.05, 0.279, 1.0, 30.0])
@pytest.mark.parametrize("P", [1e-2, 1.0, 20.0])
def test_stress_over_pressure_is_mu_of_I(I, P):
    """Without regularisation and tangential shear, ``tau_n / P = mu(I)`` with
    ``I = g_n / sqrt(P)``; ``mu`` runs from mu_s (I -> 0) to mu_2 (I -> inf)."""
    gn = np.array([I * math.sqrt(P)])
    tau, _, _ = shear_stress(gn, 0.0, P, PARAMS.mu_s, PARAMS.mu_2, PARAMS.I0, 0.0)
    assert tau[0] / P == pytest.approx(mu_closed_form(I), rel=1e-14)
    # odd in g_n: the stress opposes the shear
    tau_neg, _, _ = shear_stress(-gn, 0.0, P, PARAMS.mu_s, PARAMS.mu_2, PARAMS.I0, 0.0)
    assert tau_neg[0] == -tau[0]


def test_regularised_stress_and_its_derivatives():
    """With g_t and delta: ``tau_n = mu(|gdot|_r / sqrt(P)) P g_n / |gdot|_r``;
    the derivatives equal central differences of it."""
    rng = np.random.default_rng(3)
    gn, gt = rng.normal(size=50), rng.normal(size=50) * 0.3
    P = rng.uniform(0.1, 20, 50)
    delta = 1e-2
    gr = np.sqrt(gn ** 2 + gt ** 2 + delta ** 2)
    tau, dtn, dtt = shear_stress(gn, gt, P, *ARGS[:3], delta)
    np.testing.assert_allclose(tau, mu_closed_form(gr / np.sqrt(P)) * P * gn / gr, rtol=1e-13)
    h = 1e-6
    fd_n = (shear_stress(gn + h, gt, P, *ARGS[:3], delta)[0]
            - shear_stress(gn - h, gt, P, *ARGS[:3], delta)[0]) / (2 * h)
    fd_t = (shear_stress(gn, gt + h, P, *ARGS[:3], delta)[0]
            - shear_stress(gn, gt - h, P, *ARGS[:3], delta)[0]) / (2 * h)
    np.testing.assert_allclose(dtn, fd_n, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(dtt, fd_t, rtol=1e-7, atol=1e-9)


def balance(w, a1, gt, P, c, source, mu_w=PARAMS.mu_w, eps=PARAMS.eps, delta=PARAMS.delta):
    """The wall balance ``tau_n(c w + a1, g_t) + mu_w P sign_eps(w) - source``
    from the closed forms (not the kernels); ``w`` exact rationals in float."""
    gn = c * w + a1
    gr = math.sqrt(gn * gn + gt * gt + delta * delta)
    tau = mu_closed_form(gr / math.sqrt(P)) * P * gn / gr
    return tau + mu_w * P * w / math.sqrt(w * w + eps * eps) - source


faces = st.tuples(
    st.floats(-10, 10).flatmap(lambda m: st.floats(-9, 1).map(lambda e: m * 10.0 ** e)),  # a1
    st.floats(-1, 1),                                                                      # g_t
    st.floats(1e-3, 30),                                                                   # P
    st.floats(2.0, 40.0),                                                                  # c
    st.sampled_from([0.0, 0.0, 0.5, -0.9]),        # source, in mu_s P (a root exists below mu_2 P)
    st.booleans())                                                                         # guess


@settings(max_examples=300, deadline=None)
@given(face=faces)
def test_wall_newton_solves_the_balance_to_round_off(face):
    """The root is a zero of the balance to its round-off, or the balance
    changes sign within a few ulps of it (near a stuck wall it jumps over zero
    between neighbouring floats); a start from far away gives the same root."""
    a1, gt, P, c, source, use_guess = face
    source *= PARAMS.mu_s * P
    guess = np.array([3.0 * a1 / c + 1.0]) if use_guess else None
    w, flux, _, _ = wall_face_velocity(np.array([a1]), gt, P, c, PARAMS.mu_w, PARAMS.eps,
                                       source, ARGS, guess=guess)
    x = float(w[0])
    scale = P * (PARAMS.mu_2 + PARAMS.mu_w) + abs(source)
    g = balance(x, a1, gt, P, c, source)
    if abs(g) > 64 * np.finfo(float).eps * scale:
        step = 1e-13 * (abs(x) + PARAMS.eps)
        assert balance(x - step, a1, gt, P, c, source) <= 0.0 <= \
            balance(x + step, a1, gt, P, c, source), (x, g)
    assert flux[0] == pytest.approx(source - PARAMS.mu_w * P * x / math.hypot(x, PARAMS.eps),
                                    rel=1e-14, abs=1e-14 * scale)
    cold = wall_face_velocity(np.array([a1]), gt, P, c, PARAMS.mu_w, PARAMS.eps, source, ARGS)[0]
    assert abs(cold[0] - x) <= 1e-12 * (abs(x) + PARAMS.eps)


@settings(max_examples=100, deadline=None)
@given(face=faces)
def test_wall_newton_derivatives_follow_the_implicit_function_theorem(face):
    """``dw/da1`` and ``dw/dg_t`` from the kernel equal central differences of
    the root (one face, step small against the regularisations' widths)."""
    a1, gt, P, c, source, _ = face
    source *= PARAMS.mu_s * P
    root = lambda a, t: wall_face_velocity(np.array([a]), t, P, c, PARAMS.mu_w, 1e-2,  # noqa
                                           source, (*ARGS[:3], 1e-2))[0][0]
    out = wall_face_velocity(np.array([a1]), gt, P, c, PARAMS.mu_w, 1e-2, source,
                             (*ARGS[:3], 1e-2), with_root_derivatives=True)
    h = 1e-7
    fd_a = (root(a1 + h, gt) - root(a1 - h, gt)) / (2 * h)
    fd_t = (root(a1, gt + h) - root(a1, gt - h)) / (2 * h)
    assert out[4][0] == pytest.approx(fd_a, rel=1e-4, abs=1e-6)
    assert out[5][0] == pytest.approx(fd_t, rel=1e-4, abs=1e-6)
