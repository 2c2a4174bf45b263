"""The members of an ensemble (``granular-flow ensemble``): which of the
model's parameters vary, between which bounds, and how they are sampled
(a Latin hypercube, a plain random sample, or a full grid), checked before
anything is written.

Units as in ``granular-flow run``: the friction coefficients mu_w, mu_s,
mu_2 and the constant I0 are dimensionless, the angle is in degrees."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .config import RunConfig

#: The parameters an ensemble may vary, and the flag of ``granular-flow
#: run`` that sets each (whose range applies).
PARAMETERS = {"mu_w": "--mu-w", "mu_s": "--mu-s", "mu_2": "--mu-2", "I0": "--I0",
              "angle": "--angle"}
#: How the members are placed in the box of the bounds.
DESIGNS = ("lhs", "random", "grid")
#: The largest ensemble one command runs (each member is a folder).
MAX_MEMBERS = 100_000


@dataclass(frozen=True)
class Design:
    """The sample: ``bounds`` ``((name, low, high), ...)`` in the order
    given, ``method`` one of :data:`DESIGNS`, ``samples`` (members of
    ``lhs`` and ``random``), ``levels`` (values per parameter of ``grid``,
    evenly spaced from low to high) and ``seed`` (of ``lhs`` and
    ``random``)."""

    bounds: tuple
    method: str = "lhs"
    samples: int = 16
    levels: int = 3
    seed: int = 0

    @property
    def names(self) -> tuple:
        return tuple(name for name, _, _ in self.bounds)

    def points(self) -> np.ndarray:
        """The members' parameter values, ``(members, parameters)``, in the
        parameters' own units."""
        low = np.array([lo for _, lo, _ in self.bounds], float)
        high = np.array([hi for _, _, hi in self.bounds], float)
        k = len(self.bounds)
        if self.method == "grid":
            axes = [np.linspace(lo, hi, self.levels) if self.levels > 1 else
                    np.array([(lo + hi) / 2]) for lo, hi in zip(low, high)]
            mesh = np.meshgrid(*axes, indexing="ij")
            return np.stack([m.ravel() for m in mesh], axis=1)
        if self.method == "lhs":
            from scipy.stats import qmc

            unit = qmc.LatinHypercube(d=k, rng=np.random.default_rng(self.seed)).random(
                self.samples)
        else:
            unit = np.random.default_rng(self.seed).random((self.samples, k))
        return low + unit * (high - low)

    def describe(self) -> dict:
        return {"method": self.method, "seed": self.seed if self.method != "grid" else None,
                "samples": self.samples if self.method != "grid" else None,
                "levels": self.levels if self.method == "grid" else None,
                "bounds": {name: [lo, hi] for name, lo, hi in self.bounds}}


def parse_vary(text: str, flag: str = "--vary") -> tuple:
    """``NAME=LOW:HIGH`` as ``(name, low, high)``; an :class:`InputError`
    naming ``flag`` on a malformed, unknown or reversed one."""
    allowed = ", ".join(PARAMETERS)
    m = re.fullmatch(r"\s*([A-Za-z_0-9]+)\s*=\s*([^:]+):([^:]+)\s*", str(text))
    if not m:
        raise InputError(f"{flag} {text!r} is malformed: expected NAME=LOW:HIGH with NAME one "
                         f"of {allowed} (e.g. mu_w=0.2:0.3)")
    name = m.group(1)
    if name not in PARAMETERS:
        raise InputError(f"{flag} {text!r}: {name!r} is not a parameter an ensemble varies: "
                         f"allowed {allowed}")
    try:
        low, high = float(m.group(2)), float(m.group(3))
    except ValueError:
        raise InputError(f"{flag} {text!r}: the bounds must be numbers (NAME=LOW:HIGH)") \
            from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise InputError(f"{flag} {text!r}: the bounds of {name} are reversed or equal: "
                         f"allowed finite LOW < HIGH")
    return name, low, high


def make_design(vary, method: str = "lhs", samples: int = 16, levels: int = 3,
                seed: int = 0, flags: dict | None = None) -> Design:
    """A checked :class:`Design`.  ``vary``: ``NAME=LOW:HIGH`` texts or
    ``(name, low, high)`` tuples or a mapping ``name -> (low, high)``.
    ``flags``: how the inputs are named in messages (the command line's
    flags; the keywords of :func:`~.ensemble_run.ensemble` otherwise)."""
    say = {"vary": "--vary", "design": "--design", "samples": "--samples",
           "levels": "--levels", "seed": "--seed", **(flags or {})}
    if isinstance(vary, dict):
        vary = [(name, *bounds) for name, bounds in vary.items()]
    bounds = []
    for entry in vary or ():
        if isinstance(entry, str):
            bounds.append(parse_vary(entry, say["vary"]))
        else:
            name, low, high = entry
            bounds.append(parse_vary(f"{name}={float(low)!r}:{float(high)!r}", say["vary"]))
    if not bounds:
        raise InputError(f"{say['vary']} is required: allowed NAME=LOW:HIGH, repeatable, with "
                         f"NAME one of {', '.join(PARAMETERS)}")
    twice = sorted({n for n, _, _ in bounds if [b[0] for b in bounds].count(n) > 1})
    if twice:
        raise InputError(f"{say['vary']} {', '.join(twice)} given twice: allowed each "
                         f"parameter once")
    if method not in DESIGNS:
        raise InputError(f"{say['design']} {method!r} is unknown: allowed {', '.join(DESIGNS)}")
    for key, value in (("samples", samples), ("levels", levels)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"{say[key]} = {value!r} is invalid: allowed an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"{say['seed']} = {seed!r} is invalid: allowed an integer >= 0")
    members = int(levels) ** len(bounds) if method == "grid" else int(samples)
    if members > MAX_MEMBERS:
        raise InputError(f"the ensemble has {members} members: allowed at most {MAX_MEMBERS} "
                         f"(fewer {say['levels'] if method == 'grid' else say['samples']})")
    return Design(tuple(bounds), method, int(samples), int(levels), int(seed))


@dataclass(frozen=True)
class CheckedEnsemble:
    """A checked ensemble: the base configuration (checked), the design,
    its points ``(members, parameters)`` and each member's checked
    configuration and channel."""

    config: RunConfig
    design: Design
    points: np.ndarray
    members: tuple          # (RunConfig, ChannelParams) per member


def check_ensemble(config: RunConfig, design: Design, flag: str = "--vary") -> CheckedEnsemble:
    """Every member checked as ``granular-flow run`` checks a run, before
    anything is written: first each bound alone (the other parameters as
    the scene and flags set them), then every member (a combination may
    break a rule that no bound does: mu_2 > mu_s).  An :class:`InputError`
    names ``flag``, the parameter and the range ``run`` allows.  A varied
    parameter overrides the scene's value."""
    from .validate import check_run

    if "angle" not in design.names and config.inclination.angle is None:
        raise InputError("--angle is required: allowed degrees in (0, 90), or "
                         f"{flag} angle=LOW:HIGH, or a scene file that sets [inclination] "
                         f"angle")
    if config.inclination.steps or config.inclination.ramp:
        raise InputError("--angle-step and --angle-ramp are for run: an ensemble's members "
                         "each hold one angle")
    for name, low, high in design.bounds:
        for value in (low, high):
            _checked(config, {name: value}, f"{flag} {name}={low:g}:{high:g}", check_run)
    points = design.points()
    members = []
    for i, row in enumerate(points):
        values = dict(zip(design.names, (float(v) for v in row)))
        words = ", ".join(f"{n} = {v:.6g}" for n, v in values.items())
        members.append(_checked(config, values, f"{flag}: member {i} ({words})", check_run))
    return CheckedEnsemble(config, design, points, tuple(members))


def _checked(config: RunConfig, values: dict, where: str, check_run):
    """``(config, params)`` of one member, checked; an :class:`InputError`
    that says ``where``."""
    import contextlib
    import dataclasses
    import io

    # the varied values count as given, so that a refusal names them (mu_s
    # above the scene's mu_2 is said as mu_s's range)
    member = dataclasses.replace(config.replace(**values),
                                 given=config.given | frozenset(values))
    try:
        with contextlib.redirect_stderr(io.StringIO()):     # the base's warnings, said once
            checked = check_run(member)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
    return checked.config, checked.params[0]
