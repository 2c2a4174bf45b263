"""The measured data a fit is made against (``granular-flow fit --data``):
read, checked line by line, and converted to model units.

Two layouts, told apart by their header (the first line that is not a
comment; lines starting with ``#`` are comments and blank lines are skipped,
but both count in the line numbers the messages give):

* steady flow rates: ``theta,Q[,sigma][,W]``: the steady flow rate per
  unit width at each inclination;
* time series: ``theta,t,Vs,Q[,sigma][,sigma_Vs][,sigma_Q][,W]``, at least
  one of ``Vs`` and ``Q``; an empty cell of ``Vs`` or ``Q`` is a value not
  measured at that time (the other one must then be there).

``theta`` is in degrees; ``W`` (optional) the channel width of that point.
``sigma`` is the standard deviation of each value (of both ``Vs`` and ``Q``
in a time series unless ``sigma_Vs`` / ``sigma_Q`` give them apart);
without any sigma the points weigh the same and the covariance is scaled by
the residuals' variance (chi2 / dof).

Units (``units``): ``model``: t in sqrt(d/g), Vs in sqrt(g d), Q in
d sqrt(g d), W in d; ``si``: t in s, Vs in m/s, Q in m^2/s, W in m,
converted with the model's own d and g (:mod:`..model.params`: d = 0.53 mm,
g = 9.81 m/s^2), the scales ``run.nc`` and ``units.csv`` state.
"""
from __future__ import annotations

import csv
import hashlib
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model.params import GRAIN_DIAMETER_M, TIME_UNIT_S, VELOCITY_UNIT_M_S

STEADY, SERIES = "steady", "series"
UNITS = ("model", "si")
#: Every column a data file may have.
COLUMNS = ("theta", "t", "Vs", "Q", "sigma", "sigma_Vs", "sigma_Q", "W")
#: SI -> model factor per column (divide an SI value by it); theta stays degrees.
SI_SCALE = {"t": TIME_UNIT_S, "Vs": VELOCITY_UNIT_M_S, "Q": VELOCITY_UNIT_M_S * GRAIN_DIAMETER_M,
            "W": GRAIN_DIAMETER_M}
SI_UNITS = {"t": "s", "Vs": "m/s", "Q": "m^2/s", "W": "m"}
MODEL_UNITS = {"t": "sqrt(d/g)", "Vs": "sqrt(g d)", "Q": "d sqrt(g d)", "W": "d"}


@dataclass(frozen=True)
class Point:
    """One measured value in model units: the observable (``Vs`` or ``Q``),
    its value and standard deviation, the angle (degrees), the time
    (sqrt(d/g); ``None`` for a steady value), the width (d; ``None``: the
    scene's) and the file's line it came from."""

    observable: str
    theta: float
    value: float
    sigma: float
    t: float | None
    width: float | None
    line: int


@dataclass(frozen=True)
class FitData:
    """The checked data of a fit: its points, the layout (``steady`` or
    ``series``), whether sigma was given, the file, its units and the hash
    of its bytes (a resumed fit checks it)."""

    points: tuple
    layout: str
    weighted: bool
    path: str
    units: str
    sha256: str
    columns: tuple = field(default=())

    def groups(self) -> list[tuple[float, float | None]]:
        """The distinct (theta, width) runs the points need, in file order."""
        seen = []
        for p in self.points:
            key = (p.theta, p.width)
            if key not in seen:
                seen.append(key)
        return seen

    @property
    def values(self) -> np.ndarray:
        return np.array([p.value for p in self.points])

    @property
    def sigmas(self) -> np.ndarray:
        return np.array([p.sigma for p in self.points])


def _number(text: str, where: str, column: str, *, positive: bool = False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}, column {column}: {text!r} is not a number: allowed a finite "
                         f"number{' > 0' if positive else ''}") from None
    if not math.isfinite(value):
        raise InputError(f"{where}, column {column}: {text} is invalid: allowed a finite number"
                         f"{' > 0' if positive else ''} (no NaN or infinity)")
    if positive and not value > 0:
        raise InputError(f"{where}, column {column}: {text} is invalid: allowed a number > 0")
    return value


def read_data(path, units: str = "model", flag: str = "--data") -> FitData:
    """Read and check a data file (module docstring).  Raises
    :class:`InputError` naming the file's line and column on a missing or
    unknown column, a value that is not a finite number, sigma <= 0, theta
    outside (0, 90), a time < 0 or a width <= 0."""
    if units not in UNITS:
        raise InputError(f"--units {units!r} is invalid: allowed {' or '.join(UNITS)}")
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"{flag} {path} cannot be read: {exc.strerror}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(f"{flag} {path} is not UTF-8 text: allowed a CSV file") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise InputError(f"{flag} {path} holds no header: allowed a CSV file whose first line "
                         f"is theta,Q[,sigma] or theta,t,Vs,Q[,sigma]")
    header_line, header = lines[0][0], [c.strip() for c in next(csv.reader([lines[0][1]]))]
    where_header = f"{flag} {path} line {header_line}"
    for c in header:
        if c not in COLUMNS:
            raise InputError(f"{where_header}: column {c!r} is unknown: allowed "
                             f"{', '.join(COLUMNS)}")
        if header.count(c) > 1:
            raise InputError(f"{where_header}: column {c} appears twice: allowed each once")
    layout = SERIES if "t" in header else STEADY
    required = ("theta", "t") if layout == SERIES else ("theta", "Q")
    for c in required:
        if c not in header:
            raise InputError(f"{where_header}: column {c} is missing: allowed a header "
                             f"theta,Q[,sigma][,W] (steady) or theta,t,Vs,Q[,sigma] (series)")
    if layout == SERIES and not {"Vs", "Q"} & set(header):
        raise InputError(f"{where_header}: column Vs or Q is missing: a time series needs at "
                         f"least one of them")
    if layout == STEADY and {"Vs", "sigma_Vs", "sigma_Q"} & set(header):
        extra = sorted({"Vs", "sigma_Vs", "sigma_Q"} & set(header))[0]
        raise InputError(f"{where_header}: column {extra} needs a time series: allowed with "
                         f"column t")
    weighted = any(c in header for c in ("sigma", "sigma_Vs", "sigma_Q"))
    scale = SI_SCALE if units == "si" else {}
    points = []
    for n, line in lines[1:]:
        where = f"{flag} {path} line {n}"
        cells = [c.strip() for c in next(csv.reader([line]))]
        if len(cells) != len(header):
            raise InputError(f"{where}: {len(cells)} values for {len(header)} columns "
                             f"({','.join(header)}): allowed one value per column")
        row = dict(zip(header, cells))
        theta = _number(row["theta"], where, "theta")
        if not 0 < theta < 90:
            raise InputError(f"{where}, column theta: {row['theta']} is invalid: allowed "
                             f"degrees in (0, 90)")
        t = None
        if layout == SERIES:
            t = _number(row["t"], where, "t") / scale.get("t", 1.0)
            if t < 0:
                raise InputError(f"{where}, column t: {row['t']} is invalid: allowed a time >= 0")
        width = None
        if "W" in row:
            width = _number(row["W"], where, "W", positive=True) / scale.get("W", 1.0)
        measured = [k for k in ("Vs", "Q") if k in row and (row[k] != "" or layout == STEADY)]
        if not measured:
            raise InputError(f"{where}, column {'Vs and Q' if len(header) else 'Q'}: both empty: "
                             f"allowed a value of Vs or Q (or both)")
        for k in measured:
            value = _number(row[k], where, k) / scale.get(k, 1.0)
            sigma_column = f"sigma_{k}" if f"sigma_{k}" in row else "sigma"
            if sigma_column in row:
                sigma = _number(row[sigma_column], where, sigma_column, positive=True) \
                    / scale.get(k, 1.0)
            else:
                sigma = 1.0
            points.append(Point(k, theta, value, sigma, t, width, n))
    if not points:
        raise InputError(f"{flag} {path} holds a header and no data: allowed at least one row")
    return FitData(tuple(points), layout, weighted, str(path), units,
                   hashlib.sha256(raw).hexdigest(), tuple(header))


def check_against_model(data: FitData, params_at, fitted: dict, flag: str = "--data") -> None:
    """Every angle of ``data`` above the flow threshold (``tan theta >
    mu_s``, :attr:`ChannelParams.below_threshold`) for every mu_s the fit may
    try, and, for steady data, below the limit of steady flows (``tan theta
    < mu_2``); ``params_at(theta, width)``: the channel at the start values;
    ``fitted``: name -> (low, high) bounds of the fitted parameters."""
    for p in data.points:
        channel = params_at(p.theta, p.width)
        mu_s = fitted.get("mu_s", (channel.mu_s, channel.mu_s))[1]
        where = f"{flag} {data.path} line {p.line}, column theta"
        if math.tan(math.radians(p.theta)) <= mu_s:
            threshold = math.degrees(math.atan(mu_s))
            bounded = " (the upper bound of mu_s)" if "mu_s" in fitted else ""
            raise InputError(f"{where}: {p.theta:g} deg is below the flow threshold "
                             f"tan(theta) <= mu_s = {mu_s:.4g}{bounded}, where no flow "
                             f"develops: allowed angles above {threshold:.4g} deg")
        mu_2 = fitted.get("mu_2", (channel.mu_2, channel.mu_2))[0]
        if data.layout == STEADY and math.tan(math.radians(p.theta)) >= mu_2:
            limit = math.degrees(math.atan(mu_2))
            raise InputError(f"{where}: {p.theta:g} deg has no steady state (tan(theta) >= "
                             f"mu_2 = {mu_2:.4g}): allowed angles below {limit:.4g} deg for "
                             f"steady flow rates")
