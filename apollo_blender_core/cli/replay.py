"""`apollo-blender replay` (session or rosbag -> .blend / PNG / MP4).

The replay runs in a Python that has ``bpy`` as a module (the project's .venv); bpy is imported only inside the
command, so ``--help`` stays fast and works without Blender.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apollo_blender_core.cli.common import stdout_on_stderr
from apollo_blender_core.cli.options import (
    DECOMPOSITION,
    FIXED_FRAME,
    FRAMES,
    JSON,
    LEGEND,
    OUTPUT,
    PACKAGE_PATH,
    QUIET,
    URDD,
    URDF,
    VERBOSE,
    add_quality_arguments,
    add_trail_arguments,
    check_output_path,
    package_paths_of,
    quality_of,
    topic_names,
)
from apollo_blender_core.cli.render import add_farm_arguments, farm_requested, render_replay_on_farm
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import COLOR_MAPS
from apollo_blender_core.planning.displays.model import COLOR_MODES, DisplayOptions, parse_decay
from apollo_blender_core.planning.displays.style import with_style
from apollo_blender_core.planning.framing import AUTO_GROUND
from apollo_blender_core.session.decode.multiecho import ECHO_MODES

if TYPE_CHECKING:
    from apollo_blender_core.planning.replay_plan import FrameSpan
    from apollo_blender_core.planning.scene_plan import ScenePlanning


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``replay`` to ``subparsers``."""
    p = subparsers.add_parser(
        "replay",
        help="replay a session or rosbag into a Blender scene (and render it)",
        description="Replay what the robot did (our .mcap session, a ROS 1 bag, a ROS 2 bag folder or a bare .mcap) "
                    "into a Blender scene: the robot spawned through a URDD and keyed per frame, the mobile base "
                    "from TF, every RViz marker, and the world displays RViz would show (point clouds, laser scans, "
                    "maps, paths, poses, odometry, cameras, planned trajectories; docs/displays.md). Save it as .blend "
                    "(-o) and/or render it (--render).",
        epilog="examples:\n"
               "  apollo-blender replay session.mcap -o scene.blend\n"
               "  apollo-blender replay run.bag --urdf robot.urdf --package-path my_description=./desc -o s.blend\n"
               "  apollo-blender replay session.mcap --render still.png --frames -1:-1 --quality final\n"
               "  apollo-blender replay session.mcap --render slow.mp4 --speed 0.5 --frames 1:300",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="INPUT", help="session .mcap, ROS 1 .bag, ROS 2 bag folder or bare .mcap")
    OUTPUT.add(p, what="the scene to this .blend file", metavar="SCENE.blend")
    p.add_argument("--render", metavar="OUT", help="render to OUT.png (one frame; a range gives OUT_####.png) or "
                                                   "OUT.mp4; without -o no .blend is kept")
    FRAMES.add(p, note="a still renders A (default: the last frame)")
    LEGEND.add(p, note="drawn onto rendered PNG stills; default: off", default=False)
    p.add_argument("--camera", default="auto", metavar="auto|all|frame|robot|none|NAME",
                   help="'auto' frames everything shown over the replay: robots, markers and displays, but a still "
                        "whose robot would be a speck frames the robot's neighbourhood (default); 'all' frames "
                        "everything however small the robot; 'frame' (or 'instant') what the rendered frame shows; "
                        "'robot' the robots and markers only; 'none' adds no camera; NAME uses that camera object "
                        "of the scene")
    p.add_argument("--start", type=float, metavar="S", help="start S seconds after the first joint state, TF or marker")
    p.add_argument("--end", type=float, metavar="S", help="end S seconds after the first joint state, TF or marker")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (0.5 = slow motion; default: 1)")
    add_scene_arguments(p, trail_default="the moving root of a mobile robot, e.g. base_link, unless --displays "
                                         "names topics or none")
    p.set_defaults(func=run_replay)
    # let "--frames -1:-1" and "--color-range -0.5:2" through: argparse takes a leading "-" for an option unless
    # it looks like a number
    p._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?[\d.]*:-?[\d.]*$")


def add_scene_arguments(p: argparse.ArgumentParser, *, trail_default: str, panels: bool = False) -> None:
    """What the replayed scene is made of, as ``replay`` and ``figure`` take it: the look and ground, frames per
    second, fixed frame, trails, the robot source and its URDD, what is printed, the render quality, the world
    displays and the farm, whose tasks are frames, or a figure's ``panels`` (read them with
    :func:`scene_plan_arguments`, :func:`quality_of` and :func:`display_choice`)."""
    p.add_argument("--look", default="studio", choices=("studio", "soft", "sun", "flat", "none"),
                   help="lighting preset; studio also adds a ground plane (default: studio)")
    ground = p.add_mutually_exclusive_group()
    ground.add_argument("--ground-z", type=_ground_z, default=AUTO_GROUND, metavar="Z|auto",
                        help="height of the studio ground in the fixed frame, m; auto (default): z = 0 under a "
                             "robot (RViz's grid), just under the data without one")
    ground.add_argument("--no-ground", dest="ground_z", action="store_const", const=None,
                        help="no ground plane under the studio look")
    p.add_argument("--fps", type=float, default=30.0, help="scene frames per second (default: 30)")
    FIXED_FRAME.add(p, note="default: the TF root that reaches the robot; without a robot, the frame that shows "
                            "most display messages")
    add_trail_arguments(p, default=trail_default)
    source = p.add_mutually_exclusive_group()
    URDF.add(source)
    URDD.add(source)
    PACKAGE_PATH.add(p)
    p.add_argument("--hulls", action=argparse.BooleanOptionalAction, default=False,
                   help="also build convex hulls in the URDD (default: no)")
    DECOMPOSITION.add(p, note="default: no", default=False)
    p.add_argument("--cache-dir", metavar="DIR", help="URDD cache (default: ~/.cache/apollo_blender/urdd)")
    QUIET.add(p)
    VERBOSE.add(p)
    JSON.add(p)
    add_quality_arguments(p)  # --quality draft|preview|final, --engine, --samples, --resolution
    add_display_arguments(p)
    add_farm_arguments(p, panels=panels)  # --workers/--scheduler: render on a Dask cluster (docs/render.md)


def scene_plan_arguments(args: argparse.Namespace, *, camera: str) -> ScenePlanning:
    """The keyword arguments of :func:`~apollo_blender_core.planning.scene_plan.plan_scene` that
    :func:`add_scene_arguments` describes (the robot, look, ground, displays, trails, progress), with ``camera``."""
    display_options, display_topics = display_choice(args)
    return {"urdf": args.urdf, "urdd": args.urdd, "package_paths": package_paths_of(args), "hulls": args.hulls,
            "decomposition": args.decomposition, "cache_dir": args.cache_dir, "camera": camera,
            "progress": not args.quiet, "look": args.look,
            "ground_z": args.ground_z, "display_options": display_options, "display_topics": display_topics,
            "trails": args.trail}


def check_input(text: str) -> Path:
    """The input a replay reads, once it exists."""
    source = Path(text)
    if not source.exists():
        raise ReplayError(f"input {source} does not exist; give a session .mcap, a .bag or a ROS 2 bag folder")
    return source


def _ground_z(text: str) -> float | str:
    if text.strip().lower() == AUTO_GROUND:
        return AUTO_GROUND
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"give metres or {AUTO_GROUND}, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"give finite metres or {AUTO_GROUND}, got {text!r}")
    return value


def add_display_arguments(p: argparse.ArgumentParser) -> None:
    """The world display options (defaults: those of ``DisplayOptions``)."""
    d = DisplayOptions()
    g = p.add_argument_group("world displays (docs/displays.md)")
    g.add_argument("--displays", default="all", metavar="all|none|TOPIC[,TOPIC...]",
                   help="display topics to show (default: all)")
    g.add_argument("--decay", default=f"{d.decay_s:g}", metavar="S|all",
                   help="seconds a display message stays shown; 0 = until the next one; all = every message up to "
                        "the frame, the floor plan of a run (default: 0)")
    g.add_argument("--color-by", choices=COLOR_MODES, default=d.color_mode,
                   help="point colours: auto = rgb, else intensity, else range (scans) or height (clouds); "
                        "axis = height; range = distance from the sensor (default: auto)")
    g.add_argument("--color-map", choices=COLOR_MAPS, default=d.color_map,
                   help=f"colour map of intensity, height and range (default: {d.color_map})")
    g.add_argument("--color-range", type=parse_color_range, metavar="MIN:MAX",
                   help="values at the two ends of the colour map (default: the 2nd and 98th percentiles of each "
                        "topic)")
    g.add_argument("--style", metavar="FILE.yaml",
                   help="per-topic colour, colour map, size, decay and visibility from a YAML file, e.g. "
                        "'/scan: {color: \"#ff8800\", size: 0.02m, decay: all}' (docs/displays.md#style-files)")
    g.add_argument("--point-size", default=f"{d.point_size_px:g}px", metavar="SIZE",
                   help="point diameter: pixels of the picture (3px) or metres (0.02m; a bare number is metres) "
                        f"(default: {d.point_size_px:g}px)")
    g.add_argument("--line-width", default=f"{d.line_width_px:g}px", metavar="SIZE",
                   help=f"width of paths and polygons, pixels or metres (default: {d.line_width_px:g}px)")
    g.add_argument("--arrow-size", default=f"{d.arrow_length_px:g}px", metavar="SIZE",
                   help="length of pose and odometry arrows, base to tip, pixels or metres (default: "
                        f"{d.arrow_length_px:g}px)")
    g.add_argument("--echo", choices=ECHO_MODES, default=d.echo,
                   help="returns of a multi-echo scan shown: each ray's first, last or all (default: first)")
    g.add_argument("--voxel", type=float, default=d.voxel_size_m, metavar="M",
                   help="keep one point per voxel of this edge per message; 0 = off (default: 0)")
    g.add_argument("--max-points-per-message", type=int, default=d.max_points_per_message, metavar="N",
                   help=f"points kept of each cloud or scan, evenly spaced (default: {d.max_points_per_message})")
    g.add_argument("--time-stride", type=float, default=d.time_stride_s, metavar="S",
                   help="keep at most one display message per S seconds of each topic; 0 = all (default: 0)")


def display_choice(args: argparse.Namespace) -> tuple[DisplayOptions, list[str] | None]:
    """The display options and topics (None: all) the arguments ask for."""
    options = DisplayOptions(decay_s=parse_decay(args.decay), color_mode=args.color_by, color_map=args.color_map,
                             color_range=args.color_range, voxel_size_m=args.voxel,
                             max_points_per_message=args.max_points_per_message, time_stride_s=args.time_stride,
                             echo=getattr(args, "echo", DisplayOptions.echo))
    options = dataclasses.replace(options, **display_sizes(args))
    options = with_style(options, getattr(args, "style", None))
    text = args.displays.strip()
    if text == "all":
        return options, None
    if text == "none":
        return options, []
    topics = topic_names(text)
    if not topics:
        raise ReplayError(f"--displays must be all, none or topic names separated by commas, got {args.displays!r}")
    return options, topics


def parse_color_range(text: str) -> tuple[float, float]:
    """``"MIN:MAX"`` -> (min, max), two finite numbers with min < max."""
    low, sep, high = text.partition(":")
    try:
        values = (float(low), float(high)) if sep else None
    except ValueError:
        values = None
    if values is None or not all(math.isfinite(v) for v in values) or values[0] >= values[1]:
        raise argparse.ArgumentTypeError(f"give MIN:MAX with MIN < MAX, e.g. 0:2.5; got {text!r}")
    return values


def display_sizes(args: argparse.Namespace) -> dict[str, Any]:
    """``--point-size``, ``--line-width`` and ``--arrow-size`` (``3px``, ``0.02m``, a bare number = metres) as
    ``DisplayOptions`` fields."""
    from apollo_blender_core.planning.displays.sizes import size_fields
    from apollo_blender_core.planning.picture import parse_size

    fields: dict[str, Any] = {}
    for option, kind, text in (("--point-size", "point", args.point_size),
                               ("--line-width", "line", getattr(args, "line_width", None)),
                               ("--arrow-size", "arrow", getattr(args, "arrow_size", None))):
        if text is not None:
            fields.update(size_fields(parse_size(text, option), (kind,)))
    return fields


def parse_frames(frames: str | FrameSpan | None, first: int, last: int) -> tuple[int, int] | None:
    """``--frames`` (inclusive; negatives count from the end, -1 = last) -> absolute frames clipped to the range
    (:func:`~apollo_blender_core.planning.replay_plan.frame_range`)."""
    from apollo_blender_core.planning.replay_plan import frame_range

    return frame_range(frames, first, last)


def robot_notes(robot_sources: list[Any], *, verbose: bool) -> list[str]:
    """``  note (ROBOT): ...`` lines of the robots' loading warnings, similar parser notes counted in one line
    unless ``verbose``; the missing meshes are left out (the summary has them in one line)."""
    from apollo_blender_core.model.urdf import condense_warnings

    lines: list[str] = []
    for source in robot_sources:
        robot = source.robot
        own = [w for w in robot.warnings if not any(f"mesh {uri!r}" in w for uri in robot.missing_meshes)]
        lines.extend(f"  note ({robot.name}): {w}" for w in condense_warnings(own, verbose=verbose))
    return lines


class _Stages:
    """A progress bar over the replay's stages, timed by the planning's :class:`StageClock`."""

    def __init__(self, names: list[str], quiet: bool) -> None:
        from apollo_blender_core.planning.stages import StageClock
        from apollo_blender_core.progress import Progress

        self.bar = Progress(len(names), desc="replay", unit="stage", enabled=not quiet)
        self.clock = StageClock(self._advance)
        self._running = False

    def _advance(self, name: str) -> None:
        if self._running:
            self.bar.update(1)
        self._running = True
        self.bar.set_description(name)

    def start(self, name: str) -> None:
        self.clock.begin(name)

    def close(self) -> None:
        self.clock.end()
        if self._running:
            self.bar.update(1)
            self._running = False
        self.bar.close()


def run_replay(args: argparse.Namespace) -> int:
    """The ``replay`` command: returns the exit code."""
    from apollo_blender_core.planning.replay_plan import ReplayOptions

    if not args.output and not args.render:
        raise ReplayError("nothing to write: give -o scene.blend and/or --render out.png|out.mp4")
    if args.output:
        check_output_path(args.output, suffixes=(".blend",))
    if args.render:
        check_output_path(args.render, suffixes=(".png", ".mp4"), option="--render")
    if args.legend and not (args.render and Path(args.render).suffix.lower() == ".png"):
        raise ReplayError("--legend draws on rendered stills: give --render OUT.png")
    quality = quality_of(args)
    options = ReplayOptions(fps=args.fps, start_s=args.start, end_s=args.end, speed=args.speed,
                            fixed_frame=args.fixed_frame)
    scene_arguments = scene_plan_arguments(args, camera=args.camera)
    still = bool(args.render) and args.render.lower().endswith(".png")
    video = bool(args.render) and args.render.lower().endswith(".mp4")
    source = check_input(args.input)

    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.scene_plan import plan_scene

    stages = _Stages(["read", "robot", "plan", "displays", "scene", "display objects", "camera", "save", "render"],
                     args.quiet)
    held = contextlib.ExitStack()
    held.enter_context(stdout_on_stderr(args.json))  # Blender's own lines stay off a --json summary
    try:
        plan = plan_scene(
            source, options, stage=stages.start, frames=args.frames, still=still, video=video,
            resolution=None if args.resolution is None else quality.resolution, **scene_arguments)
        result = apply_scene_plan(plan, stage=stages.start)
        stages.start("save")
        if args.output:  # the .blend renders in Blender as this command renders (--quality and its options)
            result.configure_render(engine=quality.engine, samples=quality.samples, resolution=quality.resolution,
                                    quality=quality.look)
            result.save(Path(args.output))
        rendered: list[Path] = []
        farm_code = 0
        if args.render:
            stages.start("render")
            frames = parse_frames(args.frames, result.frame_start, result.frame_end)
            if farm_requested(args):
                farm_code = render_replay_on_farm(args, result.save, frames)
            else:
                stages.close()  # the per-frame progress lines take over from the bar
                rendered = result.render(Path(args.render), frames=frames, engine=quality.engine,
                                         samples=quality.samples, resolution=quality.resolution,
                                         quality=quality.look, progress=not args.quiet)
    finally:
        stages.close()
        held.close()
    legend = draw_legends(plan.displays, rendered) if args.legend else None
    if args.json:
        print(json.dumps({
            "input": str(source), "scene": args.output, "summary": result.summary().splitlines(),
            "frames": [result.frame_start, result.frame_end],
            "robots": [s.robot.name for s in result.robot_sources],
            "notes": [*plan.notes, *(line.strip() for line in robot_notes(result.robot_sources, verbose=True))],
            "rendered": [str(path) for path in rendered] or ([args.render] if args.render and not farm_code else []),
            "legend": legend}, indent=2))
        return farm_code
    print(result.summary(), file=sys.stdout)
    for note in plan.notes:
        print(f"note: {note}")
    for line in robot_notes(result.robot_sources, verbose=args.verbose):
        print(line)
    if args.output:
        print(f"wrote {args.output}")
    for path in rendered[:3]:
        print(f"rendered {path}")
    if len(rendered) > 3:
        print(f"rendered {len(rendered)} files in {rendered[0].parent}")
    if legend is not None:
        print(legend)
    return farm_code


def draw_legends(tracks: list[Any], rendered: list[Path]) -> str:
    """Draw the colour bars of ``tracks`` onto each rendered PNG; returns the line that says what was drawn."""
    from apollo_blender_core.planning.legend import composite_legend, legend_entries

    entries = legend_entries(tracks)
    if not entries:
        return "legend: no display is coloured by a colour map (rgb and flat colours have no scale); none drawn"
    pngs = [path for path in rendered if path.suffix.lower() == ".png"]
    for path in pngs:
        composite_legend(path, entries)
    bars = ", ".join(f"{e.topic} {e.title(False)} {e.scale.low:.3g}..{e.scale.high:.3g}" for e in entries)
    return f"legend on {len(pngs)} picture(s): {bars}"
