"""Bagnold's steady profile without side walls (known answer 1): the exact
steady flow of the rheology on an inclined layer of infinite width, which
the channel approaches as its walls vanish (the verification tests and the
stress suite's "walls vanish" case check against it)."""
from __future__ import annotations

import math

import numpy as np


def bagnold_profile(z, H: float, angle_deg: float, mu_s: float, mu_2: float, I0: float,
                    phi: float):
    """``V(z) = (2/3) I_t sqrt(phi cos(theta)) (H^(3/2) - z^(3/2))`` with
    ``I_t = I0 (tan(theta) - mu_s) / (mu_2 - tan(theta))`` (velocity in sqrt(g d),
    z and H in d); valid for ``mu_s < tan(theta) < mu_2``."""
    tan = math.tan(math.radians(angle_deg))
    if not mu_s < tan < mu_2:
        raise ValueError("Bagnold's steady profile needs mu_s < tan(theta) < mu_2")
    i_t = I0 * (tan - mu_s) / (mu_2 - tan)
    cos = math.cos(math.radians(angle_deg))
    z = np.asarray(z, dtype=float)
    return (2.0 / 3.0) * i_t * math.sqrt(phi * cos) * (H ** 1.5 - z ** 1.5)
