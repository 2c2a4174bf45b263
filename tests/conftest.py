from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(autouse=True)
def _strict_floats():
    """Floating-point warnings in the model are errors (py-pde's practice)."""
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        yield


def fit_order(h, err) -> float:
    """Least-squares slope of log(err) against log(h)."""
    return float(np.polyfit(np.log(h), np.log(err), 1)[0])
