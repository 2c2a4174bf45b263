"""The hand-written baseline of benchmarks/bench.py solves the same PDE: on
uniform grids of 0.5 d and 0.25 d at 28 deg up to t = 20 its error against
the converged solution shrinks with the cell size, and it agrees with the
product's own run on the same grid more closely than either agrees with the
converged solution (what separates them is discretisation error, not a
different model).

Measured (t in [1, 20], largest relative error, rtol 1e-4 for the baseline,
IDA rtol 1e-6 for the product):

| grid | baseline Vs | baseline Q | product Vs | product Q | baseline vs product Vs | Q |
|---|---|---|---|---|---|---|
| 0.5 d | 0.85 % | 2.58 % | 1.23 % | 1.71 % | 0.38 % | 0.86 % |
| 0.25 d | 0.28 % | 1.24 % | 0.39 % | 0.89 % | 0.12 % | 0.35 % |
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import mol
from benchmarks import handwritten_channel as hc
from problems.granular import ChannelParams, GranularChannel

CONVERGED = Path(__file__).resolve().parents[3] / "problems/granular/data/converged.json"
T_END = 20.0
GRIDS = (0.5, 0.25)


@pytest.fixture(scope="module")
def runs():
    data = json.loads(CONVERGED.read_text())
    t = np.asarray(data["t"])
    keep = t <= T_END
    times, ref = t[keep], data["angles"]["28"]
    sel = times >= 1.0
    out = {"ref": {k: np.asarray(ref[k])[keep][sel] for k in ("Vs", "Q")}}
    with np.errstate(under="ignore"):
        for h in GRIDS:
            b = hc.solve(28.0, h, times, rtol=1e-4, atol=1e-8)
            p = ChannelParams(28.0).with_(ny=b["ny"], nz=b["nz"])
            s = mol.solve(GranularChannel(p), times, method="ida", rtol=1e-6, atol=1e-10)
            assert s.success, s.message
            out[h] = {"base": {k: np.asarray(b[k])[sel] for k in ("Vs", "Q")},
                      "product": {k: np.asarray(s[k])[sel] for k in ("Vs", "Q")}}
    return out


def rel(a, b) -> float:
    return float(np.max(np.abs(a / b - 1)))


@pytest.mark.parametrize("key", ["Vs", "Q"])
def test_error_shrinks_with_the_cell_size(runs, key):
    coarse, fine = (rel(runs[h]["base"][key], runs["ref"][key]) for h in GRIDS)
    assert coarse / fine >= 1.6          # measured 3.1 (Vs), 2.1 (Q): first order or better
    assert coarse <= 0.03                # measured 0.85 %, 2.58 %
    assert fine <= 0.015                 # measured 0.28 %, 1.24 %


@pytest.mark.parametrize("h", GRIDS)
@pytest.mark.parametrize("key", ["Vs", "Q"])
def test_closer_to_the_product_on_the_same_grid_than_to_the_pde(runs, h, key):
    base, prod, ref = runs[h]["base"][key], runs[h]["product"][key], runs["ref"][key]
    # measured ratios 0.39-0.50
    assert rel(base, prod) <= 0.6 * min(rel(base, ref), rel(prod, ref))


@pytest.mark.parametrize("key", ["Vs", "Q"])
def test_difference_from_the_product_shrinks_with_the_cell_size(runs, key):
    coarse, fine = (rel(runs[h]["base"][key], runs[h]["product"][key]) for h in GRIDS)
    assert coarse / fine >= 1.8          # measured 3.1 (Vs), 2.5 (Q)


def test_sparsity_pattern_holds_every_dependency():
    ch = hc.Channel(28.0, 2.0)                        # 5 x 18 cells
    rng = np.random.default_rng(0)
    z = (np.arange(ch.nz) + 0.5) * ch.hz
    u = (np.maximum(0.0, 6.0 - z)[:, None] * (1.0 + 0.1 * rng.random((ch.nz, ch.ny)))).ravel()
    f0 = ch.rhs(0.0, u)
    dense = np.empty((ch.n, ch.n))
    for j in range(ch.n):
        v = u.copy()
        v[j] += 1e-3
        dense[:, j] = ch.rhs(0.0, v) - f0
    pattern = ch.sparsity().toarray() != 0
    assert not np.any(dense[~pattern])                 # nothing read outside the stencil
    assert pattern.sum() == (3 * ch.ny - 2) * (3 * ch.nz - 2)   # the 3 x 3 box
