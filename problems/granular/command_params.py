"""The scene's parameters from a command's parsed arguments: the channel at
each angle, checked, with every error naming the flag, or the scene key when
the value came from the scene (``args.labels``).  Shared by ``run``/``sweep``
(:mod:`.cli`) and the study commands (:mod:`.study_cli`).

Units: lengths in d, times in sqrt(d/g)."""
from __future__ import annotations

import math

from .errors import InputError
from .options import T_END_MAX, check_regularisation
from .params import GRID_SIZES, ChannelParams, ParameterError
from .size_guard import check_size

#: ChannelParams names whose command-line flag is spelled differently.
_FLAG_OF_PARAMETER = {"ny": "grid", "nz": "grid"}


def _params(args, angle: float) -> ChannelParams:
    extra = {}
    for name in ("mu_s", "mu_2", "mu_w", "I0", "phi"):
        if getattr(args, name, None) is not None:
            extra[name] = getattr(args, name)
    if not getattr(args, "walls", True):
        if extra.get("mu_w", 0) != 0:
            raise InputError(f"{input_label(args, 'mu_w', '--mu-w')} = {extra['mu_w']!r} with "
                             f"{input_label(args, 'walls', '--no-walls')}: allowed mu_w = 0 or "
                             f"none (no walls, no wall friction)")
        extra["mu_w"] = 0.0
    ny, nz = args.grid if args.grid else (None, None)
    refine = getattr(args, "refine", 1.0)
    if not (isinstance(refine, (int, float)) and math.isfinite(refine) and 0.1 <= refine <= 64):
        raise InputError(f"{input_label(args, 'refine', '--refine')} = {refine!r} is invalid: "
                         f"allowed a factor in [0.1, 64]")
    grid = {k: getattr(args, k) for k in GRID_SIZES if getattr(args, k, None) is not None}
    params = ChannelParams(angle_deg=angle, width=args.width, depth=args.depth,
                           delta=args.delta, eps=args.eps, ny=ny, nz=nz,
                           full_channel=args.full_channel, **grid, **extra)
    if refine == 1:
        return params
    try:
        return params.refined(refine)
    except ParameterError as exc:
        raise InputError(f"{input_label(args, 'refine', '--refine')} = {refine!r} is invalid "
                         f"here: the refined grid's {exc}; allowed a factor that keeps every "
                         f"cell size in range") from None


def schedule_angles(args, angle: float) -> list[float]:
    """The angles a run passes through (the valid ones of its steps or ramp)."""
    changes = getattr(args, "angle_step", []) + getattr(args, "angle_ramp", [])
    return [angle] + [a for _, a in changes if isinstance(a, float) and 0 < a < 90]


def scene_params(args, angles, scale: float = 1.0) -> list[ChannelParams]:
    """The scene at each angle; a parameter out of range is an
    :class:`InputError` naming its flag.  The run's size is checked here too,
    before anything is built (:mod:`.size_guard`; ``scale``: the factor on
    the unknowns of the largest grid the command builds)."""
    if not (math.isfinite(args.t_end) and 0 < args.t_end <= T_END_MAX):
        raise InputError(f"{input_label(args, 't_end', '--t-end')} = {args.t_end!r} is invalid: "
                         f"allowed 0 < t-end <= {T_END_MAX:g} (sqrt(d/g))")
    limit = getattr(args, "max_unknowns", None)
    if limit is not None and limit < 1:
        raise InputError(f"--max-unknowns = {limit} is invalid: allowed an integer >= 1")
    params = _checked_params(args, angles)
    check_regularisation(args.delta, args.eps, lambda dest, flag: input_label(args, dest, flag))
    for p in params:
        check_size(p, schedule_angles(args, p.angle_deg),
                   form=getattr(args, "form", None) or "ode",
                   reduce=getattr(args, "reduce", True), scale=scale, max_unknowns=limit,
                   labels=lambda dest, flag: input_label(args, dest, flag))
    return params


def _checked_params(args, angles) -> list[ChannelParams]:
    try:
        return [_params(args, a) for a in angles]
    except ParameterError as exc:
        dest = "grid" if exc.name in ("ny", "nz") else exc.name
        flag = _FLAG_OF_PARAMETER.get(exc.name, exc.name.replace("_", "-"))
        if exc.name == "angle" and getattr(args, "command", None) == "sweep":
            flag = "angles"
        raise InputError(f"{input_label(args, dest, '--' + flag)}: {exc}") from None


def input_label(args, dest: str, flag: str) -> str:
    """How to name an input in an error: its scene key if the scene set it,
    else its flag."""
    return getattr(args, "labels", {}).get(dest, flag)
