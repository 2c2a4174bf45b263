"""Synthetic data for the fit's tests, made by the product's own model on
a tiny grid (model units: Q in d sqrt(g d), Vs in sqrt(g d), t in
sqrt(d/g)); a CSV in the layout ``granular-flow fit --data`` reads."""
from __future__ import annotations

import numpy as np

from problems.granular.studies.fit import prepare

PAPER_ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)
#: A tiny grid and a short run: each run a tenth of a second.
TINY = {"grid": (4, 12), "t_end": 100.0}
#: The relative standard deviation given to every synthetic value.
RELATIVE_SIGMA = 0.01


def steady_q(tmp_path, truth: dict, angles=PAPER_ANGLES, bounds=None, **settings):
    """The model's Q at ``t_end`` at each angle for the parameters ``truth``,
    on the grid the fit will use (``bounds`` fix its depth)."""
    template = tmp_path / "template.csv"
    template.write_text("theta,Q,sigma\n" + "".join(f"{a},1,1\n" for a in angles))
    _, model, *_ = prepare(template, list(truth), bounds=bounds, **{**TINY, **settings})
    return model.predict([np.array(list(truth.values()))])[0]


def series(tmp_path, truth: dict, angles, times, bounds=None, **settings):
    """The model's Vs(t) and Q(t) at ``times`` at each angle: rows of
    (theta, t, Vs, Q)."""
    template = tmp_path / "template.csv"
    rows = "".join(f"{a},{t},1,1\n" for a in angles for t in times)
    template.write_text("theta,t,Vs,Q\n" + rows)
    data, model, *_ = prepare(template, list(truth), bounds=bounds, **{**TINY, **settings})
    values = model.predict([np.array(list(truth.values()))])[0]
    out = {}
    for p, v in zip(data.points, values):
        out.setdefault((p.theta, p.t), {})[p.observable] = v
    return [(a, t, out[(a, t)]["Vs"], out[(a, t)]["Q"]) for a in angles for t in times]


def write_steady(path, angles, q, rng=None):
    """``theta,Q,sigma`` with sigma = RELATIVE_SIGMA Q, plus a normal draw of
    sigma when ``rng`` is given."""
    sigma = RELATIVE_SIGMA * np.asarray(q)
    noisy = q if rng is None else q + rng.normal(0.0, sigma)
    path.write_text("theta,Q,sigma\n" + "".join(
        f"{a},{float(v)!r},{float(s)!r}\n" for a, v, s in zip(angles, noisy, sigma)))
    return path


def write_series(path, rows, rng=None):
    """``theta,t,Vs,Q,sigma_Vs,sigma_Q`` with relative sigmas (and noise)."""
    lines = ["theta,t,Vs,Q,sigma_Vs,sigma_Q"]
    for a, t, vs, q in rows:
        s_vs, s_q = RELATIVE_SIGMA * vs, RELATIVE_SIGMA * q
        if rng is not None:
            vs, q = vs + rng.normal(0, s_vs), q + rng.normal(0, s_q)
        lines.append(f"{a},{t},{float(vs)!r},{float(q)!r},{float(s_vs)!r},{float(s_q)!r}")
    path.write_text("\n".join(lines) + "\n")
    return path
