"""`apollo-blender render`: a .blend scene's frames rendered on a Dask cluster into PNGs and an MP4.

Any Python with the ``render`` extra runs the client; the workers need bpy. Dask and the farm are imported inside
the command, so ``--help`` stays fast and works without them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apollo_blender_core.cli.options import (
    FRAMES,
    JSON,
    OUTPUT,
    QUIET,
    SCHEDULER,
    WORKERS,
    add_quality_arguments,
    check_output_path,
    quality_of,
)
from apollo_blender_core.errors import RenderError
from apollo_blender_core.render_farm.plan import DEVICES

if TYPE_CHECKING:
    from apollo_blender_core.render_farm import FarmResult, RenderSettings


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``render`` to ``subparsers``."""
    p = subparsers.add_parser(
        "render",
        help="render a .blend scene's frames on a Dask cluster (PNG sequence + MP4)",
        description="Render the frames of a .blend scene in chunks on Dask workers (an embedded cluster on this "
                    "machine, or one reached by address) into content-addressed PNGs, then an MP4 at the scene's "
                    "fps. A rerun renders only the frames not there yet. See docs/render.md.",
        epilog="examples:\n"
               "  apollo-blender render scene.blend -o out.mp4 --workers 4\n"
               "  apollo-blender render scene.blend -o frames/ --frames 1:240 --quality final --samples 32\n"
               "  apollo-blender render scene.blend -o out.mp4 --scheduler tcp://10.0.0.5:8786 --ship",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scene", metavar="SCENE.blend", help="the scene to render")
    OUTPUT.add(p, what="the PNG frames into this folder, or OUT.mp4 (frames go in OUT_frames/ beside it)",
               metavar="OUT", required=True)
    FRAMES.add(p, note="default: the scene's frame range")
    add_quality_arguments(p)  # --quality draft|preview|final, --engine, --samples, --resolution
    add_farm_arguments(p)
    QUIET.add(p)
    JSON.add(p)
    p.set_defaults(func=run_render)
    # let "--frames -30:-1" through: argparse takes a leading "-" for an option unless it looks like a number
    p._negative_number_matcher = re.compile(r"^-\d+$|^-\d*\.\d+$|^-?\d*:-?\d*$")


def add_farm_arguments(parser: argparse.ArgumentParser, *, panels: bool = False) -> None:
    """Where and how the frames are rendered: ``--workers``/``--scheduler``, ``--chunk``, ``--device``,
    ``--threads``, ``--ship`` (shared by ``render``, ``replay --render`` and, with ``panels``, ``figure``, whose
    tasks are its panels: no ``--chunk``)."""
    where = parser.add_mutually_exclusive_group()
    if panels:
        WORKERS.add(where, note="here the workers of an embedded Dask cluster on this machine, each with a Blender "
                                "process, one per panel up to N; without it the panels render in this process")
    else:
        WORKERS.add(where, note="here the workers of an embedded Dask cluster on this machine, each with a Blender "
                                "process; it starts one and adds the others only when the job's frames pay for "
                                "their start-up")
    SCHEDULER.add(where)
    if not panels:
        parser.add_argument("--chunk", type=int, metavar="K", help="frames per task (default: ~4 tasks per worker)")
    parser.add_argument("--device", choices=DEVICES, default="cpu",
                        help="Cycles device; auto takes a GPU where Blender finds one (default: cpu)")
    parser.add_argument("--threads", type=int, metavar="N",
                        help="Blender threads per worker (default: this machine's cores shared by the workers "
                             "running; all of a node's on a remote cluster)")
    parser.add_argument("--ship", action="store_true",
                        help="workers have no shared disk: send them the scene and take the frames back via Dask")


def settings_from_args(args: argparse.Namespace) -> RenderSettings:
    """The :class:`RenderSettings` of parsed ``render`` arguments (checks them)."""
    from apollo_blender_core.render_farm import RenderSettings

    if getattr(args, "chunk", None) is not None and args.chunk < 1:
        raise RenderError(f"--chunk must be >= 1, got {args.chunk}")
    threads = args.threads
    quality = quality_of(args)
    return RenderSettings(engine=quality.engine, samples=quality.samples, resolution=quality.resolution,
                          device=args.device, threads=threads, quality=quality.look)


def run_render(args: argparse.Namespace) -> int:
    """The ``render`` command: returns the exit code."""
    from apollo_blender_core.render_farm.job import check_scene_path
    from apollo_blender_core.render_farm.plan import output_paths

    check_output_path(args.output, kind="file" if Path(args.output).suffix.lower() == ".mp4" else "folder")
    settings = settings_from_args(args)
    frames = args.frames or (None, None)
    scene = check_scene_path(Path(args.scene))
    output_paths(Path(args.output))
    return render_on_farm(args, scene, Path(args.output), settings, frames, summary=True)


def render_on_farm(args: argparse.Namespace, scene: Path, out: Path, settings: RenderSettings,
                   frames: tuple[int | None, int | None], *, summary: bool = False) -> int:
    """Open the cluster ``args`` name, render, print the summary (with ``--json`` only where ``summary``: as
    JSON); exit code 1 when a frame failed.

    Dask's own log lines stay off the terminal; a worker lost during the job is one ``warning:`` line."""
    from tqdm import tqdm

    from apollo_blender_core.render_farm import dashboard_link, farm_client, render_scene
    from apollo_blender_core.render_farm.cluster import quiet_dask_logs

    def warn(text: str) -> None:
        tqdm.write(f"warning: {text}", file=sys.stderr)

    with quiet_dask_logs(), farm_client(args.workers, args.scheduler, blender_threads=settings.threads) as client:
        link = dashboard_link(client)
        print(f"dask dashboard: {link}" if link else "dask dashboard: none (install bokeh for one)", file=sys.stderr)
        result = render_scene(client, scene, out, settings=settings, frames=frames, chunk=args.chunk,
                              ship=args.ship, progress=not args.quiet, notice=warn)
    if not getattr(args, "json", False):
        print(result.summary())
    elif summary:
        print(json.dumps(farm_summary(result), indent=2))
    if result.failed:
        print(f"error: {len(result.failed)} frame(s) failed to render twice (see above); the other frames are in "
              f"{result.frames_dir}", file=sys.stderr)
        return 1
    return 0


def farm_summary(result: FarmResult) -> dict[str, Any]:
    """What ``render --json`` prints: the frames rendered, reused and failed, and where they are."""
    return {"scene": result.scene.name, "blender": result.scene.blender, "frames_dir": str(result.frames_dir),
            "frames": [str(path) for path in result.frames], "rendered": sorted(result.rendered),
            "reused": result.reused, "failed": {str(frame): error for frame, error in result.failed.items()},
            "video": None if result.video is None else str(result.video), "devices": sorted(result.devices),
            "elapsed_s": result.elapsed_s, "lost_workers": result.lost_workers}


def farm_requested(args: argparse.Namespace) -> bool:
    """Whether ``--workers`` or ``--scheduler`` asks for the farm."""
    return args.workers is not None or args.scheduler is not None


def render_replay_on_farm(args: argparse.Namespace, save: Callable[[Path], object],
                          frames: tuple[int, int] | None) -> int:
    """``replay --render OUT.mp4 --workers N | --scheduler ADDRESS``: save the replayed scene (to ``-o``, else to a
    hidden .blend beside OUT, removed afterwards) and render it on the farm; returns the exit code."""
    out = Path(args.render)
    if out.suffix.lower() != ".mp4":
        raise RenderError(f"--workers/--scheduler render an .mp4 (frames beside it), got --render {out}")
    settings = settings_from_args(args)
    blend = Path(args.output) if args.output else out.with_name(f".{out.stem}.replay.blend")
    if not args.output:
        save(blend)
    try:
        return render_on_farm(args, blend, out, settings, frames or (None, None))
    finally:
        if not args.output:
            blend.unlink(missing_ok=True)


def render_figure_on_farm(args: argparse.Namespace, save: Callable[[Path], object], out_dir: Path,
                          resolution: tuple[int, int], count: int) -> list[Path]:
    """``figure --workers N | --scheduler ADDRESS``: the figure's scene (``-o``, else a hidden .blend beside the
    figure, removed afterwards) rendered as one task per panel (``render_farm.panels``) into ``out_dir``; returns
    the panels' PNGs in order. The embedded cluster starts a worker per panel, up to ``--workers``."""
    from apollo_blender_core.render_farm import dashboard_link, farm_client
    from apollo_blender_core.render_farm.cluster import quiet_dask_logs
    from apollo_blender_core.render_farm.panels import render_panels_on_farm

    settings = dataclasses.replace(settings_from_args(args), resolution=resolution)
    figure = Path(args.render)
    blend = Path(args.output) if args.output else figure.with_name(f".{figure.stem}.figure.blend")
    if not args.output:  # -o is saved already
        save(blend)
    workers = None if args.workers is None else min(args.workers, count)
    try:
        with quiet_dask_logs(), farm_client(workers, args.scheduler, blender_threads=settings.threads,
                                            lazy=False) as client:
            link = dashboard_link(client)
            print(f"dask dashboard: {link}" if link else "dask dashboard: none (install bokeh for one)",
                  file=sys.stderr)
            return render_panels_on_farm(client, blend, count, out_dir, settings, ship=args.ship,
                                         progress=not args.quiet)
    finally:
        if not args.output:
            blend.unlink(missing_ok=True)
