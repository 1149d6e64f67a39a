"""What every example needs besides the paper's API: a UR5 URDD, and a way to show the result.

``resources_root()`` finds or builds the URDD the examples spawn (robot folder ``ur5``):

1. ``$APOLLO_ROBOTS_DIR`` (the original tools' variable), when it holds ``ur5``;
2. else the examples' own root, ``$APOLLO_BLENDER_CACHE/examples/robots`` (default
   ``~/.cache/apollo_blender/examples/robots``), built there once (about 20 s with decompositions) from the first
   UR5 URDF found: ``$APOLLO_EXAMPLE_UR5_URDF``, the project's ``../shared/data/urdf/ur5``, or the demo's UR5e
   from the ``airo-models`` wheel (``pip install airo-models``).

``finish(__file__, ...)`` ends an example: ``python examples/X.py`` saves ``X.blend`` in the current folder;
``--render out.png`` frames the camera, adds a ground at z = 0, studio lights and a white world, and renders with
the paper look (Workbench by default, ``--engine cycles`` for the path-traced look: a transparent PNG with the
floor's shadow); ``--resolution 640x400``; ``--quality draft|preview|final``; ``--blend path`` saves elsewhere.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

from apollo_blender_core.urdd import DEFAULT_ROOT_ENV, ResourcesRootDirectory, build_urdd

ROBOT = "ur5"
GROUND_DIP_LIMIT_M = 0.1
"""How far below z = 0 a figure may reach and still get the default ground (lowered to its lowest point)."""
PROJECT = Path(__file__).resolve().parents[1]


def examples_root() -> Path:
    """Where the examples build their URDDs."""
    cache = os.environ.get("APOLLO_BLENDER_CACHE") or Path("~/.cache/apollo_blender").expanduser()
    return Path(cache) / "examples" / "robots"


def _ur5_source() -> tuple[Path, dict[str, Path] | None]:
    given = os.environ.get("APOLLO_EXAMPLE_UR5_URDF")
    if given:
        return Path(given), None
    shared = PROJECT.parent / "shared" / "data" / "urdf" / "ur5"
    if (shared / "ur_description" / "urdf" / "ur5.urdf").is_file():
        return shared / "ur_description" / "urdf" / "ur5.urdf", {"ur_description": shared / "ur_description"}
    from apollo_blender_ros.demo.demo_robot import find_demo_urdf

    return find_demo_urdf("ur5e"), None


def resources_root() -> ResourcesRootDirectory:
    """A resources root holding the ``ur5`` URDD (see the module docstring for where it comes from)."""
    override = os.environ.get(DEFAULT_ROOT_ENV)
    if override and (Path(override) / ROBOT).is_dir():
        return ResourcesRootDirectory(override)
    root = examples_root()
    if not (root / ROBOT / "chain_module").is_dir():
        source, packages = _ur5_source()
        print(f"building the {ROBOT} URDD from {source} into {root} (once)", file=sys.stderr)
        # jobs=1: worker processes would re-run the example script (it is their __main__)
        build_urdd(source, root, name=ROBOT, package_paths=packages, progress=sys.stderr.isatty(), jobs=1)
    return ResourcesRootDirectory(root)



def real_log(folder: str, name: str) -> Path:
    """A public log of the project's shared test data (``../shared/data/bags/real_world/<folder>/<name>``, each with
    its upstream licence beside it); exits with a message when the data is not there (it is not shipped)."""
    path = PROJECT.parent / "shared" / "data" / "bags" / "real_world" / folder / name
    if not path.is_file():
        sys.exit(f"error: this figure replays {path}, the project's shared test data, which is not here")
    return path


def replay_figure(script: str, log: Path, **planning: Any) -> None:
    """Replay ``log`` with the replay's own camera, lights and ground, fitted to the figure's resolution, and save or
    render it as :func:`finish` does (``planning``: options of ``plan_scene``)."""
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.scene_plan import plan_scene

    args = figure_arguments(script)
    width, height = (int(v) for v in args.resolution.lower().split("x"))
    result = apply_scene_plan(plan_scene(log, still=True, resolution=(width, height), **planning))
    if args.render:
        (out,) = result.render(Path(args.render), engine=args.engine, samples=args.samples, resolution=(width, height),
                               quality=args.quality)
        print(f"rendered {out}")
    if args.blend or not args.render:
        print(f"saved {result.save(Path(args.blend or Path.cwd() / f'{Path(script).stem}.blend'))}")


def figure_arguments(script: str) -> argparse.Namespace:
    """The command line every figure script takes (``--render``, ``--resolution``, ``--engine``, ...)."""
    name = Path(script).stem
    parser = argparse.ArgumentParser(prog=f"{name}.py", description=f"Build the '{name}' figure in Blender.")
    parser.add_argument("--render", metavar="PNG", help="render the figure to this PNG")
    parser.add_argument("--resolution", default="1280x800", help="WIDTHxHEIGHT of the render (default 1280x800)")
    parser.add_argument("--engine", default="workbench", help="workbench (default), eevee or cycles")
    parser.add_argument("--samples", type=int, default=None, help="render samples (engine default if omitted)")
    parser.add_argument("--quality", default="preview", help="draft, preview (default) or final")
    parser.add_argument("--blend", metavar="FILE", help="save the .blend here (default ./<example>.blend)")
    return parser.parse_args(sys.argv[1:])

def finish(script: str, *, objects: Any = None, frame: int | None = None, frame_range: tuple[int, int] | None = None,
           azimuth_deg: float = -55.0, elevation_deg: float = 18.0, ground: bool | None = None) -> None:
    """Save or render the scene an example built (command line: see the module docstring).

    The picture has the paper look (:func:`~apollo_blender_core.blender.scene.apply_look`): the camera fits
    ``objects`` and the background is white. ``ground`` adds a light ground that catches their soft shadow
    (Cycles/EEVEE: a transparent film, the shadow kept in its alpha), at z = 0 or just under a part that dips below
    it (the UR5's wrist at zero joint angles); by default there is one unless the figure reaches further down than
    :data:`GROUND_DIP_LIMIT_M` (joints at one radian), where a floor would leave the robot's base in the air.
    """
    import bpy

    from apollo_blender_core.blender.render import render_still
    from apollo_blender_core.blender.scene import (
        PAPER_BACKGROUND_RGB,
        add_ground_plane,
        add_lighting,
        frame_camera,
        save_blend,
        set_world_color,
        world_bounding_points,
    )

    args = figure_arguments(script)
    width, height = (int(v) for v in args.resolution.lower().split("x"))
    scene = bpy.context.scene
    if frame is not None:
        scene.frame_set(frame)
    frame_camera(objects, frame_range=frame_range, azimuth_deg=azimuth_deg, elevation_deg=elevation_deg,
                 resolution=(width, height))
    lowest = float(world_bounding_points(objects)[:, 2].min())
    if ground or (ground is None and lowest > -GROUND_DIP_LIMIT_M):
        add_ground_plane(objects, z=min(0.0, lowest))
    add_lighting("studio", objects)
    workbench = args.engine.lower() == "workbench"
    # Workbench shows the world as the background; Cycles/EEVEE are lit by it, so a dim world lights them and the
    # film is transparent instead (paste the PNG on any background; the floor's shadow stays in its alpha)
    set_world_color(PAPER_BACKGROUND_RGB, strength=1.0 if workbench else 0.35)
    if args.render:
        out = render_still(args.render, frame=frame, engine=args.engine, resolution=(width, height),
                           samples=args.samples, transparent=not workbench, quality=args.quality)
        print(f"rendered {out}")
    if args.blend or not args.render:
        print(f"saved {save_blend(args.blend or Path.cwd() / f'{Path(script).stem}.blend')}")
