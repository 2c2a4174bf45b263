"""Scenes: one configured run described in a TOML file.

A scene file has the sections below; every key is optional (its default is
the command line's) and an unknown section or key is an error that names it.
Lengths are in grain diameters d, times in sqrt(d/g) (see ``model/params.py``)::

    name = "paper-28.0"
    description = "Fig. 3 of the paper: 28 degrees"

    [geometry]
    width = 19.0            # W in d
    depth = "auto"          # H in d, or "auto": max(2 z_c + 10, 20) from the scene
    channel = "half"        # "half" (symmetric walls, y in [0, W/2]) or "full"

    [walls]
    present = true          # false: no side walls (a 1-D column in z)
    mu_w = 0.2327           # Coulomb friction on the glass

    [material]
    mu_s = 0.3819
    mu_2 = 0.6436
    I0 = 0.279
    phi = 0.6

    [inclination]
    angle = 28.0            # degrees
    steps = [[100.0, 20.0]] # the angle jumps to 20 deg at t = 100
    ramp = [[50.0, 30.0]]   # or: linear from `angle` at t = 0 to 30 deg at t = 50

    [numerics]
    grid = "auto"           # the graded grid below; or [ny, nz]: a uniform grid
    spacing = 0.125         # graded grid (d): cells through the flowing layer,
    surface_spacing = 0.05  #   at the free surface,
    wall_spacing = 0.1      #   at the side wall,
    centre_spacing = 0.75   #   toward the symmetry plane,
    bed_spacing = 1.0       #   largest in the static bed;
    growth = 1.2            #   largest ratio of neighbouring cells
    delta = 1e-7
    eps = 1e-7
    backend = "ida"
    form = "auto"           # "ode", "dae" or "auto"
    rtol = 1e-4             # default: 1e-4 (atol 1e-8) for ida and petsc, 1e-6 (1e-10) otherwise
    atol = 1e-8
    options = { max_order = 5 }
    reduce = true           # build the 1-D column without wall friction

    [output]
    t_end = 200.0
    times = "auto"          # or a list of output times
    observables = ["Vs", "Q", "h", "lambda", "V_wall", "V_centre", "z_front"]
    fields = false          # true: V(y, z) at every output time; or a list of times
    stop = "end"            # or "steady"
    steady_rate = 1e-4      # per time unit, with stop = "steady"
    steady_window = 20.0
    formats = ["csv", "netcdf"]
    plots = true
    figures = "summary"     # or "all": also Vs, Q, h and the wall profiles
    force = false           # integrate even below the threshold tan(theta) <= mu_s

A scene resolves into the command line's argument names (``dest``), the
inputs of a :class:`~.config.RunConfig`; the command line then overrides it
key by key (:func:`.config.from_inputs`).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .config import FORMATS
from ..model.observables import OBSERVABLE_NAMES

#: The folder of the package ``problems.granular`` (its shipped ``scenes/``).
PACKAGE_DIR = Path(__file__).resolve().parents[1]


class SceneError(ValueError):
    """A scene file that cannot be read, or a key with a value out of range;
    the message names the file and the key."""


class _Bad(ValueError):
    """A value rejected by a converter (the message says what is allowed)."""


# ------------------------------------------------------------------ converters
def _finite(v) -> float | None:
    """``v`` as a float if it is a finite TOML number (not a boolean), else None."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _positive(v) -> float:
    if _finite(v) is None or v <= 0:
        raise _Bad("a finite number > 0")
    return float(v)


def _non_negative(v) -> float:
    if _finite(v) is None or v < 0:
        raise _Bad("a finite number >= 0")
    return float(v)


def _angle(v) -> float:
    if _finite(v) is None or not 0 < v < 90:
        raise _Bad("degrees in the open interval (0, 90)")
    return float(v)


def _unit_open(v) -> float:
    if _finite(v) is None or not 0 < v < 1:
        raise _Bad("a number in the open interval (0, 1)")
    return float(v)


def _auto_or(convert, allowed):
    def conv(v):
        if v == "auto":
            return None
        try:
            return convert(v)
        except _Bad:
            raise _Bad(f'"auto" or {allowed}') from None
    return conv


def _bool(v) -> bool:
    if not isinstance(v, bool):
        raise _Bad("true or false")
    return v


def _choice(*names, mapping=None):
    def conv(v):
        if not isinstance(v, str) or v not in names:
            raise _Bad(" or ".join(f'"{n}"' for n in names))
        return mapping[v] if mapping else v
    return conv


def _string(v) -> str:
    if not isinstance(v, str):
        raise _Bad("a string")
    return v


def _folder_name(v) -> str:
    """A scene's ``name``: the default output folder, so a plain name, never
    a path (no ``/`` or ``\\``, not ``.``, no ``..``, no control character,
    at most 200 characters)."""
    allowed = ("a plain folder name: 1 to 200 characters, no '/' or '\\', not '.', no '..', "
               "no control character")
    if (not isinstance(v, str) or not 0 < len(v) <= 200 or v == "." or ".." in v
            or "/" in v or "\\" in v or any(ord(c) < 32 or 127 <= ord(c) < 160 for c in v)):
        raise _Bad(allowed)
    return v


def _backend(v) -> str:
    import mol

    if not isinstance(v, str) or v not in mol.METHODS:
        raise _Bad(", ".join(f'"{m}"' for m in mol.METHODS))
    return v


def _grid(v):
    if v == "auto":
        return None
    if (isinstance(v, list) and len(v) == 2 and all(isinstance(x, int) and not isinstance(x, bool)
                                                    for x in v) and v[0] >= 2 and v[1] >= 3):
        return (v[0], v[1])
    raise _Bad('"auto" or [ny, nz], integers with ny >= 2 and nz >= 3')


def _steps(v):
    allowed = "a list of [time, degrees] pairs, times > 0 increasing, degrees in (0, 90)"
    if not isinstance(v, list):
        raise _Bad(allowed)
    out = []
    for pair in v:
        if not (isinstance(pair, list) and len(pair) == 2):
            raise _Bad(allowed)
        t, deg = (_finite(x) for x in pair)
        if t is None or deg is None or t <= 0 or not 0 < deg < 90 or (out and t <= out[-1][0]):
            raise _Bad(allowed)
        out.append((t, deg))
    return out


def _times(v):
    if v == "auto":
        return None
    allowed = '"auto" or a list of increasing times >= 0'
    if not isinstance(v, list) or not v:
        raise _Bad(allowed)
    out = [_finite(x) for x in v]
    if any(x is None or x < 0 for x in out) or any(b <= a for a, b in zip(out, out[1:])):
        raise _Bad(allowed)
    return out


def _observables(v):
    allowed = f"a list of names from {', '.join(OBSERVABLE_NAMES)}"
    if not isinstance(v, list) or not all(isinstance(x, str) and x in OBSERVABLE_NAMES for x in v):
        raise _Bad(allowed)
    return list(v)


def _fields(v):
    if isinstance(v, bool):
        return "all" if v else "none"
    try:
        return _times(v)
    except _Bad:
        raise _Bad("true, false or a list of increasing times >= 0") from None


def _formats(v):
    if not isinstance(v, list) or not v or not all(x in FORMATS for x in v):
        raise _Bad(f"a non-empty list from {', '.join(FORMATS)}")
    return list(dict.fromkeys(v))


def _options(v):
    if not isinstance(v, dict):
        raise _Bad("a table of backend options, e.g. { max_order = 2 }")
    return list(v.items())


@dataclass(frozen=True)
class Key:
    """One scene key: where it lives, the argument it sets, how it is read."""

    section: str            # "" for the top level
    name: str
    dest: str               # the command line's argument name
    convert: Callable
    flag: str | None = None  # the command-line flag that overrides it

    @property
    def label(self) -> str:
        return f"[{self.section}] {self.name}" if self.section else self.name


KEYS = (
    Key("", "name", "scene_name", _folder_name),
    Key("", "description", "scene_description", _string),
    Key("geometry", "width", "width", _positive, "--width"),
    Key("geometry", "depth", "depth", _auto_or(_positive, "a finite number > 0"), "--depth"),
    Key("geometry", "channel", "full_channel",
        _choice("half", "full", mapping={"half": False, "full": True}), "--full-channel"),
    Key("walls", "present", "walls", _bool, "--walls"),
    Key("walls", "mu_w", "mu_w", _non_negative, "--mu-w"),
    Key("material", "mu_s", "mu_s", _positive, "--mu-s"),
    Key("material", "mu_2", "mu_2", _positive, "--mu-2"),
    Key("material", "I0", "I0", _positive, "--I0"),
    Key("material", "phi", "phi", _positive, "--phi"),
    Key("inclination", "angle", "angle", _angle, "--angle"),
    Key("inclination", "steps", "angle_step", _steps, "--angle-step"),
    Key("inclination", "ramp", "angle_ramp", _steps, "--angle-ramp"),
    Key("numerics", "grid", "grid", _grid, "--grid"),
    Key("numerics", "spacing", "spacing", _positive, "--spacing"),
    Key("numerics", "surface_spacing", "surface_spacing", _positive, "--surface-spacing"),
    Key("numerics", "wall_spacing", "wall_spacing", _positive, "--wall-spacing"),
    Key("numerics", "centre_spacing", "centre_spacing", _positive, "--centre-spacing"),
    Key("numerics", "bed_spacing", "bed_spacing", _positive, "--bed-spacing"),
    Key("numerics", "growth", "growth", _positive, "--growth"),
    Key("numerics", "refine", "refine", _positive, "--refine"),
    Key("numerics", "delta", "delta", _positive, "--delta"),
    Key("numerics", "eps", "eps", _positive, "--eps"),
    Key("numerics", "backend", "backend", _backend, "--backend"),
    Key("numerics", "form", "form", _choice("auto", "ode", "dae",
                                            mapping={"auto": None, "ode": "ode", "dae": "dae"}),
        "--form"),
    Key("numerics", "rtol", "rtol", _unit_open, "--rtol"),
    Key("numerics", "atol", "atol", _positive, "--atol"),
    Key("numerics", "dt", "dt", _positive, "--dt"),
    Key("numerics", "options", "option", _options, "--option"),
    Key("numerics", "petsc", "petsc", _string, "--petsc"),
    Key("numerics", "reduce", "reduce", _bool, "--reduce"),
    Key("numerics", "target_error", "target_error", _unit_open, "--target-error"),
    Key("numerics", "error_estimate", "error_estimate", _bool, "--error-estimate"),
    Key("numerics", "initial", "initial", _string, "--initial"),
    Key("numerics", "initial_time", "initial_time", _non_negative, "--initial-time"),
    Key("output", "t_end", "t_end", _positive, "--t-end"),
    Key("output", "times", "times", _times),
    Key("output", "observables", "observables", _observables, "--observables"),
    Key("output", "fields", "fields", _fields, "--fields"),
    Key("output", "stop", "stop", _choice("end", "steady"), "--stop-steady"),
    Key("output", "steady_rate", "steady_rate", _unit_open, "--stop-steady"),
    Key("output", "steady_window", "steady_window", _positive, "--steady-window"),
    Key("output", "formats", "formats", _formats, "--formats"),
    Key("output", "plots", "plots", _bool, "--no-plots"),
    Key("output", "force", "force", _bool, "--force"),
    Key("output", "log_time", "log_time", _bool, "--log-time"),
    Key("output", "plot_format", "plot_format", _choice("png", "pdf", "svg"), "--plot-format"),
    Key("output", "figures", "figures", _choice("summary", "all"), "--plots"),
)
SECTIONS = tuple(dict.fromkeys(k.section for k in KEYS if k.section))
KEY_OF_DEST = {k.dest: k for k in KEYS}


@dataclass
class Scene:
    """A scene read from ``source``: ``values`` maps argument names to
    converted values, ``labels`` maps them to ``"[section] key in FILE"``."""

    source: str
    values: dict
    labels: dict


def read_scene(path_or_name: str | Path) -> Scene:
    """Read a scene file, or a shipped scene by name (see :func:`shipped_scenes`).
    Raises :class:`SceneError` naming the file and the key on any problem."""
    path = resolve_scene_path(path_or_name)
    source = str(path_or_name)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene {source}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SceneError(f"scene {source}: cannot be read: {exc}") from None
    return parse_scene(data, source)


def parse_scene(data: dict, source: str = "scene") -> Scene:
    """Convert a parsed TOML table into a :class:`Scene` (see the module
    docstring for the keys)."""
    values, labels = {}, {}
    by_place = {(k.section, k.name): k for k in KEYS}
    for top, value in data.items():
        if isinstance(value, dict) and top in SECTIONS:
            items = [(top, name, v) for name, v in value.items()]
        elif ("", top) in by_place:
            items = [("", top, value)]
        else:
            allowed = ", ".join([f"[{s}]" for s in SECTIONS] + ["name", "description"])
            raise SceneError(f"scene {source}: {top!r} is not a scene section or key: allowed {allowed}")
        for section, name, v in items:
            key = by_place.get((section, name))
            if key is None:
                names = ", ".join(k.name for k in KEYS if k.section == section)
                raise SceneError(f"scene {source}: [{section}] {name} is not a scene key: allowed {names}")
            try:
                values[key.dest] = key.convert(v)
            except _Bad as exc:
                raise SceneError(f"scene {source}: {key.label} = {v!r} is invalid: allowed {exc}") from None
            labels[key.dest] = f"{key.label} (scene {source})"
    if values.get("walls") is False and values.get("mu_w", 0) != 0:
        raise SceneError(f"scene {source}: [walls] mu_w = {values['mu_w']!r} with present = false: "
                         f"allowed mu_w = 0 or no mu_w (a scene without walls has no wall friction)")
    return Scene(source, values, labels)


# ----------------------------------------------------------- shipped scenes
def _scene_dir() -> Path:
    return PACKAGE_DIR / "scenes"


def shipped_scenes() -> dict[str, Path]:
    """The scenes shipped with the package (the paper's seven angles), by name."""
    paths = _scene_dir().glob("*.toml")
    return {p.stem: p for p in sorted(paths, key=lambda p: (len(p.stem.split("-")), _angle_of(p)))}


def _angle_of(path: Path) -> float:
    try:
        return float(path.stem.rsplit("-", 1)[-1])
    except ValueError:
        return math.inf


def resolve_scene_path(path_or_name: str | Path) -> Path:
    path = Path(path_or_name)
    shipped = shipped_scenes()
    text = str(path_or_name)
    if text in shipped and path.is_file() and text == path.name:
        # a bare name that is both a file here and a shipped scene
        raise SceneError(f"scene {text!r} is ambiguous: a file {text!r} in the current folder "
                         f"and the shipped scene {text}: allowed ./{text} for the file, or "
                         f"{shipped[text]} for the shipped scene")
    if path.is_file():
        return path
    if text in shipped:
        return shipped[text]
    if path.is_dir():
        raise SceneError(f"scene {text!r} is a folder, not a scene file: allowed a scene file "
                         f"(TOML) or one of {', '.join(shipped)}")
    raise SceneError(f"scene {str(path_or_name)!r}: no such file, and not a shipped scene: "
                     f"allowed a path or one of {', '.join(shipped)}")
