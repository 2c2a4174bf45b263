"""The stored converged solution of the channel PDE (``data/converged.json``,
made by ``scripts/converged_solution.py``; how it is computed:
:mod:`problems.granular.studies.converged`) and a run's errors against it.

The application reads it for ``--target-error`` and ``--error-estimate``
(:mod:`.error_model`); the studies compute it where the table has no entry.
Units: velocity in sqrt(g d), Q in d sqrt(g d), h in d, times in sqrt(d/g).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from ..model.params import ChannelParams

#: The folder of the package ``problems.granular`` (its ``data/``).
PACKAGE_DIR = Path(__file__).resolve().parents[1]
#: Output times of the stored converged solution (sqrt(d/g)).
TIMES = (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 150.0, 200.0)
#: The paper's seven angles, where the package stores the converged solution.
ANGLES = (26.1, 27.03, 28.0, 28.85, 29.5, 31.2, 32.15)
#: Errors against the PDE are taken over the output times from this one on.
ERROR_FROM = 1.0
KEYS = ("Vs", "Q", "h")


@dataclass(frozen=True)
class Converged:
    """The converged Vs, Q, h at ``times`` with their absolute uncertainty
    (velocity in sqrt(g d), Q in d sqrt(g d), h in d)."""

    angle_deg: float
    times: np.ndarray
    values: dict
    uncertainty: dict
    source: str

    def __getitem__(self, key: str) -> np.ndarray:
        return self.values[key]

    def relative_uncertainty(self, key: str, since: float = ERROR_FROM) -> float:
        """Largest relative uncertainty of ``key`` over the times from ``since``."""
        sel = self.times >= since
        return float(np.max(self.uncertainty[key][sel] / np.abs(self.values[key][sel])))


@lru_cache(maxsize=1)
def stored() -> dict:
    """The package's table (``data/converged.json``)."""
    text = (PACKAGE_DIR / "data" / "converged.json").read_text()
    return json.loads(text)


def _default_scene(params: ChannelParams) -> bool:
    """True when ``params`` differs from the default scene at its angle only
    in the grid and the integration (the stored table is for the default
    scene)."""
    grid = ("ny", "nz", "spacing", "surface_spacing", "wall_spacing", "centre_spacing",
            "bed_spacing", "growth", "layer")
    base = ChannelParams(params.angle_deg)
    return all(getattr(params, f) == getattr(base, f) for f in params.__dataclass_fields__
               if f not in grid + ("extra",))


def from_table(angle_deg: float, times) -> Converged | None:
    """The stored converged solution at ``times``, or None when the angle
    or one of the times is not in the table."""
    data = stored()
    entry = data["angles"].get(f"{angle_deg:g}")
    table_t = np.array(data["t"])
    idx = [int(np.flatnonzero(np.isclose(table_t, t, rtol=0, atol=1e-12))[0])
           if np.isclose(table_t, t, rtol=0, atol=1e-12).any() else -1 for t in times]
    if entry is None or -1 in idx:
        return None
    return Converged(angle_deg=angle_deg, times=np.asarray(times, float),
                     values={k: np.asarray(entry[k])[idx] for k in KEYS},
                     uncertainty={k: np.asarray(entry[f"{k}_uncertainty"])[idx] for k in KEYS},
                     source="the package's table (data/converged.json)")




def pde_errors(values: dict, reference: Converged, since: float = ERROR_FROM,
               keys=("Vs", "Q")) -> dict:
    """Largest relative error of each observable in ``values`` (arrays at
    ``reference.times``) over the times from ``since``."""
    sel = reference.times >= since
    return {k: float(np.max(np.abs(np.asarray(values[k], float)[sel] / reference[k][sel] - 1)))
            for k in keys}
