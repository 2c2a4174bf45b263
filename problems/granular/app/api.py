"""One run from Python: :func:`run`, the command line's ``granular-flow
run`` as a function.

The configuration is built as the command line builds it (a scene, then the
settings given on top of it, :func:`.config.from_inputs`), checked by the
same checks (:mod:`.validate`, an :class:`~problems.granular.errors.InputError`
naming the setting and what is allowed), and run by the same run path
(:func:`.runner.run`; with ``out`` the command's writer,
:func:`.run_command.run_one`, and the same files).

Units: lengths in grain diameters d, times in sqrt(d/g), angles in degrees.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from .config import FIELD_OF, DEFAULT_STEADY_RATE, RunConfig, from_inputs

#: Settings spelled as in the scene file or in :class:`RunConfig`'s parts,
#: and the setting they stand for.
ALIASES = {"options": "option", "steps": "angle_step", "ramp": "angle_ramp",
           "name": "scene_name", "description": "scene_description"}
#: Keywords of :func:`run` that are not settings of the run.
RUN_KEYWORDS = ("out", "overwrite", "progress", "comm")


def run(scene_or_config=None, **overrides):
    """Run the channel model once, as ``granular-flow run`` does.

    Parameters
    ----------
    scene_or_config : str, path, RunConfig or None
        A scene file (TOML), the name of a shipped scene (``granular-flow
        scenes`` lists them), a :class:`~.config.RunConfig`, or ``None``:
        the default scene, at the ``angle`` given in ``overrides``.
    **overrides
        The run's settings by their names in :data:`.config.FIELD_OF` (the
        command line's flags with ``_`` for ``-``), on top of the scene:
        e.g. ``angle=28`` (degrees), ``t_end=50`` (sqrt(d/g)),
        ``backend="ida"``, ``rtol=1e-6``, ``refine=2``, ``grid=(19, 80)``,
        ``options={"max_order": 3}``, ``steps=[(100, 20)]``,
        ``fields="all"``, ``stop_steady=1e-4``.  ``None`` leaves a setting
        as the scene has it (the setting's default when the scene does not
        set it); ``stop_steady=False`` turns a scene's steady stop off (the
        run goes on to ``t_end``), ``stop_steady=True`` turns it on at
        1e-4.  Besides these: ``out`` (a folder; default ``None``: write
        nothing), ``overwrite`` (as ``--overwrite``), ``progress`` (a
        progress bar on stderr, default off) and ``comm`` (an MPI
        communicator: with ``backend="petsc"`` the solve is distributed over
        its ranks, each of which gets the whole result; out must then be
        ``None``).

    Returns
    -------
    RunResult
        The channel at its last angle (``params``), the system, the
        solution (``solution.t`` and ``solution["Vs"]``, ...; ``None`` below
        the threshold, where the run is answered at rest without
        integrating), the verdict, the checked ``config``, the folder
        ``out``; :meth:`~.runner.RunResult.to_xarray` is the dataset of
        ``run.nc``.

    Raises
    ------
    InputError
        A setting out of range, unknown, or of the wrong type, or an
        unusable ``out``; the message names the setting and what is
        allowed, and nothing is written.
    """
    out = overrides.pop("out", None)
    comm = overrides.pop("comm", None)
    overwrite = bool(overrides.pop("overwrite", False))
    progress = bool(overrides.pop("progress", False))
    if out is not None:     # checked first, and resolved once for every writer
        from .output_folder import resolve_text

        out = resolve_text(out, "out")
    config = configure(scene_or_config, **overrides)
    from .validate import check_run

    if config.inclination.angle is None:
        raise InputError("angle is required: allowed degrees in (0, 90), or a scene that sets "
                         "[inclination] angle")
    checked = check_run(config)
    config = checked.config
    command = _command(scene_or_config, overrides, out)
    if config.numerics.error_estimate and out is None:
        raise InputError("error_estimate = True writes its series with the outputs: allowed "
                         "with out = a folder")
    comm = _checked_comm(comm, config, out)
    if out is None:
        result = _run_in_memory(config, checked.accuracy, command, progress, comm)
    else:
        result = _run_into(out, overwrite, config, checked.accuracy, command, progress)
    result.config = config
    return result


def configure(scene_or_config=None, **overrides) -> RunConfig:
    """The configuration :func:`run` checks: the scene (a file, a shipped
    scene's name, a :class:`RunConfig` or ``None``) with ``overrides`` (the
    settings by name, see :func:`run`) on top.  Raises :class:`InputError`
    on a scene that cannot be read, an unknown setting or a value of the
    wrong type."""
    values, names = {}, {}
    for name, value in overrides.items():
        dest = ALIASES.get(name, name)
        converted = _converted(name, dest, value)      # the name is checked even for None
        if value is None:
            continue        # None: the scene's value, or the setting's default without one
        values[dest] = converted
        names[dest] = name
    if isinstance(scene_or_config, RunConfig):
        base = _with_options_as_inputs(scene_or_config)
        if "option" in values:              # merged key by key, as a flag's on a scene's
            values["option"] = list({**dict(base.numerics.options),
                                     **dict(values["option"])}.items())
        config = base.replace(**values)
        labels = {k: v for k, v in base.labels.items() if k not in values}
        given = base.given | frozenset(values)
    else:
        scene = None
        if scene_or_config is not None and not isinstance(scene_or_config, (str, os.PathLike)):
            raise InputError(f"scene_or_config = {scene_or_config!r} is invalid: allowed a scene "
                             f"file's path, a shipped scene's name, a RunConfig or None "
                             f"(the angle goes by keyword: run(angle=28))")
        if scene_or_config is not None:
            from .scene import SceneError, read_scene

            try:
                scene = read_scene(scene_or_config)
            except SceneError as exc:
                raise InputError(str(exc)) from None
        config = from_inputs(scene, values)
        labels, given = config.labels, config.given
    # a value set here is named by its keyword; one from a scene by its key
    labels = {**{dest: dest for dest in FIELD_OF}, **labels, **names}
    return dataclasses.replace(config, labels=labels, given=given)


def _with_options_as_inputs(config: RunConfig) -> RunConfig:
    """A program's configuration (:meth:`RunConfig.of`) holds its backend
    options as checked (``solver_options``); the checks read them as
    inputs (``options``, ``dt``, ``petsc``)."""
    n = config.numerics
    if not n.solver_options or n.options:
        return config
    options = dict(n.solver_options)
    dt, petsc = options.pop("dt", None), options.pop("petsc", None)
    return dataclasses.replace(config, numerics=dataclasses.replace(
        n, options=tuple(options.items()), dt=n.dt if dt is None else dt,
        petsc=n.petsc if petsc is None else petsc))


def _converted(name: str, dest: str, value):
    """A setting's value as the configuration holds it, through the scene
    key's own converter (the same types and ranges as in a scene file)."""
    from .scene import KEY_OF_DEST, _Bad

    if dest not in FIELD_OF:
        allowed = sorted({*FIELD_OF, *ALIASES, *RUN_KEYWORDS} - {"scene_name",
                                                                 "scene_description"})
        near = difflib.get_close_matches(name, allowed, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise InputError(f"{name!r} is not a setting of a run{hint}: allowed "
                         f"{', '.join(allowed)}")
    if value is None:
        return RunConfig().get(dest)
    value = _plain(value)
    if dest == "stop_steady":
        if value is True:
            return DEFAULT_STEADY_RATE
        if value is False:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{name} = {value!r} is invalid: allowed a rate in (0, 1) per "
                             f"time unit, True (1e-4), False (off: run to t_end) or None (as the "
                             f"scene has it)")
        return float(value)
    if dest == "max_unknowns":
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{name} = {value!r} is invalid: allowed an integer >= 1")
        return value
    if dest == "fields" and value in ("all", "none"):
        return value
    key = KEY_OF_DEST[dest]
    try:
        return key.convert(value)
    except _Bad as exc:
        raise InputError(f"{name} = {value!r} is invalid: allowed {exc}") from None


def _plain(value):
    """Tuples as lists, dicts' values and numpy scalars as Python's (what a
    scene file's converters read)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _command(scene_or_config, overrides: dict, out) -> list[str]:
    """How ``run.json`` and ``run.nc`` name the call."""
    words = ["problems.granular.run"]
    if isinstance(scene_or_config, (str, Path)):
        words.append(str(scene_or_config))
    elif scene_or_config is not None:
        words.append("<RunConfig>")
    words += [f"{k}={v!r}" for k, v in overrides.items()]
    if out is not None:
        words.append(f"out={str(out)!r}")
    return words


def _header(config: RunConfig, accuracy, system, params, command) -> dict:
    """What ``run.json`` says from the start (as ``granular-flow run``)."""
    from .config import to_toml
    from .initial import initial_record
    from .runner import run_header

    n = config.numerics
    header = run_header(system, backend=n.backend, rtol=n.rtol, atol=n.atol, command=command)
    scene = config.to_scene(params)
    header.update(scene=scene, scene_toml=to_toml(scene))
    header.update(initial_record(config, params))
    if accuracy is not None:
        header["target_error"] = accuracy.describe()
    return header


def _checked_comm(comm, config: RunConfig, out):
    """``comm`` if the run can be distributed over it (``None`` for one
    rank); raises :class:`InputError` naming ``comm`` otherwise."""
    from mol.distributed import comm_size

    from .ranks import refusal

    try:
        size = comm_size(comm)
    except AttributeError:
        raise InputError(f"comm = {comm!r} is invalid: allowed an MPI communicator "
                         f"(mpi4py or petsc4py) or None") from None
    if size == 1:
        return None
    if out is not None:
        raise InputError("comm over several ranks keeps the run in memory on every rank: "
                         "allowed out = None (granular-flow run under mpiexec writes the "
                         "folder from rank 0)")
    why = refusal("run", config, size)
    if why is not None:
        raise InputError(why.replace(f"started on {size} MPI ranks (mpiexec -n {size})",
                                     f"comm has {size} ranks"))
    return comm


def _run_in_memory(config: RunConfig, accuracy, command, progress: bool, comm=None):
    """The run with its outputs kept in memory (the writer streams nowhere);
    ``comm``: the ranks it is distributed over (every rank gets the whole
    result)."""
    from .outputs import RunWriter, _now
    from .run_command import no_flow_record
    from .runner import run, run_record

    held = {}

    def keep(system, params, static):
        writer = RunWriter(Path("."), system, _header(config, accuracy, system, params, command),
                           fields=config.output.fields, formats=())
        held["writer"] = writer
        return [writer]

    result = run(config, progress=progress, on_built=keep, comm=comm)
    writer = held["writer"]
    record = run_record(result) if result.integrated else no_flow_record(result)
    final = {**writer.header, **record, "finished": _now(), "outputs_written": len(writer.t)}
    result.outputs = _outputs_of(writer, final)
    return result


def _run_into(out: Path, overwrite: bool, config: RunConfig, accuracy, command,
              progress: bool):
    """The run into the folder ``out``, claimed and written as ``granular-flow
    run --out`` does."""
    from .initial import check_outside
    from .output_folder import RUN_RECORD, claim_out, run_files
    from .run_command import run_one

    check_outside(config, out, config.label, out_flag="out")
    held = {}
    with claim_out(out, overwrite=overwrite, default=None, flag="out",
                   names=run_files(config.output.plot_format), record=RUN_RECORD) as folder:
        folder.clear_known()
        run_one(config, accuracy, folder.path, command, progress,
                on_result=lambda result, writer: held.update(result=result, writer=writer))
    result, writer = held["result"], held["writer"]
    final = json.loads((folder.path / "run.json").read_text())
    result.outputs = _outputs_of(writer, final)
    result.out = folder.path
    return result


def _outputs_of(writer, record: dict):
    """What ``run.nc`` is built from, from the writer that observed the run
    (as :meth:`.outputs.RunWriter.close` builds it)."""
    from .runner import RunOutputs

    arrays = {k: np.array(v) for k, v in writer.rows.items()}
    arrays.update({k: np.asarray(v, float) for k, v in writer.extra_series.items()
                   if len(v) == len(writer.t)})
    return RunOutputs(np.array(writer.t), arrays, writer.system.grid, np.array(writer.field_t),
                      list(writer.fields), record)
