"""What the study subcommands share: the reference cache, the scene from
the flags, the adaptive methods a ``--methods`` or ``--backend`` may name.
Units: lengths in d, times in sqrt(d/g)."""
from __future__ import annotations

import os
from contextlib import contextmanager

import mol
from mol.accuracy import ReferenceCache

from ..errors import InputError
from ..studies import study
from ..app.output_folder import check_target
from ..app.validate import check_params
from .arguments import config_of

ADAPTIVE_METHODS = tuple(m for m in mol.METHODS if m not in mol.FIXED_STEP_METHODS)


def cache_of(args) -> ReferenceCache:
    """The reference cache, its folder checked before anything is computed
    (it is created if missing; nothing in it is ever removed)."""
    path = args.cache or study.default_cache()
    check_target(path, "--cache")
    return ReferenceCache(path)


@contextmanager
def cache_writes(cache: ReferenceCache):
    """A write failure that names no file (a full disk fails a write, not an
    open) while references are computed and stored is said as the cache
    folder's: an :class:`OSError` naming it."""
    try:
        yield
    except OSError as exc:
        if exc.filename is not None:
            raise
        raise OSError(exc.errno, f"the reference cache could not be written: "
                                 f"{exc.strerror or exc}", os.path.abspath(cache.directory)) \
            from None


def checked_scene(args, scale: float = 1.0):
    """The command's scene from its flags, checked: ``(t_end, params)``
    (``scale``: the factor on the unknowns of the largest grid it builds)."""
    config = config_of(args)
    (params,) = check_params(config, [config.inclination.angle], scale=scale)
    return config.output.t_end, params


def check_adaptive(flag: str, spec: str, named: bool = True) -> None:
    """``spec`` must name an adaptive method: ``name``, or with ``--methods``
    ``petsc:OPTIONS`` (PETSc's options string, checked by PETSc itself where it
    is installed) or ``name:KEY=VALUE,...`` (backend options, checked against
    the backend's own ranges).  A method the user ``named`` whose library is
    not installed is refused with the install hint before anything is
    computed; one of a default list (``named=False``) is left to the study,
    which reports it unavailable."""
    method, colon, rest = spec.partition(":")
    forms = " (NAME:KEY=VALUE,... for backend options, petsc:OPTIONS for PETSc's)"
    if method not in ADAPTIVE_METHODS:
        raise InputError(f"{flag} {spec!r} is not an adaptive method: allowed "
                         f"{', '.join(ADAPTIVE_METHODS)}"
                         + (forms if flag == "--methods" else ""))
    if colon and flag != "--methods":
        raise InputError(f"{flag} {spec!r}: options are for --methods only; allowed "
                         f"{', '.join(ADAPTIVE_METHODS)}")
    if not study.available(spec):
        if named:
            try:
                mol.check_options(method, {})
            except mol.BackendUnavailableError as exc:
                raise InputError(f"{flag} {method}: {exc}") from None
        return
    if not colon:
        return
    try:
        _, options = study.method_options(spec)
        mol.check_options(method, options)
    except (ValueError, TypeError, mol.UnknownOptionError) as exc:
        raise InputError(f"{flag} {spec!r}: {exc}") from None
