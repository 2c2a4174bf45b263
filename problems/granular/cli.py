"""Command line: ``granular-flow run`` (one angle), ``granular-flow sweep``,
``granular-flow reference`` and ``granular-flow study`` (``study_cli.py``).

Exit status: 0 done, 1 the integration failed (partial outputs are written and
say so), 2 bad input (nothing is written).
"""
from __future__ import annotations

import sys

from .arguments import PAPER_ANGLES, build_parser, config_of
from .errors import InputError
from .scene import read_scene
from .validate import Checked, check_run

__all__ = ["PAPER_ANGLES", "InputError", "build_parser", "check_inputs", "main"]


def _attach_petsc_value(argv: list[str]) -> list[str]:
    """``--petsc "-ts_type rosw"`` -> ``--petsc=-ts_type rosw``: argparse would
    take a value that starts with '-' for an option of its own."""
    out, it = [], iter(argv)
    for arg in it:
        value = next(it, None) if arg == "--petsc" else None
        out.append(arg if value is None else f"--petsc={value}")
    return out


def check_inputs(args) -> Checked:
    """The input layer of ``run`` and ``sweep``: the scene file under the
    flags given, then every check.  Returns the checked configuration and
    the parameters at each angle, or raises :class:`InputError`; nothing is
    written."""
    config = config_of(args)
    if args.command == "run":
        return check_run(config)
    angles = list(args.angles)
    if args.jobs < 1:
        raise InputError(f"--jobs = {args.jobs} is invalid: allowed an integer >= 1")
    twice = sorted({a for a in angles if angles.count(a) > 1})
    if twice:
        raise InputError(f"--angles {' '.join(f'{a!r}' for a in twice)} given twice: "
                         f"allowed distinct angles (each has a folder of its own)")
    return check_run(config, angles, sweep=True)


def main(argv=None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(_attach_petsc_value(argv))
    command = ["granular-flow"] + argv
    if args.command in ("reference", "study", "budget", "reproduce", "stress"):
        from . import stress_report, study_cli

        module = stress_report if args.command == "stress" else study_cli
        handler = getattr(module, f"{args.command}_command")
        try:
            return handler(args, command)
        except InputError as exc:
            parser.error(str(exc))      # exit status 2, nothing written
    if args.command == "scenes":
        return _scenes_command(args)
    try:
        checked = check_inputs(args)
    except InputError as exc:
        parser.error(str(exc))          # exit status 2, nothing written
    config = checked.config
    progress = not args.quiet and sys.stderr.isatty()

    from .output_folder import claim_out, folder_label
    from .run_command import exit_status_of, report_run, run_one, run_sweep

    try:
        if args.command == "sweep":
            return run_sweep(checked, args.out, args.overwrite, args.jobs, command, progress)
        folder = claim_out(args.out, overwrite=args.overwrite,
                           default=config.name or f"theta_{folder_label(config.inclination.angle)}")
    except InputError as exc:
        parser.error(str(exc))          # exit status 2, nothing written
    with folder:
        folder.clear_known()
        try:
            outcome = run_one(config, checked.accuracy, folder.path, command, progress)
        except KeyboardInterrupt as exc:
            print(f"granular-flow: aborted; outputs up to there kept in {folder.path}",
                  file=sys.stderr)
            return exit_status_of(exc)
    return report_run(folder.path, outcome)


def _scenes_command(args) -> int:
    """List the shipped scenes, or print one."""
    from .scene import shipped_scenes

    scenes = shipped_scenes()
    if args.name is not None:
        if args.name not in scenes:
            print(f"granular-flow scenes: {args.name!r} is not a shipped scene: allowed "
                  f"{', '.join(scenes)}", file=sys.stderr)
            return 2
        print(scenes[args.name].read_text(), end="")
        return 0
    print(f"{'scene':<14} {'angle':>7}  description")
    for name, path in scenes.items():
        scene = read_scene(path)
        print(f"{name:<14} {scene.values['angle']:>7g}  {scene.values.get('scene_description', '')}")
    print("\nrun one with: granular-flow run NAME [flags]; print it with: granular-flow scenes NAME")
    return 0


if __name__ == "__main__":  # pragma: no cover
    from .entry import entry

    sys.exit(entry())
