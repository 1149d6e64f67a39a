"""Everything a replayed scene needs, prepared from a source in one call (pure: no bpy).

:func:`plan_scene` reads a session or bag (markers streamed into the planner while reading, see
:mod:`.marker_stream`), chooses the robots and builds their URDDs (:mod:`.replay_robots`, cached), plans the frames,
joints, bases and marker timeline (:func:`~apollo_blender_core.planning.replay.plan_replay`), finds the files of
the meshes that markers name, and samples what the automatic camera, lights and ground should fit
(:mod:`.framing`). The :class:`ScenePlan` it returns is applied to a Blender scene by
:func:`apollo_blender_core.blender.replay.apply_scene_plan`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.framing import Framing, plan_framing
from apollo_blender_core.planning.marker_stream import read_session_for_replay
from apollo_blender_core.planning.markers import MarkerTimeline
from apollo_blender_core.planning.replay import ReplayOptions, ReplayPlan, plan_replay
from apollo_blender_core.planning.replay_robots import (
    RobotSource,
    assets_key,
    default_cache_root,
    robots_for_replay,
    safe_relative_path,
)
from apollo_blender_core.planning.scene_geometry import LIGHTING_PRESETS
from apollo_blender_core.planning.stages import StageClock

LOOKS = ("none", *LIGHTING_PRESETS)


@dataclass
class ScenePlan:
    """A replay ready to be applied to a Blender scene.

    Attributes:
        source: the session or bag it was planned from.
        replay: frames, robot motions and marker timeline.
        robot_sources: one per ``replay.robots`` entry: the model, its URDD chain (None: meshes from the model),
            where it came from.
        resources: MESH_RESOURCE URI -> local file, for every marker mesh that could be found.
        framing: what the automatic camera, lights and ground fit (None when ``camera`` and ``look`` need none).
        camera: ``"auto"``, ``"none"`` or the name of a camera object of the scene.
        look: a lighting preset of :data:`~apollo_blender_core.planning.scene_geometry.LIGHTING_PRESETS`
            (``"studio"`` also adds a ground plane) or ``"none"``.
        problems: warnings from reading, the robots and planning, each once.
        timings_s: wall time per stage (read, robot, plan).
    """

    source: Path
    replay: ReplayPlan
    robot_sources: list[RobotSource]
    resources: dict[str, Path] = field(default_factory=dict)
    framing: Framing | None = None
    camera: str = "auto"
    look: str = "studio"
    problems: list[str] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def chains(self) -> list[Any | None]:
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
    stage: Callable[[str], object] | None = None,
    progress: bool = False,
) -> ScenePlan:
    """Read ``source`` and prepare everything its scene needs.

    Args:
        source: a session, ROS 1 bag, ROS 2 bag folder or bare MCAP.
        options: frames per second, window, speed, fixed frame (default :class:`ReplayOptions`).
        urdf, urdd, package_paths, hulls, decomposition, cache_dir: the robot (see
            :func:`~apollo_blender_core.planning.replay_robots.robots_for_replay`); ``cache_dir`` also holds the
            marker meshes attached to the session.
        camera: ``"auto"`` (frame robots and markers over the whole replay), ``"none"``, or a camera object name.
        look: ``"studio"`` (lights + ground plane), another lighting preset, or ``"none"``.
        stage: optional callable ``stage(name)`` called as each stage (read, robot, plan) starts.
        progress: a progress bar over the messages while reading.

    Raises:
        ReplayError: an unknown ``look``, or a source with neither a usable robot nor markers.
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
    session, marker_stream = read_session_for_replay(path, progress=progress, max_points=options.max_marker_points)
    clock.begin("robot")
    problems: list[str] = []
    robot_sources = robots_for_replay(session, urdf=urdf, urdd=urdd, package_paths=package_paths, hulls=hulls,
                                      decomposition=decomposition, cache_root=cache_root, problems=problems)
    if not robot_sources and marker_stream.num_events == 0:
        raise ReplayError(f"{path} has nothing to replay: no usable robot and no markers"
                          + (f" ({'; '.join(problems)})" if problems else ""))
    clock.begin("plan")
    replay = plan_replay(session, [s.robot for s in robot_sources], options, markers=marker_stream)
    resources = marker_resource_files(replay.markers, getattr(session, "assets", {}) or {}, package_paths, cache_root)
    framing = None
    if camera == "auto" or look != "none":
        framing = plan_framing(replay, [s.chain for s in robot_sources], resources)
    clock.end()
    return ScenePlan(source=path, replay=replay, robot_sources=robot_sources, resources=resources, framing=framing,
                     camera=camera, look=look, problems=problems + [p for p in replay.problems if p not in problems],
                     timings_s=clock.timings_s)


def marker_resource_files(timeline: MarkerTimeline, assets: Mapping[str, bytes], package_paths: Mapping[str, Path],
                          cache_root: Path | None) -> dict[str, Path]:
    """The local file of every MESH_RESOURCE URI the markers of ``timeline`` use: a session attachment (written
    once into the cache), else ``package://`` through ``package_paths``, else a ``file://`` URI or a plain path.
    URIs none of these resolve are left out (the Blender layer reports them)."""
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
        elif uri.startswith("package://"):
            package, _, rest = uri[len("package://"):].partition("/")
            if package in package_paths:
                files[uri] = Path(package_paths[package]) / rest
        elif uri.startswith("file://"):
            files[uri] = Path(uri[len("file://"):])
        elif "://" not in uri:
            files[uri] = Path(uri)
    return files
