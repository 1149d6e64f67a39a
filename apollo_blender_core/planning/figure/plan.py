"""Planning a figure (pure): a :class:`~apollo_blender_core.planning.scene_plan.ScenePlan` and
:class:`~.model.FigureOptions` into a :class:`~.model.FigurePlan` of ghosts, cameras, panels, page and legend.

The scene plan is the replay of the figure's span (:func:`figure_span`, what ``ReplayOptions(start_s, end_s)`` gets),
planned with the figure's trails (``plan_scene(..., default_trails="figure")``: a mobile base that moves, else the
tool of each robot, :func:`~apollo_blender_core.planning.trails.figure_trail_frames`) at the panels' resolution.
:func:`plan_figure` then chooses, all in pure numpy:

- the instants (:func:`figure_instants`): ``ghosts`` evenly over the replay's frames (first and last included), or
  ``at_s``, or ``strip_s``, each snapped to the nearest replay frame, whose time it then is (an instant outside the
  span is refused, naming the span);
- a :class:`~.model.Ghost` per robot per instant, posed exactly as the replay keys that frame:
  ``T_fixed_root[k] @ robot.fk(q[k])`` per link; coloured along the gradient (linear RGB from the first to the last
  instant, default the paper's blue to orange), or, with ``fade``, in the robot's own colours with opacity rising
  from :data:`FADE_ALPHA` to 1; the last instant is always solid. A single instant, and a strip's panels, keep the
  robot's own colours unless a gradient is given. With ``ghost_links`` only the links whose names
  the regular expression finds (``re.search``) are drawn at every instant, the rest once, at the last;
- the cameras: ``figure`` (ghosts, strips), perspective and fitted to every ghost's link boxes and the trails'
  points, or one per view of :data:`~.model.VIEWS` (``iso`` perspective, ``front`` / ``side`` / ``top``
  orthographic, their width fitted to the same points), all at the page's panel resolution;
- the panels, their labels (``t = 2.0 s``, with more decimals when instants are closer than 0.1 s; a view's name)
  and captions (``labels``), the page (:func:`~.layout.plan_page`; the panels of ghosts and strips shaped like
  what they frame, :func:`panel_aspect`) and the legend: a ``time, s`` bar for the trails on their colour map, one
  for the ghosts' gradient, and the displays' colour bars.

A log without a robot (a laser run's TF, a Husky's odometry) makes a figure too: no ghosts, its panels show the
displays and trails at their instants, framed with everything the replay shows.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import FigureError, OptionError
from apollo_blender_core.model.colors import color_map_linear, parse_color, srgb_to_linear
from apollo_blender_core.planning.displays.model import DisplayTrack
from apollo_blender_core.planning.displays.trajectories import ghost_colors, ghost_points
from apollo_blender_core.planning.figure.layout import plan_page
from apollo_blender_core.planning.figure.model import (
    VIEWS,
    FigureCamera,
    FigureOptions,
    FigurePlan,
    FloatArray,
    Ghost,
    LegendBar,
    Panel,
)
from apollo_blender_core.planning.framing import link_bounds, link_box_points, view_angles
from apollo_blender_core.planning.legend import legend_bars
from apollo_blender_core.planning.picture import FRAME_MARGIN, LENS_MM, plan_picture_camera
from apollo_blender_core.planning.replay_plan import NS_PER_S, ReplayPlan
from apollo_blender_core.planning.scene_geometry import frame_points_orthographic, look_rotation, view_direction
from apollo_blender_core.planning.scene_plan import ScenePlan
from apollo_blender_core.planning.trails import (
    MIN_TOOL_TRAIL_M,
    TRAIL_KIND,
    frame_positions,
    tool_link,
    trail_frame,
)
from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE

FIGURE_CAMERA = "figure"
"""The camera of a ghost figure and of every strip panel."""
KINDS = ("ghosts", "strip", "views")
FADE_ALPHA = 0.15
"""With ``fade``, the first instant's opacity; it rises linearly to 1 at the last."""
ISO_AZIMUTH_DEG, ISO_ELEVATION_DEG = -45.0, math.degrees(math.atan(1 / math.sqrt(2)))
"""The ``iso`` view: from the front right (the robot's right, +x and -y), on the cube's diagonal (35.3 deg)."""
ORTHOGRAPHIC_VIEWS = {"front": (1.0, 0.0, 0.0), "side": (0.0, -1.0, 0.0), "top": (0.0, 0.0, 1.0)}
"""The orthographic views' directions from the subject to the camera: looking along -x at the robot's front, along
+y at its right side, along -z down on it."""
PANEL_ASPECT = 4 / 3
"""The panels' width over height for views (several cameras share the page's grid)."""
ASPECT_RANGE = {"ghosts": (1.0, 2.0), "strip": (0.75, 2.0)}
"""The panels of ghosts and strips take the aspect of what the figure camera frames, within these bounds (a tall
robot's strip panels may stand upright; a ghost figure is never taller than wide)."""
LEGEND_SAMPLES = 64
"""Colours a legend bar holds."""
LABEL_DECIMALS = 1
"""Decimals of a strip panel's time (more when its instants are closer than a tenth of a second)."""
MAX_LABEL_DECIMALS = 3


@dataclass(frozen=True)
class Instants:
    """The figure's instants: ``indices`` into the replay frames, their ``times_s`` (seconds from the start of the
    run), Blender ``frames``, and ``notes`` on what was changed (duplicates merged, fewer frames than ghosts)."""

    indices: NDArray[np.int64]
    times_s: FloatArray
    frames: NDArray[np.int64]
    notes: tuple[str, ...] = ()


def figure_kind(options: FigureOptions) -> str:
    """``strip`` (``strip_s``), ``views`` (``views``) or ``ghosts``.

    Raises:
        OptionError: both a strip and views, or ``at_s`` with a strip.
    """
    if options.strip_s is not None and options.views:
        raise OptionError("--strip and --views make different figures; give one of them")
    if options.strip_s is not None and options.at_s is not None:
        raise OptionError("--strip gives the instants itself; drop --at (or use --at without --strip for ghosts)")
    return "strip" if options.strip_s is not None else "views" if options.views else "ghosts"


def _given_instants(options: FigureOptions) -> tuple[str, tuple[float, ...]] | None:
    """The option that gives the instants and its seconds, when one does."""
    if options.strip_s is not None:
        return "--strip", tuple(options.strip_s)
    if options.at_s is not None:
        return "--at", tuple(options.at_s)
    return None


def figure_span(options: FigureOptions) -> tuple[float | None, float | None]:
    """``(start_s, end_s)`` of the replay a figure needs (``ReplayOptions(start_s=..., end_s=...)``; None: that end
    of the run): ``from_s`` / ``to_s`` where given, else, with ``at_s``, the first and last instant (one instant:
    the run up to it, so its trail shows where it came from), with ``strip_s`` the run up to the last instant (each
    panel shows the trail and the displays so far), else the whole run.

    Raises:
        OptionError: an instant that is not a finite number >= 0, none at all, or ``to_s`` not after ``from_s``.
    """
    given = _given_instants(options)
    for name, value in (("--from", options.from_s), ("--to", options.to_s)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise OptionError(f"{name} must be seconds >= 0 from the start of the run, got {value}")
    if options.from_s is not None and options.to_s is not None and options.to_s <= options.from_s:
        raise OptionError(f"--to ({options.to_s:g} s) must be after --from ({options.from_s:g} s)")
    if given is None:
        return options.from_s, options.to_s
    name, seconds = given
    if not seconds:
        raise OptionError(f"{name} needs at least one instant (seconds from the start of the run, e.g. 0.5,2,4)")
    bad = [t for t in seconds if not (math.isfinite(t) and t >= 0)]
    if bad:
        raise OptionError(f"{name} instants must be seconds >= 0 from the start of the run, got {bad[0]}")
    end = options.to_s if options.to_s is not None else max(seconds)
    if name == "--strip":
        return options.from_s, (end if end > (options.from_s or 0.0) else options.to_s)
    start = options.from_s if options.from_s is not None else min(seconds)
    if end <= start:  # one instant: the run up to it (or, at the very start, from it on)
        return (options.from_s, end) if end > (options.from_s or 0.0) else (start, options.to_s)
    return start, end


def frame_times_s(replay: ReplayPlan) -> FloatArray:
    """(F,) the time of every replay frame in seconds from the start of the run (the origin of ``--start``)."""
    stamps = np.asarray(replay.stamps_ns, np.int64)
    start = float(replay.options.start_s or 0.0)
    times: FloatArray = start + (stamps - stamps[0]).astype(np.float64) / NS_PER_S
    return times


def _span_text(times: FloatArray) -> str:
    return f"{times[0]:.3f}..{times[-1]:.3f} s"


def snap_instants(seconds: Sequence[float], times_s: FloatArray, option: str) -> NDArray[np.int64]:
    """The index of the replay frame nearest each of ``seconds`` (times ``times_s (F,)``, sorted).

    Raises:
        OptionError: an instant farther than half a frame outside the span, naming the span.
    """
    t = np.asarray(seconds, np.float64).reshape(-1)
    step = float(np.min(np.diff(times_s))) if times_s.size > 1 else 0.0
    slack = 0.5 * step + 1e-9
    outside = t[(t < times_s[0] - slack) | (t > times_s[-1] + slack)]
    if outside.size:
        raise OptionError(f"{option} {outside[0]:g} s is outside the figure's span {_span_text(times_s)} (seconds "
                          "from the start of the run); give instants within it, or widen the span with --from/--to")
    right = np.minimum(np.searchsorted(times_s, t), times_s.size - 1)  # the first frame at or after each instant
    left = np.maximum(right - 1, 0)
    nearer_left = np.abs(t - times_s[left]) <= np.abs(times_s[right] - t)
    index: NDArray[np.int64] = np.where(nearer_left, left, right).astype(np.int64)
    return index


def figure_instants(replay: ReplayPlan, options: FigureOptions) -> Instants:
    """The figure's instants on ``replay``'s frames (see the module docstring); a strip keeps them in the order
    given, ghosts and views sorted with duplicates (after snapping) merged.

    Raises:
        OptionError: fewer than one ghost, or an instant outside the span.
    """
    times = frame_times_s(replay)
    notes: list[str] = []
    given = _given_instants(options)
    if given is not None:
        name, seconds = given
        index = snap_instants(seconds, times, name)
        if name != "--strip":
            unique = np.unique(index)
            if unique.size < index.size:
                notes.append(f"{name}: {index.size - unique.size} instants fall on the same replay frame as "
                             "another; each is drawn once")
            index = unique
    else:
        if options.ghosts < 1:
            raise OptionError(f"--ghosts must be at least 1, got {options.ghosts}")
        if options.ghosts == 1:
            index = np.array([replay.num_frames - 1], np.int64)
        else:
            index = ghost_points(replay.num_frames, options.ghosts)
        if index.size < options.ghosts:
            notes.append(f"--ghosts {options.ghosts}: the span has only {replay.num_frames} frames; one ghost each")
    frames = np.asarray(replay.frame_numbers, np.int64)[index]
    return Instants(indices=index, times_s=times[index], frames=frames, notes=tuple(notes))


def parse_gradient(text: str) -> tuple[str, str]:
    """``"#1f5bf2:#f24d1a"`` -> the two colours of ``--gradient`` (each as :func:`gradient_colors` reads it).

    Raises:
        OptionError: not two colours separated by ``:``, or a colour that is not one.
    """
    parts = tuple(part.strip() for part in text.split(":"))
    if len(parts) != 2 or not all(parts):
        raise OptionError(f"--gradient must be two colours FIRST:LAST, e.g. '#1a5bf2:#f24d1a', got {text!r}")
    gradient_colors(2, (parts[0], parts[1]))
    return parts[0], parts[1]


def gradient_colors(count: int, gradient: tuple[str, str] | None = None) -> FloatArray:
    """(count, 4) linear RGBA from the first colour of ``gradient`` to the second (sRGB hex, ``#rrggbb`` or
    ``#rgb``), evenly and linearly in linear RGB; None: the paper's
    :data:`~apollo_blender_core.planning.displays.trajectories.EARLY_COLOR` to ``LATE_COLOR``.

    Raises:
        OptionError: a colour that is not one.
    """
    if gradient is None:
        return ghost_colors(count)
    ends = []
    for text in gradient:
        try:
            srgb = parse_color(text)
        except ValueError as error:
            raise OptionError(f"--gradient: {error}") from None
        ends.append(np.concatenate([srgb_to_linear(srgb)[:3].astype(np.float64), [1.0]]))
    return ghost_colors(count, ends[0], ends[1])


def fade_alphas(count: int) -> FloatArray:
    """(count,) opacities rising linearly from :data:`FADE_ALPHA` to 1 (one instant: 1)."""
    if count == 1:
        return np.ones(1)
    alphas: FloatArray = np.linspace(FADE_ALPHA, 1.0, count)
    return alphas


def ghosted_links(scene_plan: ScenePlan, pattern: str | None) -> list[tuple[str, ...]]:
    """Per robot of the replay, the links drawn at every instant: all of them, or those whose names ``pattern``
    finds (``re.search``).

    Raises:
        OptionError: a pattern that is not a regular expression, or one that finds no link of any robot (the
            message lists some link names).
    """
    robots = [motion.robot for motion in scene_plan.replay.robots]
    every = [tuple(str(name) for name in robot.link_names) for robot in robots]
    if pattern is None:
        return every
    try:
        expression = re.compile(pattern)
    except re.error as error:
        raise OptionError(f"--ghost-links {pattern!r} is not a regular expression: {error}") from None
    chosen = [tuple(name for name in names if expression.search(name)) for names in every]
    if every and not any(chosen):
        names = [name for robot_names in every for name in robot_names]
        raise OptionError(f"--ghost-links {pattern!r} matches no link; links: {', '.join(names[:12])}"
                          f"{' ...' if len(names) > 12 else ''}")
    return chosen


def plan_ghosts(scene_plan: ScenePlan, instants: Instants, options: FigureOptions, kind: str) -> list[Ghost]:
    """A :class:`~.model.Ghost` per instant per robot, instant after instant (see the module docstring)."""
    count = instants.indices.size
    # one instant (views of one pose) has no time to colour: the robot keeps its own colours, as a strip's panels do
    own_colors = options.fade or (options.gradient is None and (kind == "strip" or count == 1))
    colors = None if own_colors else gradient_colors(count, options.gradient)
    alphas = fade_alphas(count) if options.fade and kind != "strip" else np.ones(count)
    links = ([tuple(str(n) for n in m.robot.link_names) for m in scene_plan.replay.robots] if kind == "strip"
             else ghosted_links(scene_plan, options.ghost_links))
    ghosts = []
    for i, (k, time_s, frame) in enumerate(zip(instants.indices, instants.times_s, instants.frames, strict=True)):
        last = i == count - 1
        for r, motion in enumerate(scene_plan.replay.robots):
            names = [str(n) for n in motion.robot.link_names]
            drawn = tuple(names) if last else links[r]
            if not drawn:
                continue
            columns = [names.index(name) for name in drawn]
            T_root_link = motion.robot.fk(np.asarray(motion.q, np.float64)[int(k)])[columns]
            T_world_link = np.asarray(motion.T_fixed_root, np.float64)[int(k)] @ T_root_link
            ghosts.append(Ghost(robot=r, name=str(motion.robot.name), time_s=float(time_s), frame=int(frame),
                                links=drawn, T_world_link=T_world_link,
                                color=None if colors is None else np.array(colors[i], np.float64),
                                alpha=1.0 if last else float(alphas[i]),
                                panels=(i,) if kind == "strip" else ()))
    return ghosts


def trail_tracks(scene_plan: ScenePlan) -> list[DisplayTrack]:
    """The replay's trail tracks (:mod:`~apollo_blender_core.planning.trails`)."""
    return [track for track in scene_plan.displays if track.kind == TRAIL_KIND]


def figure_points(scene_plan: ScenePlan, ghosts: Sequence[Ghost]) -> FloatArray:
    """World points ``(n, 3)`` the figure's cameras fit: the corners of every ghost's link boxes (as a spawned
    robot shows them, :func:`~apollo_blender_core.planning.framing.link_bounds`), their origins, and the trails'
    points; without a robot, also everything the replay shows (``scene_plan.framing``: a floor plan's scans)."""
    bounds = [link_bounds(source.robot, source.chain) for source in scene_plan.robot_sources]
    parts = []
    for ghost in ghosts:
        names = [str(n) for n in scene_plan.replay.robots[ghost.robot].robot.link_names]
        boxes: list[FloatArray] = []
        poses: list[FloatArray] = []
        for link, T_world_link in zip(ghost.links, ghost.T_world_link, strict=True):
            box = bounds[ghost.robot][names.index(link)] if ghost.robot < len(bounds) else None
            if box is not None:
                boxes.append(box)
                poses.append(T_world_link)
        if boxes:
            parts.append(link_box_points(np.stack(boxes), np.stack(poses)))
        parts.append(np.asarray(ghost.T_world_link, np.float64)[:, :3, 3])
    parts += [np.asarray(track.geometry.points, np.float64).reshape(-1, 3) for track in trail_tracks(scene_plan)]
    if not scene_plan.replay.robots and scene_plan.framing is not None:
        parts.append(np.asarray(scene_plan.framing.points, np.float64).reshape(-1, 3))
    points = np.concatenate(parts) if parts else np.zeros((0, 3))
    finite: FloatArray = points[np.isfinite(points).all(axis=1)]
    return finite


def plan_camera(name: str, points: FloatArray, resolution: tuple[int, int], *, has_robot: bool = True
                ) -> FigureCamera:
    """The camera ``name`` (``figure`` or a view of :data:`~.model.VIEWS`) fitted to ``points`` at ``resolution``.

    Raises:
        FigureError: an unknown view name, or nothing to frame.
    """
    if not len(points):
        raise FigureError("the figure has nothing to frame: no robot link with geometry, no trail and no display")
    if name in ORTHOGRAPHIC_VIEWS:
        placement = frame_points_orthographic(points, ORTHOGRAPHIC_VIEWS[name], aspect=resolution[0] / resolution[1],
                                              margin=FRAME_MARGIN)
        return FigureCamera(name, placement, True, LENS_MM, resolution)
    if name == "iso":
        azimuth, elevation = ISO_AZIMUTH_DEG, ISO_ELEVATION_DEG
    elif name == FIGURE_CAMERA:
        azimuth, elevation = view_angles(points, has_robot=has_robot)
    else:
        raise FigureError(f"unknown view {name!r}; choose from {', '.join(VIEWS)}")
    picture = plan_picture_camera(points, resolution, azimuth_deg=azimuth, elevation_deg=elevation)
    return FigureCamera(name, picture.placement, False, picture.lens_mm, resolution)


def time_label_decimals(times_s: ArrayLike) -> int:
    """Decimals that tell instants ``times_s`` apart: :data:`LABEL_DECIMALS`, more when two are closer than a
    tenth of a second (at most :data:`MAX_LABEL_DECIMALS`)."""
    t = np.unique(np.asarray(times_s, np.float64))
    decimals = LABEL_DECIMALS
    while decimals < MAX_LABEL_DECIMALS and len({f"{v:.{decimals}f}" for v in t}) < t.size:
        decimals += 1
    return decimals


def time_label(time_s: float, decimals: int = LABEL_DECIMALS) -> str:
    """``t = 2.0 s``."""
    return f"t = {time_s:.{decimals}f} s"


def _check_views(views: Sequence[str]) -> None:
    unknown = [v for v in views if v not in VIEWS]
    if unknown:
        raise OptionError(f"--views {','.join(unknown)}: unknown view; choose from {', '.join(VIEWS)}")
    if len(set(views)) < len(views):
        raise OptionError(f"--views {','.join(views)} names a view twice")


def plan_panels(kind: str, instants: Instants, options: FigureOptions) -> list[Panel]:
    """The panels of a figure of ``kind`` (see the module docstring), captions from ``options.labels``.

    Raises:
        OptionError: more labels than panels, or an unknown view.
    """
    last_frame, last_time = int(instants.frames[-1]), float(instants.times_s[-1])
    if kind == "strip":
        decimals = time_label_decimals(instants.times_s)
        panels = [Panel(int(f), float(t), FIGURE_CAMERA, time_label(float(t), decimals))
                  for f, t in zip(instants.frames, instants.times_s, strict=True)]
    elif kind == "views":
        _check_views(options.views)
        panels = [Panel(last_frame, last_time, view, view) for view in options.views]
    else:
        panels = [Panel(last_frame, last_time, FIGURE_CAMERA)]
    if len(options.labels) > len(panels):
        raise OptionError(f"--labels gives {len(options.labels)} captions for {len(panels)} panel"
                          f"{'s' if len(panels) != 1 else ''}; give at most one a panel")
    return [Panel(p.frame, p.time_s, p.camera, p.label, options.labels[i] if i < len(options.labels) else "")
            for i, p in enumerate(panels)]


def _bar(colors: FloatArray, alpha: float = 1.0) -> FloatArray:
    out = np.ones((colors.shape[0], 4))
    out[:, :colors.shape[1]] = colors[:, :4]
    if colors.shape[1] < 4:
        out[:, 3] = alpha
    return out


def plan_legend(scene_plan: ScenePlan, instants: Instants, options: FigureOptions, kind: str,
                ghosts_colored: bool) -> list[LegendBar]:
    """The figure's colour bars: the trails' time (on the trails' colour map, over the replay), the ghosts'
    gradient (over their instants) and the displays' colour scales; none without ``options.legend``."""
    if not options.legend:
        return []
    times = frame_times_s(scene_plan.replay)
    samples = np.linspace(0.0, 1.0, LEGEND_SAMPLES)
    trails = trail_tracks(scene_plan)
    both = bool(trails) and ghosts_colored
    bars = []
    if trails:
        display = scene_plan.display_options
        colors = _bar(color_map_linear(display.color_map, samples).astype(np.float64), display.alpha)
        bars.append(LegendBar("trail time, s" if both else "time, s", float(times[0]), float(times[-1]), colors))
    if ghosts_colored and instants.indices.size > 1:
        bars.append(LegendBar("ghost time, s" if both else "time, s", float(instants.times_s[0]),
                              float(instants.times_s[-1]), gradient_colors(LEGEND_SAMPLES, options.gradient)))
    bars += legend_bars(scene_plan.displays, LEGEND_SAMPLES)
    return bars


def _trail_notes(scene_plan: ScenePlan, options: FigureOptions, trails: Sequence[str]) -> list[str]:
    """What the default trails were (or why a robot's tool has none)."""
    if options.trails is not None:
        return []
    notes = []
    for motion in scene_plan.replay.robots:
        robot = motion.robot
        if trails or not robot.child_joints(robot.root_link):
            continue
        tool = tool_link(motion)
        positions = frame_positions(tool, scene_plan.replay, None)
        if positions is not None and float(np.max(np.ptp(positions, axis=0))) <= MIN_TOOL_TRAIL_M:
            notes.append(f"no trail: the tool link {tool} of {robot.name} moves less than "
                         f"{MIN_TOOL_TRAIL_M * 100:g} cm over the span (--trail LINK draws one)")
    for frame in trails:
        owners = [m for m in scene_plan.replay.robots if frame in m.robot.link_names]
        if owners and frame == owners[0].robot.root_link:
            notes.append(f"trail of the base {frame} of {owners[0].robot.name} (choose others with --trail)")
        elif owners:
            notes.append(f"trail of the tool link {frame} of {owners[0].robot.name} (choose others with --trail)")
        else:
            notes.append(f"trail of the frame {frame} (choose others with --trail)")
    return notes


def panel_aspect(kind: str, points: FloatArray, *, has_robot: bool = True) -> float:
    """The panels' width over height: :data:`PANEL_ASPECT` for views; for ghosts and strips that of ``points``
    seen from the figure camera's direction (their extent across and up the picture), within
    :data:`ASPECT_RANGE`."""
    if kind not in ASPECT_RANGE or len(points) < 2:
        return PANEL_ASPECT
    azimuth, elevation = view_angles(points, has_robot=has_robot)
    local = points @ look_rotation(view_direction(azimuth, elevation))
    across, up = np.ptp(local[:, 0]), np.ptp(local[:, 1])
    low, high = ASPECT_RANGE[kind]
    return float(np.clip(across / up, low, high)) if up > 1e-9 else high


def default_columns(kind: str, num_panels: int) -> int:
    """A strip's panels in one row; views in rows of up to three (four: two by two); a ghost figure's one."""
    if kind == "views":
        return 2 if num_panels == 4 else min(num_panels, 3)
    return num_panels


def plan_figure(scene_plan: ScenePlan, options: FigureOptions) -> FigurePlan:
    """The figure of ``scene_plan`` (the replay of :func:`figure_span`) that ``options`` ask for.

    Raises:
        OptionError: instants outside the replayed span, a bad gradient, regular expression, view, label count or
            page (width, dpi, columns).
        FigureError: nothing to frame.
    """
    kind = figure_kind(options)
    replay = scene_plan.replay
    instants = figure_instants(replay, options)
    ghosts = plan_ghosts(scene_plan, instants, options, kind)
    panels = plan_panels(kind, instants, options)
    if kind != "strip":
        every = tuple(range(len(panels)))
        ghosts = [Ghost(g.robot, g.name, g.time_s, g.frame, g.links, g.T_world_link, g.color, g.alpha, every)
                  for g in ghosts]
    ghosts_colored = any(g.color is not None for g in ghosts)
    legend = plan_legend(scene_plan, instants, options, kind, ghosts_colored)
    captions = any(p.caption for p in panels)
    labelled = kind != "ghosts" or captions
    points = figure_points(scene_plan, ghosts)
    layout = plan_page(len(panels), options.columns or default_columns(kind, len(panels)), options.width_in,
                       options.dpi, panel_aspect(kind, points, has_robot=bool(replay.robots)), labelled, len(legend),
                       label_lines=1 + int(captions and kind != "ghosts"))
    names = list(dict.fromkeys(p.camera for p in panels))
    cameras = tuple(plan_camera(name, points, layout.panel_px, has_robot=bool(replay.robots)) for name in names)
    trails = tuple(trail_frame(track) for track in trail_tracks(scene_plan))
    notes = list(instants.notes) + _trail_notes(scene_plan, options, trails)
    hidden = redundant_odometry(scene_plan, trails)
    if hidden:
        notes.append(f"the odometry arrows of {', '.join(hidden)} are left out: the trail draws the path they mark "
                     "(--displays naming the topic keeps them)")
    if not replay.robots:
        notes.append(f"{scene_plan.source.name} replays no robot: the panels show its displays and trails at their "
                     "instants (a robot's description, --urdf/--urdd, adds ghosts)")
    if kind == "strip" and options.ghost_links is not None:
        notes.append("--ghost-links: a strip draws the whole robot in each panel; ignored")
    return FigurePlan(kind=kind, ghosts=tuple(ghosts), trails=trails, cameras=cameras, panels=tuple(panels),
                      layout=layout, legend=tuple(legend), notes=tuple(notes), hidden_displays=hidden)


def redundant_odometry(scene_plan: ScenePlan, trails: Sequence[str]) -> tuple[str, ...]:
    """The odometry topics a figure leaves out: with a trail drawn, their arrows along the same path hide its colours
    by time; unless the displays were chosen (``display_topics``), which keeps what was asked for."""
    if not trails or scene_plan.display_topics is not None:
        return ()
    return tuple(track.topic for track in scene_plan.displays if track.msgtype == ODOMETRY_TYPE)
