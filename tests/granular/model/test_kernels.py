"""The compiled kernels against a Python reading, the linear solvers of a run, the frontier depth
(the rheology and the wall Newton themselves: test_rheology.py)."""
from __future__ import annotations

import numpy as np
import pytest

from problems.granular.model import kernels
from problems.granular.model.params import ChannelParams


# ------------------------------------------------ band and sparse LU
@pytest.mark.parametrize("method", ["cvode", "ida"])
def test_band_and_sparse_lu_give_the_same_run_and_auto_picks_by_width(method):
    import mol
    from problems.granular.model.channel import GranularChannel
    from problems.granular.model.channel_dae import GranularChannelDAE
    from problems.granular.app.runner import output_times

    params = ChannelParams(28.0, ny=6, nz=30)
    times = output_times(20.0)
    # CVODE's own direct solvers are those of its saved Jacobian
    saved = {"jacobian": "saved"} if method == "cvode" else {}
    runs = {kind: mol.solve(GranularChannel(params), times, method=method, rtol=1e-8,
                            atol=1e-12, linear_solver=kind, **saved)
            for kind in ("auto", "band", "sparse")}
    # lower bandwidth ny + 2: the wall column's one-sided y-derivative reaches
    # two columns in, one row up or down
    assert runs["band"].info["linear_solver"] == "band (bandwidths 8, 7)"
    assert runs["sparse"].info["linear_solver"].startswith("sparse")
    assert runs["auto"].info["linear_solver"].startswith("band")     # 8 << 180
    for key in ("Vs", "Q"):
        np.testing.assert_allclose(runs["band"][key], runs["sparse"][key], rtol=2e-6, atol=1e-10)
    small = mol.solve(GranularChannel(params), times[:20], method=method,
                      linear_solver="auto", band_max_unknowns=100, **saved)
    # 180 > 100 unknowns: IDA's GMRES on the sparse LU, CVODE's SuperLU_MT
    above = "sparse-gmres" if method == "ida" else "sparse ("
    assert small.info["linear_solver"].startswith(above)
    # the direct band and its LU, 8 x 180 x (3 x 8 + 2 x 7 + 2) = 57,600 bytes
    # (compact: no n x n array), and for CVODE the copy of the band it keeps,
    # 8 x 180 x (2 x 8 + 7 + 1) = 34,560 more, against a byte bound: auto
    # falls back to sparse, band by name is refused with the size
    need = 57_600 + (34_560 if method == "cvode" else 0)
    capped = mol.solve(GranularChannel(params), times[:20], method=method,
                       linear_solver="auto", band_max_bytes=need - 1, **saved)
    assert capped.info["linear_solver"].startswith(above)
    with pytest.raises(mol.UnknownOptionError,
                       match=rf"band needs {need / 1e6:.4g} MB.*band_max_bytes = {need - 1}"):
        mol.solve(GranularChannel(params), times[:20], method=method,
                  linear_solver="band", band_max_bytes=need - 1, **saved)
    assert mol.solve(GranularChannel(params), times[:20], method=method, linear_solver="band",
                     band_max_bytes=need, **saved).success
    if method == "ida":
        # GMRES on the band LU: the same run, its storage compact (a bound on
        # bytes: 180 unknowns x 24 rows x 8 bytes = 34,560)
        gmres = mol.solve(GranularChannel(params), times, method=method, rtol=1e-8,
                          atol=1e-12, linear_solver="band-gmres")
        assert "GMRES preconditioned by the band LU" in gmres.info["linear_solver"]
        for key in ("Vs", "Q"):
            np.testing.assert_allclose(gmres[key], runs["band"][key], rtol=2e-6, atol=1e-10)
        with pytest.raises(mol.UnknownOptionError, match="band_max_bytes = 30000"):
            mol.solve(GranularChannel(params), times[:20], method=method,
                      linear_solver="band-gmres", band_max_bytes=30_000)
    if method == "ida":                                              # wall unknowns last: wide
        dae = mol.solve(GranularChannelDAE(params), times[:20], method="ida")
        assert dae.info["linear_solver"].startswith("sparse-gmres")
    with pytest.raises(mol.UnknownOptionError, match="linear_solver"):
        mol.check_options(method, {"linear_solver": "lapack"})


def test_the_compiled_face_stress_equals_the_numpy_one():
    from problems.granular.model.rheology import shear_stress

    p = ChannelParams(28.0)
    rng = np.random.default_rng(7)
    gn = rng.normal(size=5000) * 10.0 ** rng.uniform(-9, 1, 5000)
    gt = rng.normal(size=5000) * 10.0 ** rng.uniform(-9, 1, 5000)
    P = rng.uniform(0, 30, 5000)
    args = (p.mu_s, p.mu_2, p.I0, p.delta)
    np.testing.assert_allclose(kernels.face_stress(gn, gt, P, *args),
                               shear_stress(gn, gt, P, *args)[0], rtol=1e-13, atol=1e-300)


def test_front_depth_is_exact_for_an_exponential_shear_profile():
    """ln |gdot| interpolation is exact when |gdot| = exp(-z): the frontier is
    at z = ln(1 / FRONT_SHEAR_RATE); a rigid column gives 0, a column flowing
    to the bottom gives the last centre."""
    import math

    from problems.granular.model.channel import FRONT_SHEAR_RATE, front_depth

    z = np.arange(40) * 0.37 + 0.185
    shear = np.stack([np.exp(-z), np.full_like(z, 1e-6), np.full_like(z, 1.0)], axis=1)
    zf = front_depth(shear, z)
    assert zf[0] == pytest.approx(math.log(1 / FRONT_SHEAR_RATE), rel=1e-12)
    assert zf[1] == 0.0 and zf[2] == z[-1]


def test_cvode_current_jacobian_takes_the_linear_solver_choice():
    import mol
    from problems.granular.model.channel import GranularChannel

    params = ChannelParams(28.0, ny=6, nz=30)
    runs = {kind: mol.solve(GranularChannel(params), [0.0, 1.0, 2.0], method="cvode",
                            rtol=1e-8, atol=1e-12, linear_solver=kind, jacobian="current")
            for kind in ("band", "sparse")}
    assert "band LU" in runs["band"].info["linear_solver"]
    assert "SuperLU" in runs["sparse"].info["linear_solver"]
    for key in ("Vs", "Q"):
        np.testing.assert_allclose(runs["band"][key], runs["sparse"][key], rtol=1e-6)


@pytest.mark.parametrize("call, name", [
    (lambda o, t: kernels.face_stress(o, t, o, 0.5, 0.6, 0.3, 1e-3), "gt"),
    (lambda o, t: kernels.face_stress_derivatives(o, o, t, 0.5, 0.6, 0.3, 1e-3), "P"),
    (lambda o, t: kernels.wall_newton(o, o, o, t, o, 0.25, 1e-3, 0.5, 0.6, 0.3, 1e-3, o,
                                      False, 100), "c"),
    (lambda o, t: kernels.wall_newton(o, o, o, o, o, 0.25, 1e-3, 0.5, 0.6, 0.3, 1e-3,
                                      t[:0], True, 100), "guess")])
def test_a_per_face_argument_of_another_length_is_refused_not_read_past_its_end(call, name):
    """The compiled loops read their arrays unchecked: a shorter (or longer)
    one is refused by name before they run."""
    with pytest.raises(ValueError, match=f"^{name} has "):
        call(np.ones(4), np.ones(3))


def test_an_unused_guess_may_be_empty():
    one = np.ones(2)
    assert kernels.wall_newton(one, one, one, one, one * 0, 0.25, 1e-3, 0.5, 0.6, 0.3, 1e-3,
                               np.ones(0), False, 100)[-1] == -1


def _numpy_rhs(system, t, u):
    """The right-hand side as numpy reads it: ``gravity + D @ flux + body``."""
    system.follow(t)
    flux, _ = system._fluxes(np.asarray(u, dtype=float), False)
    return system.gravity + system.D @ flux + system.body


@pytest.mark.parametrize("angle, sources, theta", [
    (28.0, False, None), (31.2, False, None), (28.0, True, None), (26.1, False, 29.0)],
    ids=["default-grid-28", "default-grid-31.2", "manufactured-sources", "another-angle"])
def test_the_one_pass_rhs_is_bit_equal_to_its_numpy_reading(angle, sources, theta):
    """The right-hand side and the Jacobian. On the default graded grid, at states of a run and random ones; with
    body and wall sources; at an inclination other than the parameters'."""
    import mol
    from problems.granular.model.channel import GranularChannel

    params = ChannelParams(angle)
    probe = GranularChannel(params)
    rng = np.random.default_rng(11)
    extra = ({"body_source": rng.normal(size=probe.n) * 0.01,
              "wall_source": rng.normal(size=probe.n_wall) * 0.01} if sources else {})
    system = GranularChannel(params, theta=theta, **extra)
    assert system._one_pass is not None and system.n > 2000       # the default grids
    sol = mol.solve(system, np.array([0.0, 0.5, 3.0]), method="ida", keep_fields=True)
    states = list(sol.fields) + [rng.normal(size=system.n) * s for s in (1e-3, 0.3, 3.0)]
    for t, u in zip([0.0, 0.5, 3.0, 1.0, 2.0, 7.0], states):
        np.testing.assert_array_equal(system.rhs(t, u), _numpy_rhs(system, t, u))
        # and the Jacobian's one pass: the face fluxes' derivatives as numpy
        # reads them, through the same assembly
        _, _, dgn, dgt = system._fluxes(np.asarray(u, dtype=float), True)
        np.testing.assert_array_equal(system.jacobian(t, u), system._jac.values([dgn, dgt]))


def test_the_one_pass_rhs_says_which_wall_face_failed_as_the_numpy_reading_does(monkeypatch):
    from problems.granular.model import channel

    system = channel.GranularChannel(ChannelParams(28.0, ny=4, nz=20))
    u = np.random.default_rng(5).normal(size=system.n)
    monkeypatch.setattr(channel, "WALL_NEWTON_MAX_ITERS", 0)
    with pytest.raises(FloatingPointError, match="did not converge at face 0"):
        system.rhs(0.0, u)
    with pytest.raises(FloatingPointError, match="did not converge at face 0"):
        system.jacobian(0.0, u)
