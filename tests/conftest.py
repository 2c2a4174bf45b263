from __future__ import annotations

import math

import numpy as np
import pytest

from problems.granular import ChannelParams


@pytest.fixture(autouse=True)
def _strict_floats():
    """Floating-point warnings in the model are errors (py-pde's practice)."""
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        yield


def fit_order(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])


def coarse(angle, **kw) -> ChannelParams:
    """The scene at ``angle`` on a coarse grid: 10 cells across the half
    channel (0.95 d), 1 d in depth."""
    p = ChannelParams(angle, **kw)
    return p.with_(ny=kw.get("ny", 10), nz=kw.get("nz", int(math.ceil(p.H))))
