"""`apollo-blender figure` (session or rosbag -> a paper figure: PNG + PDF, and optionally the .blend).

The figure is planned in pure code (:func:`~apollo_blender_core.planning.figure.plan.plan_figure`), applied to the
replayed scene in Blender, rendered panel by panel (here, or as tasks on a Dask cluster) and laid out on a page
(:func:`~apollo_blender_core.planning.figure.page.compose_page`). bpy is imported only inside the command, so
``--help`` stays fast and works without Blender.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import re
import tempfile
from pathlib import Path
from typing import Any

from apollo_blender_core.cli.common import stdout_on_stderr
from apollo_blender_core.cli.options import LEGEND, OUTPUT, check_output_path, quality_of
from apollo_blender_core.cli.render import farm_requested, render_figure_on_farm
from apollo_blender_core.cli.replay import _Stages, add_scene_arguments, check_input, robot_notes, scene_plan_arguments
from apollo_blender_core.errors import OptionError
from apollo_blender_core.planning.figure.layout import parse_width
from apollo_blender_core.planning.figure.model import (
    DEFAULT_DPI,
    DEFAULT_GHOSTS,
    PAPER_COLUMN_IN,
    PAPER_PAGE_IN,
    VIEWS,
    FigureOptions,
)


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    """Add ``figure`` to ``subparsers``."""
    p = subparsers.add_parser(
        "figure",
        help="make a paper figure of a session or rosbag: ghosts, trails, strips, views (PNG + PDF)",
        description="Make a print-ready figure of what the robot did, from any input replay takes: copies of the "
                    "robot at chosen instants (ghosts) coloured along a time gradient, the path of a link or TF "
                    "frame as a tube coloured by time (trail), one panel per instant (strip) or per camera (views), "
                    "the world displays of each instant, labels and colour bars. Writes FIG.png and FIG.pdf beside "
                    "it (vector text and bars, raster panels), sized for a paper column; -o also saves the scene. "
                    "Without figure options: 6 ghosts over the whole run, a trail of the tool (of the base, for a "
                    "mobile robot), the legend. See docs/figures.md.",
        epilog="examples:\n"
               "  apollo-blender figure session.mcap --render fig.png\n"
               "  apollo-blender figure session.mcap --render fig.png --ghosts 8 --from 2 --to 9 --gradient "
               "1f5fd6:f04d1a\n"
               "  apollo-blender figure session.mcap --render fig.png --fade --ghost-links 'wrist|tool' "
               "--trail tool0\n"
               "  apollo-blender figure run.bag --render strip.png --strip 0,2,4,6 --columns 2 --labels "
               "'reach,grasp,lift,place' --width 7in\n"
               "  apollo-blender figure session.mcap --render views.png --views iso,front,side,top --at 4.5\n"
               "  apollo-blender figure session.mcap --render fig.png -o fig.blend --quality final --workers 2",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("input", metavar="INPUT", help="session .mcap, ROS 1 .bag, ROS 2 bag folder or bare .mcap")
    p.add_argument("--render", metavar="FIG.png", required=True,
                   help="write the figure to FIG.png and the same page to FIG.pdf beside it")
    OUTPUT.add(p, what="the figure's scene to this .blend file (it renders as the figure's panels do)",
               metavar="SCENE.blend")
    add_figure_arguments(p)
    add_scene_arguments(p, trail_default="the tool (the link the most joints move), or the moving root of a "
                                         "mobile robot", panels=True)
    p.set_defaults(func=run_figure)


def add_figure_arguments(p: argparse.ArgumentParser) -> None:
    """The options of what the figure shows and of its page; read them with :func:`figure_options`."""
    g = p.add_argument_group("the figure (docs/figures.md)")
    g.add_argument("--ghosts", type=_whole("--ghosts"), metavar="N",
                   help=f"copies of the robot at N instants evenly spaced over --from..--to, the first and last "
                        f"included (default: {DEFAULT_GHOSTS})")
    g.add_argument("--from", dest="from_s", type=_seconds("--from"), metavar="S",
                   help="the figure's span starts S seconds after the run's start (default: the start)")
    g.add_argument("--to", dest="to_s", type=_seconds("--to"), metavar="S",
                   help="the figure's span ends S seconds after the run's start (default: the end)")
    g.add_argument("--at", dest="at_s", type=_instants("--at"), metavar="T1,T2,...",
                   help="the ghosts' instants, seconds from the run's start, instead of --ghosts")
    g.add_argument("--gradient", type=_gradient, metavar="A:B",
                   help="the ghosts' colours from the first instant to the last, sRGB hex (1f5fd6:f04d1a; '#' "
                        "optional) (default: the paper's blue to orange)")
    g.add_argument("--fade", action="store_true",
                   help="the ghosts in the robot's own colours, older ones more transparent, instead of a gradient")
    g.add_argument("--ghost-links", type=_regex, metavar="REGEX",
                   help="ghost only the links whose names match (re.search); the others are drawn once, at the "
                        "last instant")
    g.add_argument("--strip", dest="strip_s", type=_instants("--strip"), metavar="T1,T2,...",
                   help="one panel per instant, all through the same camera, each labelled with its time")
    g.add_argument("--columns", type=_whole("--columns"), metavar="K",
                   help="panels per row (default: a strip in one row; views three a row, four two by two)")
    g.add_argument("--labels", type=_labels, metavar="A,B,...",
                   help="a caption per panel of a strip (or of views), after its time")
    g.add_argument("--views", type=_views, metavar=",".join(VIEWS),
                   help="one panel per camera: iso (perspective), front, side, top (orthographic), all showing "
                        "the ghosts (one --at T: one instant from several cameras)")
    g.add_argument("--width", dest="width_in", type=parse_width, default=PAPER_COLUMN_IN, metavar="3.5in|7in",
                   help=f"the page's width: {PAPER_COLUMN_IN:g}in a paper column, {PAPER_PAGE_IN:g}in a page; mm, "
                        f"cm and pt too (default: {PAPER_COLUMN_IN:g}in)")
    g.add_argument("--dpi", type=_whole("--dpi"), default=DEFAULT_DPI, metavar="N",
                   help=f"the page's pixels per inch; the panels render at the page's pixels (default: "
                        f"{DEFAULT_DPI})")
    LEGEND.add(g, note="with the time bars of trails and of the ghosts' gradient, on the page; default: on",
               default=True)


# --- reading the figure options ----------------------------------------------------------------------------------
def _whole(flag: str) -> Any:
    def read(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise OptionError(f"{flag} takes a whole number of at least 1, got {text!r}") from None
        if value < 1:
            raise OptionError(f"{flag} takes a whole number of at least 1, got {text!r}")
        return value

    return read


def _seconds(flag: str) -> Any:
    def read(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value >= 0):
            raise OptionError(f"{flag} takes seconds >= 0 from the run's start, got {text!r}")
        return value

    return read


def _instants(flag: str) -> Any:
    seconds = _seconds(flag)

    def read(text: str) -> tuple[float, ...]:
        parts = [part for part in text.replace(" ", ",").split(",") if part]
        if not parts:
            raise OptionError(f"{flag} takes seconds separated by commas, e.g. 0,2.5,5; got {text!r}")
        values = tuple(seconds(part) for part in parts)
        if len(set(values)) != len(values):
            raise OptionError(f"{flag} {text}: an instant is given twice")
        return values

    return read


def _gradient(text: str) -> tuple[str, str]:
    from apollo_blender_core.planning.figure.plan import parse_gradient  # numpy and the planning: not for --help

    return parse_gradient(text)


def _regex(text: str) -> str:
    try:
        re.compile(text)
    except re.error as exc:
        raise OptionError(f"--ghost-links {text!r} is not a regular expression: {exc}") from None
    return text


def _labels(text: str) -> tuple[str, ...]:
    return tuple(part.strip() for part in text.split(","))


def _views(text: str) -> tuple[str, ...]:
    names = tuple(part.strip().lower() for part in text.split(",") if part.strip())
    unknown = [name for name in names if name not in VIEWS]
    if unknown or not names:
        raise OptionError(f"--views takes names out of {','.join(VIEWS)} separated by commas, got {text!r}")
    if len(set(names)) != len(names):
        raise OptionError(f"--views {text}: a view is given twice")
    return names


def figure_options(args: argparse.Namespace) -> FigureOptions:
    """The :class:`FigureOptions` the parsed arguments ask for, once they agree with each other.

    Raises:
        OptionError: options that exclude each other (``--at`` with ``--ghosts``, ``--strip`` with ``--views``,
            ``--fade`` with ``--gradient``...), ``--from`` not before ``--to``, or captions that do not match the
            panels.
    """
    chosen = [flag for flag, value in (("--ghosts", args.ghosts), ("--at", args.at_s), ("--strip", args.strip_s))
              if value is not None]
    if len(chosen) > 1:
        raise OptionError(f"{' and '.join(chosen)} both choose the instants; give one of them")
    if (args.at_s is not None or args.strip_s is not None) and (args.from_s is not None or args.to_s is not None):
        raise OptionError(f"{chosen[0]} gives the instants themselves; --from/--to set the span of --ghosts")
    if args.from_s is not None and args.to_s is not None and args.to_s <= args.from_s:
        raise OptionError(f"--to ({args.to_s:g} s) must be after --from ({args.from_s:g} s)")
    if args.fade and args.gradient is not None:
        raise OptionError("--fade and --gradient both colour the ghosts; give one of them")
    if args.strip_s is not None and args.views is not None:
        raise OptionError("--strip and --views both choose the panels; give one of them")
    panels = len(args.strip_s) if args.strip_s is not None else len(args.views) if args.views is not None else 1
    if args.labels is not None:
        if args.strip_s is None and args.views is None:
            raise OptionError("--labels captions the panels of --strip or --views; give one of them")
        if len(args.labels) != panels:
            what = "--strip instants" if args.strip_s is not None else "--views"
            raise OptionError(f"--labels gives {len(args.labels)} caption(s) for {panels} {what}; give one per panel")
    return FigureOptions(
        ghosts=DEFAULT_GHOSTS if args.ghosts is None else args.ghosts, from_s=args.from_s, to_s=args.to_s,
        at_s=args.at_s, gradient=args.gradient, fade=args.fade, ghost_links=args.ghost_links,
        trails=None if args.trail is None else tuple(args.trail), strip_s=args.strip_s, columns=args.columns,
        labels=args.labels or (), views=args.views or (), width_in=args.width_in, dpi=args.dpi, legend=args.legend)


def figure_span(options: FigureOptions, fps: float) -> tuple[float | None, float | None]:
    """``(start_s, end_s)`` of the replay the figure is made of: ``--from``/``--to`` (None: the run's start or end),
    or the first..last instant of ``--at``/``--strip`` (one instant: that frame and the next)."""
    instants = options.strip_s if options.strip_s is not None else options.at_s
    if instants is None:
        return options.from_s, options.to_s
    first, last = min(instants), max(instants)
    return first, max(last, first + 1.0 / fps)


def panel_resolution(options: FigureOptions) -> tuple[int, int]:
    """The pixels each panel of the figure renders at (the page's width and dpi over its columns), as far as they
    are known before the replay is read: display sizes given in pixels are counted in them. The plan makes a ghost
    or strip panel as tall as what it frames needs."""
    from apollo_blender_core.planning.figure.layout import plan_page
    from apollo_blender_core.planning.figure.plan import PANEL_ASPECT, default_columns, figure_kind

    kind = figure_kind(options)
    count = len(options.strip_s) if options.strip_s is not None else len(options.views) if options.views else 1
    layout = plan_page(count, options.columns or default_columns(kind, count), options.width_in, options.dpi,
                       PANEL_ASPECT, False, 0)
    return layout.panel_px


def run_figure(args: argparse.Namespace) -> int:
    """The ``figure`` command: returns the exit code."""
    figure = figure_options(args)
    if args.resolution is not None:
        raise OptionError("the figure's panels render at the page's pixels: set --width and --dpi, not --resolution")

    from apollo_blender_core.planning.figure.page import check_page_libraries
    from apollo_blender_core.planning.figure.plan import figure_span, plan_figure
    from apollo_blender_core.planning.replay_plan import ReplayOptions

    png = check_output_path(args.render, suffixes=(".png",), option="--render")
    pdf = png.with_suffix(".pdf")
    check_output_path(pdf, suffixes=(".pdf",), option="--render")
    if args.output:
        check_output_path(args.output, suffixes=(".blend",))
    source = check_input(args.input)
    quality = quality_of(args)
    check_page_libraries()
    panel_px = panel_resolution(figure)
    start_s, end_s = figure_span(figure)
    options = ReplayOptions(fps=args.fps, start_s=start_s, end_s=end_s, fixed_frame=args.fixed_frame)
    scene_arguments = scene_plan_arguments(args, camera="auto")
    scene_arguments["default_trails"] = "figure"  # the tool of an arm, the base of a mobile robot

    from apollo_blender_core.blender.figure import apply_figure_plan, render_panels
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.figure.page import compose_page
    from apollo_blender_core.planning.scene_plan import plan_scene

    stages = _Stages(["read", "robot", "plan", "displays", "figure", "scene", "display objects", "camera", "ghosts",
                      "save", "panels", "page"], args.quiet)
    held = contextlib.ExitStack()
    held.enter_context(stdout_on_stderr(args.json))  # Blender's own lines stay off a --json summary
    try:
        plan = plan_scene(source, options, stage=stages.start, still=True, resolution=panel_px, **scene_arguments)
        stages.start("figure")
        figure_plan = plan_figure(plan, figure)
        panel_px = figure_plan.layout.panel_px  # as wide as planned; as tall as what the panels frame
        result = apply_scene_plan(plan, stage=stages.start)
        stages.start("ghosts")
        figure_scene = apply_figure_plan(result, figure_plan)
        result.configure_render(engine=quality.engine, samples=quality.samples, resolution=panel_px,
                                quality=quality.look)
        stages.start("save")
        if args.output:  # the .blend renders in Blender as the figure's first panel
            result.save(Path(args.output))
        stages.start("panels")
        with tempfile.TemporaryDirectory(prefix="apollo_figure_") as folder:
            if farm_requested(args):
                stages.close()  # the farm's progress bar takes over
                panels = render_figure_on_farm(args, result.save, Path(folder), panel_px, len(figure_plan.panels))
            else:
                panels = render_panels(result.scene, Path(folder), engine=quality.engine, samples=quality.samples,
                                       quality=quality.look)
            stages.start("page")
            compose_page(figure_plan.layout, panels, figure_plan.panels, figure_plan.legend, png, pdf)
    finally:
        stages.close()
        held.close()
    return report(args, source, png, pdf, plan, figure_plan, figure_scene, result)


def figure_summary(args: argparse.Namespace, source: Path, png: Path, pdf: Path, plan: Any, figure_plan: Any,
                   figure_scene: Any, result: Any) -> dict[str, Any]:
    """What ``figure --json`` prints: the files, the page, the panels, the instants, trails and legend."""
    layout = figure_plan.layout
    return {
        "input": str(source), "figure": str(png), "pdf": str(pdf), "scene": args.output,
        "summary": result.summary().splitlines(), "kind": figure_plan.kind,
        "size_px": list(layout.size_px), "panel_px": list(layout.panel_px), "columns": layout.columns,
        "rows": layout.rows, "margin_px": layout.margin_px, "gutter_px": layout.gutter_px, "dpi": layout.dpi,
        "width_in": layout.size_px[0] / layout.dpi,
        "panels": [{"time_s": p.time_s, "frame": p.frame, "camera": p.camera, "label": p.label,
                    "caption": p.caption} for p in figure_plan.panels],
        "instants_s": sorted({g.time_s for g in figure_plan.ghosts} or {p.time_s for p in figure_plan.panels}),
        "ghosts": len(figure_plan.ghosts),
        "robots": [s.robot.name for s in result.robot_sources], "trails": list(figure_plan.trails),
        "legend": [{"title": bar.title, "low": bar.low, "high": bar.high} for bar in figure_plan.legend],
        "notes": [*plan.notes, *figure_plan.notes, *figure_scene.problems,
                  *(line.strip() for line in robot_notes(result.robot_sources, verbose=True))],
    }


def report(args: argparse.Namespace, source: Path, png: Path, pdf: Path, plan: Any, figure_plan: Any,
           figure_scene: Any, result: Any) -> int:
    """Print what the figure holds and where it went (as JSON with ``--json``); returns the exit code."""
    summary = figure_summary(args, source, png, pdf, plan, figure_plan, figure_scene, result)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(result.summary())
    instants = ", ".join(f"{t:.2f}" for t in summary["instants_s"])
    kind = {"ghosts": f"{len(summary['instants_s'])} instant(s)", "strip": f"a strip of {len(figure_plan.panels)}",
            "views": f"{len(figure_plan.panels)} views"}.get(figure_plan.kind, figure_plan.kind)
    print(f"figure of {source.name}: {kind} at {instants} s ({summary['ghosts']} robot copies)"
          + (f"; trail of {', '.join(summary['trails'])}" if summary["trails"] else "; no trail"))
    if summary["legend"]:
        print("legend: " + "; ".join(f"{bar['title']} {bar['low']:.3g}..{bar['high']:.3g}"
                                     for bar in summary["legend"]))
    for note in [*plan.notes, *figure_plan.notes, *figure_scene.problems]:
        print(f"note: {note}")
    for line in robot_notes(result.robot_sources, verbose=args.verbose):
        print(line)
    if args.output:
        print(f"wrote {args.output}")
    width, height = summary["size_px"]
    print(f"wrote {png} ({width}x{height} px, {summary['width_in']:.2f} in at {summary['dpi']} dpi) and {pdf}")
    return 0
