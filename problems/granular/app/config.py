"""The single description of a run: :class:`RunConfig`, frozen, in parts
(geometry, walls, material, inclination, numerics, output).

A configuration is filled from a scene file (:mod:`.scene` reads the TOML),
then from the flags a command line actually gave (:func:`from_inputs`), and
checked once (:mod:`.validate`).  It writes itself back as the scene that
ran (:meth:`RunConfig.to_scene`, TOML through tomli-w for ``scene.toml``,
the same dict into ``run.json``).

Units: lengths in grain diameters d, times in sqrt(d/g), angles in degrees.
"""
from __future__ import annotations

from pathlib import Path

import dataclasses
from dataclasses import dataclass, field

from ..model.observables import OBSERVABLE_NAMES
from ..model.params import (DEFAULT_BED_SPACING, DEFAULT_CENTRE_SPACING, DEFAULT_DELTA,
                            DEFAULT_EPS, DEFAULT_GROWTH, DEFAULT_SPACING, DEFAULT_SURFACE_SPACING,
                            DEFAULT_WALL_SPACING, GRID_SIZES, ChannelParams)
from .solver_tuning import DEFAULT_BACKEND

#: Output formats a run can write beside run.json.
FORMATS = ("csv", "netcdf")
#: The forms a channel is integrated in: wall-face velocities from the
#: closure inside the RHS, or as algebraic unknowns.
FORMS = ("ode", "dae")
#: The steady-state rate of ``stop = "steady"`` without a ``steady_rate`` (per time unit).
DEFAULT_STEADY_RATE = 1e-4


@dataclass(frozen=True)
class Geometry:
    """The channel: width W and pile depth H in d (``None``: automatic)."""

    width: float = 19.0
    depth: float | None = None
    full_channel: bool = False


@dataclass(frozen=True)
class Walls:
    """Side walls with Coulomb friction ``mu_w`` (``None``: the default)."""

    present: bool = True
    mu_w: float | None = None


@dataclass(frozen=True)
class Material:
    """The mu(I) rheology's constants (``None``: the defaults of ChannelParams)."""

    mu_s: float | None = None
    mu_2: float | None = None
    I0: float | None = None
    phi: float | None = None


@dataclass(frozen=True)
class Inclination:
    """theta(t) in degrees: ``angle`` at t = 0, then ``steps`` (jumps) or
    ``ramp`` (linear between knots), each ``((t, degrees), ...)`` with t in
    sqrt(d/g)."""

    angle: float | None = None
    steps: tuple = ()
    ramp: tuple = ()

    @property
    def changes(self) -> tuple:
        """The steps or the ramp's knots (at most one of them is set)."""
        return self.steps or self.ramp

    def angles(self) -> list[float]:
        """Every angle the run passes through, the first one first."""
        return [self.angle] + [a for _, a in self.changes]


@dataclass(frozen=True)
class Numerics:
    """Grid (lengths in d), regularisation, solver and its tolerances.
    ``rtol``/``atol`` ``None``: the backend's defaults (filled in by the
    checks); ``solver_options``: the backend options as checked, with
    ``dt`` and ``petsc`` (``None`` before the checks)."""

    grid: tuple | None = None
    spacing: float = DEFAULT_SPACING
    surface_spacing: float = DEFAULT_SURFACE_SPACING
    wall_spacing: float = DEFAULT_WALL_SPACING
    centre_spacing: float = DEFAULT_CENTRE_SPACING
    bed_spacing: float = DEFAULT_BED_SPACING
    growth: float = DEFAULT_GROWTH
    refine: float = 1.0
    delta: float = DEFAULT_DELTA
    eps: float = DEFAULT_EPS
    backend: str = DEFAULT_BACKEND
    form: str | None = None
    rtol: float | None = None
    atol: float | None = None
    dt: float | None = None
    options: tuple = ()
    petsc: str | None = None
    reduce: bool = True
    target_error: float | None = None
    error_estimate: bool = False
    max_unknowns: int | None = None
    initial: str | None = None           # a run folder or run.nc to start from
    initial_time: float | None = None    # its stored field time (None: the last)
    solver_options: dict | None = field(default=None, compare=False)

    @property
    def solve_form(self) -> str:
        """The form the solve uses: the ODE form unless the DAE form is asked
        for, on every backend.  Both forms finish at every rtol from 1e-4 to
        1e-8 at the seven paper angles on the default grid, in about the same
        number of steps; the DAE form costs about 3 times the CPU time (the ODE pattern
        takes the band LU, the DAE form's wider one the sparse LU;
        docs/numerics.md "DAE form")."""
        return self.form or "ode"

    def with_default_tolerances(self) -> "Numerics":
        """The tolerances not given set to the backend's defaults
        (:func:`~.solver_tuning.default_tolerances`)."""
        from .solver_tuning import default_tolerances

        rtol, atol = default_tolerances(self.backend, self.form)
        return dataclasses.replace(self, rtol=rtol if self.rtol is None else self.rtol,
                                   atol=atol if self.atol is None else self.atol)


@dataclass(frozen=True)
class Output:
    """What a run keeps: ``t_end`` and output ``times`` (sqrt(d/g); ``None``:
    the default set), observables (``None``: all), fields (``"none"``,
    ``"all"`` or a list of times), the steady stop (``stop_steady``: a
    relative rate per time unit, ``None``: run to t_end; over
    ``steady_window``), formats, plots (``figures``: ``"summary"`` or
    ``"all"``), and ``force`` (integrate below the threshold)."""

    t_end: float = 200.0
    times: tuple | None = None
    observables: tuple | None = None
    fields: object = "none"
    stop_steady: float | None = None
    steady_window: float = 20.0
    formats: tuple = FORMATS
    plots: bool = True
    figures: str = "summary"        # which figures: "summary" or "all"
    force: bool = False
    log_time: bool = True           # the figures' time axis logarithmic (a run from rest)
    plot_format: str = "png"        # png, pdf or svg


#: Each input's name (the scene key's and the flag's ``dest``) -> (part, field).
FIELD_OF = {
    "scene_name": ("", "name"), "scene_description": ("", "description"),
    "width": ("geometry", "width"), "depth": ("geometry", "depth"),
    "full_channel": ("geometry", "full_channel"),
    "walls": ("walls", "present"), "mu_w": ("walls", "mu_w"),
    **{k: ("material", k) for k in ("mu_s", "mu_2", "I0", "phi")},
    "angle": ("inclination", "angle"), "angle_step": ("inclination", "steps"),
    "angle_ramp": ("inclination", "ramp"),
    **{k: ("numerics", k) for k in ("grid", *GRID_SIZES, "refine", "delta", "eps", "backend",
                                    "form", "rtol", "atol", "dt", "petsc", "reduce",
                                    "target_error", "error_estimate", "max_unknowns",
                                    "initial", "initial_time")},
    "option": ("numerics", "options"),
    **{k: ("output", k) for k in ("t_end", "times", "observables", "fields", "stop_steady",
                                  "steady_window", "formats", "force", "log_time",
                                  "plot_format", "figures")},
    "plots": ("output", "plots"),
}
_TUPLES = {"angle_step", "angle_ramp", "option", "times", "observables", "formats", "grid"}


@dataclass(frozen=True)
class RunConfig:
    """One run, or the runs of a sweep (``inclination.angle`` is then each
    angle in turn, :meth:`at_angle`).  ``labels`` names the inputs a scene
    file set (``dest -> "[section] key (scene FILE)"``) so that an error names
    the key there and the flag otherwise; ``given`` holds every input set by
    the scene or a flag (not by default)."""

    name: str | None = None
    description: str | None = None
    geometry: Geometry = Geometry()
    walls: Walls = Walls()
    material: Material = Material()
    inclination: Inclination = Inclination()
    numerics: Numerics = Numerics()
    output: Output = Output()
    labels: dict = field(default_factory=dict, compare=False)
    given: frozenset = field(default=frozenset(), compare=False)
    #: the channel itself, where a program gives it as parameters (it then
    #: stands for geometry, walls, material and grid)
    channel: ChannelParams | None = None

    @classmethod
    def of(cls, params: ChannelParams, *, backend: str = DEFAULT_BACKEND,
           rtol: float | None = None, atol: float | None = None, t_end: float = 200.0,
           options: dict | None = None, times=None, form: str | None = None, schedule=(),
           ramp=(), stop_steady: tuple[float, float] | None = None, observables=None,
           reduce: bool = True, force: bool = True) -> "RunConfig":
        """A program's configuration: the channel ``params`` (at its initial
        angle), the inclination's ``schedule`` (steps) or ``ramp``, both
        ``((t, degrees), ...)``, ``stop_steady = (rel_rate, window)``,
        ``options`` as the backend takes them, output ``times`` (sqrt(d/g),
        default the standard set to ``t_end``).  ``force`` (default here:
        integrate even below the threshold, as a program asks for)."""
        form = form or None
        if form not in (None, *FORMS):
            raise ValueError(f"form must be one of {', '.join(FORMS)}, got {form!r}")
        if schedule and ramp:
            raise ValueError("an inclination schedule has steps or a ramp, not both")
        if times is not None:
            times = tuple(float(t) for t in times)
            t_end = times[-1]
        rate, window = stop_steady if stop_steady else (None, 20.0)
        numerics = Numerics(backend=backend, form=form, rtol=rtol, atol=atol, reduce=reduce,
                            solver_options=dict(options or {}))
        return cls(
            channel=params,
            inclination=Inclination(params.angle_deg, tuple(map(tuple, schedule)),
                                    tuple(map(tuple, ramp))),
            numerics=numerics.with_default_tolerances(),
            output=Output(t_end=t_end, times=times,
                          observables=None if observables is None else tuple(observables),
                          stop_steady=rate, steady_window=window, force=force))

    def with_channel(self, params: ChannelParams) -> "RunConfig":
        """The same run of another channel (at its initial angle)."""
        return dataclasses.replace(self, channel=params).at_angle(params.angle_deg)

    # ------------------------------------------------------------- access
    def get(self, dest: str):
        """The value of an input by its name (``dest``)."""
        part, name = FIELD_OF[dest]
        return getattr(self if not part else getattr(self, part), name)

    def label(self, dest: str, flag: str) -> str:
        """How to name an input in an error: its scene key if the scene set
        it, else its flag."""
        return self.labels.get(dest, flag)

    def replace(self, **values) -> "RunConfig":
        """A copy with inputs (by ``dest``) replaced."""
        parts: dict = {}
        top = {}
        for dest, value in values.items():
            part, name = FIELD_OF[dest]
            if dest in _TUPLES and isinstance(value, list):
                value = tuple(tuple(v) if isinstance(v, list) else v for v in value)
            if part:
                parts.setdefault(part, {})[name] = value
            else:
                top[name] = value
        for part, changes in parts.items():
            top[part] = dataclasses.replace(getattr(self, part), **changes)
        return dataclasses.replace(self, **top)

    def at_angle(self, angle: float) -> "RunConfig":
        return self.replace(angle=float(angle))

    # ------------------------------------------------------------- the model
    def params(self) -> ChannelParams:
        """The channel at the initial angle, refined as asked (checked by
        :mod:`.validate` first)."""
        if self.channel is not None:
            return self.channel.with_(angle_deg=self.inclination.angle)
        p = self.channel_params()
        return p if self.numerics.refine == 1 else p.refined(self.numerics.refine)

    def channel_params(self, angle: float | None = None) -> ChannelParams:
        """The channel at ``angle`` (default: the initial angle) before any
        refinement: raises :class:`~.params.ParameterError` on a value out of
        range (:mod:`.validate` names the input)."""
        extra = {k: v for k, v in dataclasses.asdict(self.material).items() if v is not None}
        if self.walls.mu_w is not None:
            extra["mu_w"] = self.walls.mu_w
        if not self.walls.present:
            extra["mu_w"] = 0.0
        n = self.numerics
        ny, nz = n.grid if n.grid else (None, None)
        return ChannelParams(angle_deg=self.inclination.angle if angle is None else angle,
                             width=self.geometry.width, depth=self.geometry.depth,
                             delta=n.delta, eps=n.eps, ny=ny, nz=nz,
                             full_channel=self.geometry.full_channel,
                             **{k: getattr(n, k) for k in GRID_SIZES}, **extra)

    # ------------------------------------------------------------- writing
    def to_scene(self, params: ChannelParams) -> dict:
        """The scene as it ran (every key, ``auto`` values resolved where the
        run at ``params`` fixed them), as a TOML-ready nested dict."""
        from .output_folder import folder_label

        n, o, inc = self.numerics, self.output, self.inclination
        # a rerun must build the same grid: the uniform counts, or the graded sizes
        grid = [params.cells_y, params.cells_z] if not params.graded else "auto"
        fields = o.fields
        stop = "steady" if o.stop_steady is not None else "end"
        output = {"t_end": o.t_end, "times": "auto" if o.times is None else list(o.times),
                  "observables": list(o.observables or OBSERVABLE_NAMES),
                  "fields": {"all": True, "none": False}.get(fields, fields)
                  if isinstance(fields, str) else list(fields),
                  "stop": stop, "formats": list(o.formats), "plots": o.plots,
                  "figures": o.figures, "force": o.force,
                  "log_time": o.log_time, "plot_format": o.plot_format}
        if stop == "steady":
            output.update(steady_rate=o.stop_steady, steady_window=o.steady_window)
        numerics = {"grid": grid,
                    **({k: getattr(params, k) for k in GRID_SIZES} if params.graded else {}),
                    "delta": params.delta, "eps": params.eps, "backend": n.backend,
                    "form": n.form or "auto", "rtol": n.rtol, "atol": n.atol, "reduce": n.reduce}
        if n.error_estimate:
            numerics["error_estimate"] = True
        if n.initial is not None:
            # absolute: the scene reruns from wherever it is read
            numerics["initial"] = str(Path(n.initial).resolve())
            if n.initial_time is not None:
                numerics["initial_time"] = n.initial_time
        if n.dt is not None:
            numerics["dt"] = n.dt
        if n.options:
            numerics["options"] = dict(n.options)
        if n.petsc is not None:
            numerics["petsc"] = n.petsc
        inclination = {"angle": inc.angle}
        if inc.steps:
            inclination["steps"] = [[t, a] for t, a in inc.steps]
        if inc.ramp:
            inclination["ramp"] = [[t, a] for t, a in inc.ramp]
        scene = {"name": self.name or f"theta_{folder_label(inc.angle)}"}
        if self.description:
            scene["description"] = self.description
        scene.update({
            "geometry": {"width": params.width, "depth": params.H,
                         "channel": "full" if params.full_channel else "half"},
            "walls": {"present": params.mu_w > 0 or self.walls.present, "mu_w": params.mu_w},
            "material": {"mu_s": params.mu_s, "mu_2": params.mu_2, "I0": params.I0,
                         "phi": params.phi},
            "inclination": inclination, "numerics": numerics, "output": output})
        return scene


def to_toml(scene: dict) -> str:
    """TOML text of a scene dict, through ``tomli_w``, so that every string
    (newlines, quotes, control characters) reads back as written.  ``None``
    values (an option left to its default) are left out."""
    import tomli_w

    def clean(v):
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return tomli_w.dumps(clean(scene))


def from_inputs(scene, flags: dict) -> RunConfig:
    """The configuration of a scene (a :class:`~.scene.Scene` or ``None``)
    under the flags a command line gave (``dest -> value``, only those
    given).  Backend options merge key by key, the flags winning."""
    values, labels = {}, {}
    if scene is not None:
        values = dict(scene.values)
        labels = {d: scene.labels[d] for d in values}
        if "plots" in values:
            labels.pop("plots")
        stop, rate = values.pop("stop", None), values.pop("steady_rate", None)
        labels.pop("steady_rate", None)
        if stop is not None:
            values["stop_steady"] = ((rate if rate is not None else DEFAULT_STEADY_RATE)
                                     if stop == "steady" else None)
            labels["stop_steady"] = labels.pop("stop")
        if "option" in values and "option" in flags:
            flags = {**flags, "option": list({**dict(values["option"]),
                                              **dict(flags["option"])}.items())}
    for dest in flags:
        if dest != "option" or scene is None or "option" not in scene.values:
            labels.pop(dest, None)
    values.update(flags)
    return dataclasses.replace(RunConfig().replace(**values), labels=labels,
                               given=frozenset(values))
