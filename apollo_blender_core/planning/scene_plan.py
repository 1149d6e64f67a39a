"""Everything a replayed scene needs, prepared from a source in one call (pure: no bpy).

:func:`plan_scene` reads a session or bag (markers streamed into the planner while reading, see
:mod:`.marker_stream`), chooses the robots and builds their URDDs (:mod:`.replay_robots`, cached), plans the frames,
joints, bases and marker timeline (:func:`~apollo_blender_core.planning.replay_plan.plan_replay`), finds the files of
the meshes that markers name, plans the world displays (point clouds, scans, maps, poses, cameras, planned
trajectories: :mod:`.displays`), read in the same pass with the thinning of their options, and samples what the
automatic camera, lights and ground should fit (:mod:`.framing`: robots, markers and displays). The
:class:`ScenePlan` it returns is applied to a Blender scene by
:func:`apollo_blender_core.blender.replay_scene.apply_scene_plan`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays import (
    DISPLAY_PLANNERS,
    DisplayOptions,
    DisplayTrack,
    arrows,
    camera,
    lines,
    maps,
    plan_displays,
    points,
    trajectories,
)
from apollo_blender_core.planning.displays.points import PLANNERS as POINTS_PLANNERS
from apollo_blender_core.planning.displays.points import auto_color_name
from apollo_blender_core.planning.framing import AUTO_GROUND, Framing, ground_height, ground_under_maps
from apollo_blender_core.planning.marker_stream import read_session_for_replay
from apollo_blender_core.planning.markers import MarkerTimeline
from apollo_blender_core.planning.markers.model import mesh_resource_file
from apollo_blender_core.planning.picture import PictureCamera
from apollo_blender_core.planning.replay_plan import (
    ReplayOptions,
    ReplayPlan,
    frame_range,
    lookup_many_or_nan,
    plan_replay,
)
from apollo_blender_core.planning.replay_robots import (
    RobotSource,
    assets_key,
    default_cache_root,
    robots_for_replay,
    safe_relative_path,
)
from apollo_blender_core.planning.scene_camera import FRAMING_CAMERAS, plan_scene_camera
from apollo_blender_core.planning.scene_geometry import LIGHTING_PRESETS
from apollo_blender_core.planning.stages import StageClock
from apollo_blender_core.planning.trails import plan_trails
from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE
from apollo_blender_core.session.display_reading import DisplayLimits, DisplayReading, describe

if TYPE_CHECKING:
    from apollo_blender_core.session.reader import Session
    from apollo_blender_core.urdd.chain import Chain

LOOKS = ("none", *LIGHTING_PRESETS)
#: message type -> the kind of display track it becomes (``DisplayTrack.kind``)
DISPLAY_KINDS = {msgtype: kind for kind, table in (
    (points.POINTS_KIND, points.PLANNERS), (lines.LINES_KIND, lines.PLANNERS), (arrows.ARROWS_KIND, arrows.PLANNERS),
    (maps.MAP_KIND, maps.PLANNERS), (trajectories.TRAJECTORY_KIND, trajectories.PLANNERS),
    (camera.CAMERA_KIND, {camera.CAMERA_INFO_TYPE: None}), (camera.IMAGE_KIND, dict.fromkeys(camera.IMAGE_TYPES)),
) for msgtype in table}


class ScenePlanning(TypedDict, total=False):
    """The keyword arguments of :func:`plan_scene` besides ``stage``, for callers that pass them on
    (:func:`apollo_blender_core.replay.replay_to_scene`)."""

    urdf: str | os.PathLike[str] | None
    urdd: str | os.PathLike[str] | None
    package_paths: Mapping[str, Path] | None
    hulls: bool
    decomposition: bool
    cache_dir: str | os.PathLike[str] | None
    camera: str
    look: str
    ground_z: float | str | None
    progress: bool
    display_options: DisplayOptions | None
    display_topics: Collection[str] | None
    trails: Sequence[str] | None
    default_trails: str


@dataclass
class ScenePlan:
    """A replay ready to be applied to a Blender scene.

    Attributes:
        source: the session or bag it was planned from.
        replay: frames, robot motions and marker timeline.
        robot_sources: one per ``replay.robots`` entry: the model, its URDD chain (None: meshes from the model),
            where it came from.
        resources: MESH_RESOURCE URI -> local file, for every marker mesh that could be found.
        framing: what the automatic camera, lights and ground fit (None when ``camera`` and ``look`` need none):
            the camera everything shown (with ``camera="robot"``: the robots and markers only), the lights and
            ground the robots and markers.
        displays: one track per display topic read (``displays/<topic>`` collections in Blender), then one per
            trail (:mod:`.trails`, ``displays/trail/<frame>``), their sizes in pixels measured from ``picture``.
        camera: a mode of :data:`~apollo_blender_core.planning.scene_camera.FRAMING_CAMERAS`, ``"none"`` or the
            name of a camera object of the scene.
        picture: the camera fitted to the framing, for the figure's resolution (None: no camera is fitted).
        look: a lighting preset of :data:`~apollo_blender_core.planning.scene_geometry.LIGHTING_PRESETS`
            (``"studio"`` also adds a ground plane) or ``"none"``.
        ground_z: height of the studio ground in the fixed frame (m; resolved from ``plan_scene``'s), None for no
            ground.
        problems: warnings from reading, the robots and planning, each once.
        timings_s: wall time per stage (read, robot, plan, displays).
        notes: lines to tell the user about choices made for them (a robot's neighbourhood framed in a still).
        display_options: the options the displays and trails were planned with.
        display_topics: the display topics asked for (None: every topic of a displayed type).
    """

    source: Path
    replay: ReplayPlan
    robot_sources: list[RobotSource]
    resources: dict[str, Path] = field(default_factory=dict)
    framing: Framing | None = None
    displays: list[DisplayTrack] = field(default_factory=list)
    camera: str = "auto"
    look: str = "studio"
    ground_z: float | None = 0.0
    problems: list[str] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    picture: PictureCamera | None = None
    notes: list[str] = field(default_factory=list)
    display_options: DisplayOptions = field(default_factory=DisplayOptions)
    display_topics: tuple[str, ...] | None = None

    @property
    def chains(self) -> list[Chain | None]:
        """The URDD chain of every robot (None where it spawns from its model)."""
        return [source.chain for source in self.robot_sources]


def plan_scene(
    source: str | os.PathLike[str],
    options: ReplayOptions | None = None,
    *,
    urdf: str | os.PathLike[str] | None = None,
    urdd: str | os.PathLike[str] | None = None,
    package_paths: Mapping[str, Path] | None = None,
    hulls: bool = False,
    decomposition: bool = False,
    cache_dir: str | os.PathLike[str] | None = None,
    camera: str = "auto",
    look: str = "studio",
    ground_z: float | str | None = AUTO_GROUND,
    stage: Callable[[str], object] | None = None,
    progress: bool = False,
    display_options: DisplayOptions | None = None,
    display_topics: Collection[str] | None = None,
    frames: str | None = None,
    still: bool = False,
    video: bool = False,
    resolution: tuple[int, int] | None = None,
    trails: Sequence[str] | None = None,
    default_trails: str = "base",
) -> ScenePlan:
    """Read ``source`` and prepare everything its scene needs.

    Args:
        source: a session, ROS 1 bag, ROS 2 bag folder or bare MCAP.
        options: frames per second, window, speed, fixed frame (default :class:`ReplayOptions`).
        urdf, urdd, package_paths, hulls, decomposition, cache_dir: the robot (see
            :func:`~apollo_blender_core.planning.replay_robots.robots_for_replay`); ``cache_dir`` also holds the
            marker meshes attached to the session.
        camera: ``"auto"`` (frame everything shown over the whole replay: robots, markers and displays, see
            :func:`~apollo_blender_core.planning.framing.display_points`; a still never shows its robot as a
            speck), ``"all"`` (everything, however small the robot), ``"frame"`` or ``"instant"`` (what the
            rendered frames show), ``"robot"`` (robots and markers only: a large map or cloud does not shrink the
            robot), ``"none"``, or a camera object name (:mod:`~apollo_blender_core.planning.scene_camera`).
        look: ``"studio"`` (lights + ground plane), another lighting preset, or ``"none"``.
        ground_z: the studio ground's height in the fixed frame (m), None for no ground, or ``"auto"`` (default): z = 0
            under a robot (where RViz draws its grid), just under the data without one
            (:func:`~apollo_blender_core.planning.framing.ground_height`); with a map shown at or below it, the
            ground goes just under the lowest map.
        stage: optional callable ``stage(name)`` called as each stage (read, robot, plan, displays) starts.
        progress: a progress bar over the messages while reading.
        display_options: how displays look and how much of them is kept (default :class:`DisplayOptions`).
        display_topics: the display topics shown (None: every topic of a displayed type; empty: none).
        frames: the frames rendered, as ``--frames`` takes them (``"A:B"``, ``"A"``; negatives count from the
            end); None: a still's last frame, a video's every frame.
        still, video: the render is pictures (PNG) or a video; neither: only the scene is made.
        resolution: ``(width, height)`` of the figure, the pixels display sizes are counted in (default
            :data:`~apollo_blender_core.planning.picture.FIGURE_RESOLUTION`).
        trails: TF frames or robot links whose path over the replay is drawn (:mod:`.trails`; None: the moving
            root of a mobile robot, unless ``display_topics`` chooses the displays; empty: none).
        default_trails: what ``trails=None`` draws: ``"base"`` (the above) or ``"figure"`` (that, else the tool of
            each robot, whatever ``display_topics`` chooses: :func:`~apollo_blender_core.planning.trails.
            figure_trail_frames`).

    Raises:
        ReplayError: an unknown ``look``, a display topic the source does not have, or a source with neither a
            usable robot nor markers nor displays.
        SessionError: a source that cannot be read.
    """
    if look not in LOOKS:
        raise ReplayError(f"unknown look {look!r}; choose one of {', '.join(LOOKS)}")
    options = options or ReplayOptions()
    path = Path(source)
    package_paths = dict(package_paths or {})
    cache_root = Path(cache_dir).expanduser() if cache_dir else None
    clock = StageClock(stage)
    clock.begin("read")
    display_options = display_options or DisplayOptions()
    session, marker_stream = read_session_for_replay(path, progress=progress, max_points=options.max_marker_points,
                                                     displays=display_reading(display_options, display_topics))
    check_display_topics(session, display_topics)
    clock.begin("robot")
    problems: list[str] = []
    robot_sources = robots_for_replay(session, urdf=urdf, urdd=urdd, package_paths=package_paths, hulls=hulls,
                                      decomposition=decomposition, cache_root=cache_root, problems=problems)
    if not robot_sources and marker_stream.num_events == 0 and not session.displays:
        raise ReplayError(f"{path} has nothing to replay: no usable robot, no markers and no displays"
                          + (f" ({'; '.join(problems)})" if problems else ""))
    clock.begin("plan")
    replay = plan_replay(session, [s.robot for s in robot_sources], options, markers=marker_stream)
    resources = marker_resource_files(replay.markers, getattr(session, "assets", {}) or {}, package_paths, cache_root)
    tracks: list[DisplayTrack] = []
    if session.displays:
        clock.begin("displays")
        tf = session.tf
        tracks = plan_displays(list(session.displays.values()), replay.stamps_ns, replay.frame_numbers,
                               replay.fixed_frame, lambda target, frame, at: lookup_many_or_nan(tf, target, frame, at),
                               session.header_to_log_ns, display_options,
                               robot=robot_sources[0].robot if robot_sources else None)
    trail_problems: list[str] = []
    if trails is None and display_topics is not None and default_trails == "base":
        trails = []  # displays chosen by name: no trail unless asked for (a figure keeps its tool's)
    tracks += plan_trails(replay, trails, lambda target, frame, at: lookup_many_or_nan(session.tf, target, frame, at),
                          session.tf.frames, odometry=[m for m in session.displays.values()
                                                       if m.msgtype == ODOMETRY_TYPE],
                          header_to_log_ns=session.header_to_log_ns, radius_m=display_options.line_diameter_m / 2,
                          color_map=display_options.color_map, alpha=display_options.alpha, problems=trail_problems,
                          default=default_trails)
    shot = frame_range(frames, int(replay.frame_numbers[0]), replay.frame_end)

    def replan(topics: Collection[str], sized: DisplayOptions) -> list[DisplayTrack]:
        tf = session.tf
        return plan_displays([session.displays[t] for t in topics], replay.stamps_ns, replay.frame_numbers,
                             replay.fixed_frame, lambda target, frame, at: lookup_many_or_nan(tf, target, frame, at),
                             session.header_to_log_ns, sized, robot=robot_sources[0].robot if robot_sources else None)

    chains = [s.chain for s in robot_sources]
    scene_camera = plan_scene_camera(replay, chains, resources, tracks, display_options, replan,
                                     camera=camera if camera in FRAMING_CAMERAS else "auto", shot=shot, still=still,
                                     video=video, resolution=resolution)
    tracks = scene_camera.displays
    framing = scene_camera.framing if camera in FRAMING_CAMERAS or look != "none" else None
    picture = scene_camera.picture if camera in FRAMING_CAMERAS else None
    notes = scene_camera.notes if camera in FRAMING_CAMERAS else []
    clock.end()
    problems += [p for p in replay.problems if p not in problems]
    problems += [p for track in tracks for p in track.problems if p not in problems]
    problems += trail_problems
    return ScenePlan(source=path, replay=replay, robot_sources=robot_sources, resources=resources, framing=framing,
                     displays=tracks, camera=camera, look=look,
                     ground_z=ground_under_maps(ground_height(ground_z, framing, bool(robot_sources)), tracks),
                     problems=problems, timings_s=clock.timings_s, picture=picture, notes=notes,
                     display_options=display_options,
                     display_topics=None if display_topics is None else tuple(display_topics))


def display_reading(options: DisplayOptions, topics: Collection[str] | None) -> DisplayReading | None:
    """What the read keeps of the display topics for these options (None when no topic is shown); topics whose
    options say ``visible=False`` are not read."""
    if (topics is not None and not topics) or not options.visible:
        return None

    def limits(o: DisplayOptions) -> DisplayLimits:
        return DisplayLimits(o.time_stride_s, o.max_points_per_message, o.max_points_per_topic, o.max_versions,
                             voxels=o.voxel_size_m > 0)

    hidden = frozenset(t for t in options.topic_overrides if not options.for_topic(t).visible)
    return DisplayReading(topics=None if topics is None else frozenset(topics), hidden=hidden,
                          types=frozenset(DISPLAY_PLANNERS),
                          limits=limits(options),
                          topic_limits={t: limits(options.for_topic(t)) for t in options.topic_overrides})


def check_display_topics(session: Session, topics: Collection[str] | None) -> None:
    """Raise ReplayError when ``topics`` names a topic that is not a displayed topic of ``session``."""
    shown = {name for name, info in session.topics.items() if info.type in DISPLAY_PLANNERS}
    unknown = sorted(set(topics or ()) - shown)
    if unknown:
        raise ReplayError(f"--displays {','.join(unknown)}: not a display topic of {session.path.name}; its display "
                          f"topics: {', '.join(sorted(shown)) or '(none)'}")


def marker_resource_files(timeline: MarkerTimeline, assets: Mapping[str, bytes], package_paths: Mapping[str, Path],
                          cache_root: Path | None) -> dict[str, Path]:
    """The local file of every MESH_RESOURCE URI the markers of ``timeline`` use: a session attachment (written
    once into the cache), else :func:`~apollo_blender_core.planning.markers.model.mesh_resource_file`
    (``package://`` through ``package_paths`` then the ament index, a ``file://`` URI or a plain path). URIs none
    of these resolve are left out (the Blender layer reports them)."""
    uris = {uri for track in timeline.tracks if track.kind == "mesh"
            for uri in track.geometries.mesh_resources if uri}
    if not uris:
        return {}
    attached = uris & set(assets)
    folder = None
    if attached:
        key = assets_key("markers", assets)
        folder = (cache_root or default_cache_root()) / key / "_marker_files"
    files: dict[str, Path] = {}
    for uri in sorted(uris):
        relative = safe_relative_path(uri) if uri in attached else None
        if folder is not None and relative is not None:
            target = folder / relative
            if not target.exists():
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(assets[uri])
            files[uri] = target
        elif (path := mesh_resource_file(uri, package_paths)) is not None:
            files[uri] = path
    return files


def display_topics_summary(session: Session) -> dict[str, dict[str, object]]:
    """Per display topic of ``session`` (read with display topics, e.g. ``DisplayReading(first_only=True)``): its
    type, message count, CDR bytes, the display kind replay makes of it, the size of its first message shown, how
    many messages were checked with the display rule, how many of them are skipped and the first reason, and what
    the default colours of a cloud or scan show (``color``: rgb, intensity, height or range; "" for other kinds)."""
    return {name: {"type": m.msgtype, "count": m.received, "bytes": m.size_bytes,
                   "kind": DISPLAY_KINDS.get(m.msgtype, "not shown"), "first": describe(m),
                   "color": auto_color_name(m.messages[0]) if m.messages and POINTS_PLANNERS.get(m.msgtype) else "",
                   "checked": m.checked, "skipped": m.skipped, "skip_reason": m.skip_reason}
            for name, m in session.displays.items()}
