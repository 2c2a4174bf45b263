"""``granular-flow scenes``: list the shipped scenes, or print one."""
from __future__ import annotations

import sys

from ..app.scene import read_scene, shipped_scenes


def scenes_command(args, command=None) -> int:
    """List the shipped scenes, or print one."""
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
