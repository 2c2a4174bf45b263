"""What the study subcommands share: the reference cache, the scene from
the flags, the adaptive methods a ``--methods`` or ``--backend`` may name.
Units: lengths in d, times in sqrt(d/g)."""
from __future__ import annotations

import mol
from mol.accuracy import ReferenceCache

from ...errors import InputError
from ...studies import study
from ..output_folder import check_target
from ..validate import check_params
from .arguments import config_of

ADAPTIVE_METHODS = tuple(m for m in mol.METHODS if m not in mol.FIXED_STEP_METHODS)


def cache_of(args) -> ReferenceCache:
    """The reference cache, its folder checked before anything is computed
    (it is created if missing; nothing in it is ever removed)."""
    path = args.cache or study.default_cache()
    check_target(path, "--cache")
    return ReferenceCache(path)


def checked_scene(args, scale: float = 1.0):
    """The command's scene from its flags, checked: ``(t_end, params)``
    (``scale``: the factor on the unknowns of the largest grid it builds)."""
    config = config_of(args)
    (params,) = check_params(config, [config.inclination.angle], scale=scale)
    return config.output.t_end, params


def check_adaptive(flag: str, spec: str) -> None:
    """``spec`` (``name``, or ``petsc:OPTIONS`` with ``--methods``) must name
    an adaptive method; PETSc's options are checked by PETSc itself where it
    is installed (where it is not, the study reports the method unavailable)."""
    method, colon, petsc = spec.partition(":")
    if method not in ADAPTIVE_METHODS:
        raise InputError(f"{flag} {spec!r} is not an adaptive method: allowed "
                         f"{', '.join(ADAPTIVE_METHODS)}"
                         + (" (petsc:OPTIONS for PETSc options)" if flag == "--methods" else ""))
    if colon and (method != "petsc" or flag != "--methods"):
        raise InputError(f"{flag} {spec!r}: only petsc takes :OPTIONS; allowed "
                         f"{', '.join(ADAPTIVE_METHODS)}"
                         + (" or petsc:OPTIONS" if flag == "--methods" else ""))
    if colon and study.available(spec):
        try:
            mol.check_options("petsc", {"petsc": petsc})
        except mol.UnknownOptionError as exc:
            raise InputError(f"{flag} {spec!r}: {exc}") from None
