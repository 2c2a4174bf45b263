"""CVODE and IDA restart from the last accepted step after a step that failed
by repeated error-test or corrector failures (mol.backends.sundials.drive):
the driver's logic on a scripted solver, then real restarts of both libraries."""
from __future__ import annotations

import numpy as np
import pytest

import mol
from mol.backends.cvode import OPTIONS
from mol.backends.sundials import drive
from problems.granular import ChannelParams, GranularChannel
from problems.granular.app.runner import output_times


class _Result:
    def __init__(self, t, y, success=True, status=0, message=""):
        self.t, self.y, self.success, self.status, self.message = t, y, success, status, message


class _StubSolver:
    """Exact solution y = exp(-t) on steps of 0.1; the steps listed in
    ``fail_at`` (counted from the last (re)start) fail with ``status``."""

    def __init__(self, fail_at, status=-4):
        self.fail_at, self.status = list(fail_at), status
        self.t, self.count, self.inits = 0.0, 0, []

    def init_step(self, t, y):
        self.t, self.count = t, 0
        self.inits.append((t, float(y[0])))
        return _Result(t, y)

    def step(self, t_target, method, tstop=None):
        if method == "normal":
            return _Result(t_target, np.array([np.exp(-t_target)]))
        self.count += 1
        if self.fail_at and self.count == self.fail_at[0]:
            self.fail_at.pop(0)
            return _Result(self.t, None, False, self.status, "the corrector convergence test failed")
        self.t = round(self.t + 0.1, 12)
        return _Result(self.t, np.array([np.exp(-self.t)]))


class _Recorder:
    def __init__(self):
        self.outputs = []

    def step(self, t):
        pass

    def record(self, t, y):
        self.outputs.append((t, float(y[0])))
        return False


def _drive(solver, times, **options):
    rec = _Recorder()
    out = drive(solver, np.asarray(times, float), lambda: solver.init_step(0.0, np.ones(1)),
                {**OPTIONS, **options}, rec, "CVODE", restart=solver.init_step)
    return out, rec


def test_a_failed_step_restarts_from_the_last_accepted_state():
    solver = _StubSolver(fail_at=[4])             # the 4th step fails once
    out, rec = _drive(solver, [0.0, 1.0])
    assert out.status == 0
    assert out.message == "reached the final time (1 restart after failed steps, at t = 0.3)"
    assert out.extra["restarts"] == [pytest.approx(0.3)]
    # restarted at the last accepted step (t = 0.3) from its state, not from t = 0
    assert solver.inits[-1] == (pytest.approx(0.3), pytest.approx(np.exp(-0.3)))
    assert rec.outputs[-1] == (1.0, pytest.approx(np.exp(-1.0)))
    assert out.n_steps == 10


def test_a_restart_that_fails_again_at_once_is_the_reported_failure():
    solver = _StubSolver(fail_at=[3, 1])          # fails, restarts, fails before any step
    out, _ = _drive(solver, [0.0, 1.0])
    assert out.status == -4
    assert "failed after t = 0.2" in out.message
    assert out.message.endswith("; it had restarted 1 time after failed steps, at t = 0.2")
    assert out.t_fail == pytest.approx(0.2) and out.extra["restarts"] == [pytest.approx(0.2)]


def test_restarts_are_bounded_and_can_be_switched_off():
    out, _ = _drive(_StubSolver(fail_at=[2, 2, 2]), [0.0, 1.0], max_restarts=2)
    assert out.status == -4 and len(out.extra["restarts"]) == 2
    out, _ = _drive(_StubSolver(fail_at=[2]), [0.0, 1.0], max_restarts=0)
    assert out.status == -4 and "restarts" not in out.extra
    # other failures (here a too-much-work flag) are not retried
    out, _ = _drive(_StubSolver(fail_at=[2], status=-1), [0.0, 1.0])
    assert out.status == -1 and "restarts" not in out.extra
    with pytest.raises(mol.UnknownOptionError, match="max_restarts = -1 is invalid"):
        mol.check_options("cvode", {"max_restarts": -1})


def test_cvode_finishes_the_channel_at_delta_1e9_and_agrees_with_ida():
    """At delta = eps = 1e-9 CVODE's corrector failed repeatedly near
    t = 0.04 (measured, without restarts); the run must finish, whether or not
    it needs restarts on the round-off at hand, and match IDA.  On the uniform
    0.5 d grid (19 x 70), where the restarts were measured."""
    params = ChannelParams(28.0, delta=1e-9, eps=1e-9, ny=19, nz=70)
    times = output_times(200.0)
    cv = mol.solve(GranularChannel(params), times, method="cvode")
    assert cv.success, cv.message
    ida = mol.solve(GranularChannel(params), times, method="ida", rtol=1e-9, atol=1e-13)
    for key in ("Vs", "Q"):
        err = np.max(np.abs(cv[key][1:] - ida[key][1:]) / np.abs(ida[key][1:]))
        assert err < 2e-5, (key, err)


#: A corrector allowed 2 Newton iterations and a single convergence failure
#: per step (max_conv_fails = 1) at delta = eps = 1e-9 on a 6 x 20 grid, 28 deg:
#: without restarts CVODE fails at t = 1.5e-7 and IDA at t = 3.66 (status -4,
#: measured), so the run finishes only through real restarts of the library.
FRAGILE = dict(max_conv_fails=1, max_nonlin_iters=2)
#: CVODE with its saved Jacobian (the library's own reuse): with the Jacobian
#: of each Newton iterate it converges through these settings, no restart.
FRAGILE_BY_METHOD = {"cvode": dict(FRAGILE, jacobian="saved"), "ida": FRAGILE}
RESTART_TIMES = [0, 0.5, 1, 2, 3, 4, 5]
RTOL = 1e-6
#: Agreement of the restarted run with the default run (no restart) in Vs and
#: Q: each is within 1.6e-6 of a tight IDA run (rtol 1e-10, measured), so they
#: differ by at most about 3 rtol; the bound is 10 rtol.
RESTART_AGREEMENT = 10 * RTOL


def _fragile_params():
    return ChannelParams(28.0, delta=1e-9, eps=1e-9).with_(ny=6, nz=20)


def _solve_fragile(method, **options):
    return mol.solve(GranularChannel(_fragile_params()), RESTART_TIMES, method=method, rtol=RTOL,
                     atol=1e-10, **{**FRAGILE_BY_METHOD[method], **options})


@pytest.mark.parametrize("method", ["cvode", "ida"])
def test_a_real_restart_is_counted_reported_and_changes_no_answer(method):
    """The library's own corrector failure (status -4) is the reported failure
    without restarts; with them the run restarts there, says so in info and in
    its message, and agrees with a run that needed no restart."""
    without = _solve_fragile(method, max_restarts=0)
    assert not without.success and without.status == -4, without.message
    assert "restarts" not in without.info

    sol = _solve_fragile(method)
    assert sol.success, sol.message
    restarts = sol.info["restarts"]
    assert len(restarts) >= 1
    # the first restart is at the last step accepted before the failure above
    assert restarts[0] == pytest.approx(without.t_fail, rel=1e-12)
    assert all(0 < t < RESTART_TIMES[-1] for t in restarts) and restarts == sorted(restarts)
    many = "s" * (len(restarts) > 1)
    assert f"({len(restarts)} restart{many} after failed steps, at t = " in sol.message
    assert f"{restarts[-1]:.4g})" in sol.message

    plain = mol.solve(GranularChannel(_fragile_params()), RESTART_TIMES, method=method,
                      rtol=RTOL, atol=1e-10)
    assert plain.success and "restarts" not in plain.info, plain.message
    after = sol.t > restarts[0]
    assert after.any()
    for key in ("Vs", "Q"):
        err = np.max(np.abs(sol[key][after] / plain[key][after] - 1))
        assert err <= RESTART_AGREEMENT, (key, err)


def test_a_piecewise_solve_reports_the_restarts_of_every_segment():
    """CVODE through two segments, each restarting: the joined solution lists
    the restarts of both, in order, and agrees with the run in one piece."""
    params = _fragile_params()
    options = dict(method="cvode", rtol=RTOL, atol=1e-10, **FRAGILE_BY_METHOD["cvode"])
    first = mol.solve(GranularChannel(params), [0, 0.5, 1, 2], keep_fields=True, **options)
    second = mol.solve(GranularChannel(params), [2, 3, 4, 5], u0=first.fields[-1], **options)
    assert first.success and second.success
    assert first.info["restarts"] and second.info["restarts"]       # both segments restart
    joined = mol.solve_piecewise([(GranularChannel(params), 2.0), (GranularChannel(params), 5.0)],
                                 RESTART_TIMES, **options)
    assert joined.success, joined.message
    assert joined.info["segments"] == 2
    assert joined.info["restarts"] == first.info["restarts"] + second.info["restarts"]
    # the message names the first segment's restarts too, not only the last one's
    n_first = len(first.info["restarts"])
    assert f"segments before the last: {n_first} restart" in joined.message
    for t in first.info["restarts"] + second.info["restarts"]:
        assert f"{t:.4g}" in joined.message
    plain = mol.solve(GranularChannel(params), RESTART_TIMES, method="cvode", rtol=RTOL,
                      atol=1e-10)
    for key in ("Vs", "Q"):
        err = np.max(np.abs(joined[key][1:] / plain[key][1:] - 1))
        assert err <= RESTART_AGREEMENT, (key, err)


def test_ida_at_the_default_tolerance_restarts_and_finishes_at_delta_1e8():
    """IDA at rtol 1e-4 on the default grid failed by repeated corrector
    failures at t = 87 with delta = eps = 1e-8 (measured, without restarts);
    with them it finishes and agrees with a tight run to the space error's
    scale."""
    params = ChannelParams(28.0, delta=1e-8, eps=1e-8)
    times = output_times(200.0)
    loose = mol.solve(GranularChannel(params), times, method="ida", rtol=1e-4, atol=1e-8)
    assert loose.success, loose.message
    tight = mol.solve(GranularChannel(params), times, method="ida", rtol=1e-7, atol=1e-11)
    assert tight.success, tight.message
    for key in ("Vs", "Q"):
        err = np.max(np.abs(loose[key][1:] - tight[key][1:]) / np.abs(tight[key][1:]))
        assert err < 5e-4, (key, err)


class _NoRestartSolver(_StubSolver):
    """A solver whose re-initialisation after the failed step fails."""

    def init_step(self, t, y):
        result = super().init_step(t, y)
        if len(self.inits) > 1:
            return _Result(t, y, False, -22, "illegal input at the restart")
        return result


def test_a_restart_that_cannot_reinitialise_ends_the_run_with_its_reason():
    out, _ = _drive(_NoRestartSolver(fail_at=[3]), [0.0, 1.0])
    assert out.status == -22
    assert "could not restart at t = 0.2" in out.message
    assert "illegal input at the restart" in out.message
    assert out.t_fail == pytest.approx(0.2)


class _Stiff(mol.SemiDiscreteSystem):
    """u' = -1e9 (u - cos(1e-3 t)) started at t = 1e12, where a step of the
    size the stiffness asks for (~1e-12) is far below the spacing of double
    precision numbers near t (1.2e-4): t + h == t."""

    n = 1
    pattern = mol.SparsityPattern.from_coo(1, [0], [0])

    def rhs(self, t, u):
        return -1e9 * (u - np.cos(1e-3 * t))

    def jacobian(self, t, u):
        return np.array([-1e9])

    def initial_state(self):
        return np.ones(1)

    def observables(self, t, u):
        return {"u": np.array(u)}


def test_steps_below_the_round_off_of_t_end_the_run_instead_of_looping():
    """IDA returns the time already reached on every one-step call: the
    driver counts those and stops, saying where and why."""
    sol = mol.solve(_Stiff(), [1e12, 1e12 + 1.0], method="ida", rtol=1e-8, atol=1e-12)
    assert not sol.success and sol.status == -27
    assert "made no progress at t = 1e+12" in sol.message
    assert "round-off of t" in sol.message
    assert sol.t_fail == 1e12 and sol.stats.n_steps == 0
