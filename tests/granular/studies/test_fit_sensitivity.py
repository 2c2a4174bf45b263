"""The fit's Jacobian from PETSc's forward sensitivities (``--jacobian
sensitivities``, problems.granular.studies.fit_sensitivity) against central
finite differences of whole runs at 28 deg, and the fit it gives.  Tiny
grid (4 x 12 cells), t_end 100 (docs/fit.md "Forward sensitivities")."""
from __future__ import annotations

import json

import numpy as np
import pytest

from problems.granular import fit
from problems.granular.errors import InputError
from problems.granular.studies.fit import prepare

from .fit_synthetic import TINY, steady_q, write_steady

RTOL = 1e-6
#: The sensitivities' method, for the runs differenced too: the same discrete scheme.
CN = "-ts_type cn -ts_adapt_type basic"
TIMES = (20.0, 60.0, 100.0)


@pytest.fixture(scope="module")
def model_at_28(tmp_path_factory):
    """Vs(t) and Q(t) at 28 deg (t = 20, 60, 100; Q at 100 is the steady
    value the fit compares), the fit's model on the petsc backend with the
    sensitivities' method at rtol 1e-6."""
    template = tmp_path_factory.mktemp("s28") / "template.csv"
    template.write_text("theta,t,Vs,Q\n" + "".join(f"28,{t},1,1\n" for t in TIMES))
    data, model, x0, *_ = prepare(template, ["mu_w"], backend="petsc", petsc=CN, rtol=RTOL,
                                  atol=RTOL * 1e-4, **TINY)
    return data, model, x0


def test_dq_and_dvs_dmu_w_from_sensitivities_match_central_differences(model_at_28):
    """d(Vs, Q)/dmu_w from the forward sensitivities agree with the central
    difference of runs at mu_w (1 +- 1e-4) within the two's error bounds,
    at every point: the difference's, ``e / h`` (each run's value is within
    its time error ``e``, the fit's own upper bound from a rerun at 10 rtol,
    :meth:`FitModel.solver_error`; truncation ~1e-8 relative, negligible),
    plus the sensitivities', rtol relative (a derivative of a solution good
    to rtol; measured: 2e-7 = 0.2 rtol against the sensitivities at rtol
    1e-8 at every point).  Measured at rtol 1e-6: 3e-4 relative apart at t =
    20 (the runs' step sequences differ in the onset: the difference's
    error), 2e-7 at t = 100."""
    data, model, x0 = model_at_28
    sens = model.derivatives(x0)[:, 0]
    h = 1e-4 * x0[0]
    up, down = model.predict([x0 + h, x0 - h])
    fd = (up - down) / (2 * h)
    e = model.solver_error(x0)["time"]
    allowed = e / h + RTOL * np.abs(fd)
    where = [(p.observable, p.t) for p in data.points]
    assert np.all(np.abs(sens - fd) <= allowed), dict(zip(where, np.abs(sens - fd) / allowed))
    # the bound is far from the derivatives themselves: a wrong sign or term is seen
    assert np.all(allowed < 0.05 * np.abs(fd)), dict(zip(where, allowed / np.abs(fd)))


def test_a_sensitivity_fit_recovers_mu_w_as_the_differences_fit(tmp_path):
    """Noise-free steady Q at 28 and 29.5 deg made at mu_w = 0.25 (petsc
    backend): the fit with the sensitivities' Jacobian recovers mu_w within
    0.1 std error, as the finite differences' does, with one run per angle
    per iteration in place of two."""
    bounds = {"mu_w": (0.15, 0.35)}
    angles = (28.0, 29.5)
    q = steady_q(tmp_path, {"mu_w": 0.25}, angles=angles, bounds=bounds, backend="petsc")
    path = write_steady(tmp_path / "q.csv", angles, q)
    got = {}
    for kind in ("differences", "sensitivities"):
        got[kind] = fit(path, ("mu_w",), bounds=bounds, start={"mu_w": 0.23}, backend="petsc",
                        jacobian=kind, out=tmp_path / kind, **TINY)
    for kind, result in got.items():
        value, err = (result.parameters["mu_w"][k] for k in ("value", "std_error"))
        assert abs(value - 0.25) <= 0.1 * err, (kind, value, err)
    assert got["sensitivities"].record["solver"]["jacobian"].startswith("forward sensitivities")
    # the log holds the sensitivity runs: a replayed log answers them without running
    log = tmp_path / "sensitivities" / "evaluations.jsonl"
    records = [json.loads(line) for line in log.read_text().splitlines()]
    last = [r for r in records if r["kind"] == "sensitivity"][-1]
    _, again, *_ = prepare(path, ["mu_w"], bounds=bounds, backend="petsc", **TINY)
    again.rtol, again.atol = last["rtol"], last["atol"]
    again.load_log(log)
    jac = again.derivatives(np.array([last["x"]["mu_w"]]))
    assert again.runs == 0 and np.all(np.isfinite(jac)) and np.all(jac < 0)


def test_sensitivities_are_refused_in_the_dae_form(tmp_path):
    """The channel's parameter derivatives are the ODE form's: the DAE form
    is refused before anything runs, naming the allowed form."""
    path = tmp_path / "q.csv"
    path.write_text("theta,Q,sigma\n28,9.1,0.1\n")
    with pytest.raises(InputError, match=r"allowed --form ode \(got --form dae\)"):
        prepare(path, ["mu_w"], backend="petsc", form="dae", jacobian="sensitivities", **TINY)
