"""Build a Blender scene from a :class:`apollo_blender_core.planning.replay.ReplayPlan`.

The scene gets: one collection ``replay`` holding a collection per robot (spawned through its URDD with
:class:`ChainBlender`, joints keyed as bulk F-curves, the base keyed per frame when TF moves it) and
``markers`` with one collection per marker identity (see :mod:`.replay_markers`); the frame range and fps of the
plan; and the source time of every frame as custom properties: ``scene["apollo_stamp_s"]`` (keyed, seconds from
the session start), ``scene["apollo_frame_time_s"]`` (an array, one value per frame) and
``scene["apollo_session_start_ns"]`` (a string: ns do not fit Blender's 32-bit integer properties).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender.animation import keyframe_channel
from apollo_blender_core.blender.replay_markers import ResourceResolver, build_marker_objects
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.replay import ReplayPlan

STAMP_PROPERTY = "apollo_stamp_s"
FRAME_TIMES_PROPERTY = "apollo_frame_time_s"
START_PROPERTY = "apollo_session_start_ns"


@dataclass
class ReplayScene:
    """What :func:`build_replay_scene` made."""

    scene: Any
    collection: Any
    robots: list[Any] = field(default_factory=list)  # ChainBlender per robot (None where it could not spawn)
    robot_collections: list[Any] = field(default_factory=list)
    marker_collections: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def num_objects(self) -> int:
        return sum(1 for _ in self.collection.all_objects)


def set_scene_timing(scene: Any, plan: ReplayPlan) -> None:
    """Frame range, fps (fractional fps through ``fps_base``) and the per-frame source stamps."""
    scene.frame_start = int(plan.frame_numbers[0])
    scene.frame_end = int(plan.frame_numbers[-1])
    fps = float(plan.options.fps)
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps
    start_ns = int(plan.stamps_ns[0])
    scene[START_PROPERTY] = str(start_ns)
    seconds = (plan.stamps_ns - start_ns).astype(np.float64) / 1e9
    scene[FRAME_TIMES_PROPERTY] = seconds.tolist()
    scene[STAMP_PROPERTY] = float(seconds[0])
    keyframe_channel(scene, f'["{STAMP_PROPERTY}"]', 0, plan.frame_numbers.astype(np.float64), seconds)
    scene.frame_set(scene.frame_start)


def frame_stamp_ns(scene: Any, frame: int) -> int:
    """The source log time (ns) a replayed frame shows."""
    times = scene[FRAME_TIMES_PROPERTY]
    index = int(frame) - int(scene.frame_start)
    if not 0 <= index < len(times):
        raise IndexError(f"frame {frame} is outside the replayed range {scene.frame_start}..{scene.frame_end}")
    return int(scene[START_PROPERTY]) + round(float(times[index]) * 1e9)


def build_replay_scene(
    plan: ReplayPlan,
    *,
    chains: list[Any] | None = None,
    scene: Any | None = None,
    resolve_resource: ResourceResolver | None = None,
    collection_name: str = "replay",
    progress: Any = None,
) -> ReplayScene:
    """Turn a plan into objects and keys in ``scene`` (default: the current scene).

    Args:
        plan: from :func:`apollo_blender_core.planning.replay.plan_replay`.
        chains: one URDD ``Chain`` per ``plan.robots`` entry (``ResourcesSubDirectory.to_chain_numpy()``); where
            None, the robot is spawned from its model (meshes loaded from the URDF's files).
        resolve_resource: MESH_RESOURCE URI -> file.
        progress: optional callable ``progress(stage: str)`` called between stages.
    """
    scene = scene or bpy.context.scene
    root = bpy.data.collections.new(collection_name)
    scene.collection.children.link(root)
    built = ReplayScene(scene=scene, collection=root)
    set_scene_timing(scene, plan)
    chains = chains or []
    for index, motion in enumerate(plan.robots):
        chain = chains[index] if index < len(chains) else None
        if progress:
            progress(f"robot {motion.robot.name}")
        robot_collection = bpy.data.collections.new(f"robot/{motion.robot.name}")
        root.children.link(robot_collection)
        built.robot_collections.append(robot_collection)
        built.robots.append(spawn_robot_motion(motion, chain, plan.frame_numbers, robot_collection))
    if progress:
        progress("markers")
    markers = bpy.data.collections.new("markers")
    root.children.link(markers)
    built.marker_collections = build_marker_objects(plan.markers, plan.frame_numbers, markers,
                                                    resolve_resource=resolve_resource, problems=built.problems)
    scene.frame_set(scene.frame_start)
    return built


def spawn_robot_motion(motion: Any, chain: Any | None, frame_numbers: Any, collection: Any) -> Any:
    """Spawn one robot (from its URDD chain, else its model) and key its joints and, when TF drove it, its base."""
    from apollo_blender_core.blender.robot import ChainBlender

    blender_robot = ChainBlender.spawn(chain if chain is not None else motion.robot, collection=collection)
    frames = np.asarray(frame_numbers, dtype=np.float64)
    if motion.robot.num_dofs:
        blender_robot.keyframe_trajectory(frames, motion.q)
    if motion.base_from_tf:
        blender_robot.keyframe_base_poses(frames, motion.T_fixed_root)
    return blender_robot


# ----------------------------------------------------------------------------------------------------------------
# the whole replay: session file -> scene (used by the CLI and the add-on)


@dataclass
class ReplayResult:
    """A replayed scene with what went into it; ``save`` and ``render`` it, print its ``summary``."""

    source: Path
    plan: ReplayPlan
    built: ReplayScene
    robot_sources: list[Any]
    problems: list[str]
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def scene(self) -> Any:
        return self.built.scene

    @property
    def frame_start(self) -> int:
        return int(self.plan.frame_numbers[0])

    @property
    def frame_end(self) -> int:
        return int(self.plan.frame_numbers[-1])

    def save(self, path: Path) -> Path:
        from apollo_blender_core.blender.scene import save_blend

        return save_blend(path)

    def render(self, path: Path, *, frames: tuple[int, int] | None = None, engine: str = "workbench",
               samples: int | None = None, resolution: tuple[int, int] = (1280, 720)) -> list[Path]:
        """Render to ``.png`` (one frame, default the last; a range gives ``<stem>_####.png``) or ``.mp4``."""
        from apollo_blender_core.blender.render import render_animation, render_still

        if path.suffix.lower() == ".mp4":
            start, end = frames or (self.frame_start, self.frame_end)
            return render_animation(path, frame_start=start, frame_end=end, engine=engine, resolution=resolution,
                                    samples=samples, scene=self.scene)
        if frames is None or frames[0] == frames[1]:
            frame = self.frame_end if frames is None else frames[0]
            return [render_still(path, frame=frame, engine=engine, resolution=resolution, samples=samples,
                                 scene=self.scene)]
        prefix = path.with_name(path.stem + "_")
        return render_animation(prefix, frame_start=frames[0], frame_end=frames[1], video=False, engine=engine,
                                resolution=resolution, samples=samples, scene=self.scene)

    def summary(self) -> str:
        plan = self.plan
        duration = (int(plan.stamps_ns[-1]) - int(plan.stamps_ns[0])) / 1e9
        lines = [f"replayed {self.source.name}: {plan.num_frames} frames {self.frame_start}..{self.frame_end} at "
                 f"{plan.options.fps:g} fps, {duration:.2f} s of source time (speed {plan.options.speed:g}), "
                 f"fixed frame {plan.fixed_frame!r}"]
        for motion, source in zip(plan.robots, self.robot_sources, strict=False):
            urdd = f", URDD {source.urdd_path}" if source.urdd_path else ", meshes from the URDF"
            base = "base from TF" if motion.base_from_tf else "fixed base"
            lines.append(f"  robot {motion.robot.name!r} ({source.origin}{urdd}): {motion.robot.num_dofs} dofs, "
                         f"{len(motion.matched_names)} joints driven, {base}")
        if not plan.robots:
            lines.append("  no robot")
        identities = len(plan.markers.identities())
        lines.append(f"  markers: {plan.markers.num_events} messages -> {identities} identities, "
                     f"{len(plan.markers.tracks)} tracks; {self.built.num_objects} objects in the scene")
        if self.timings_s:
            lines.append("  time: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.timings_s.items()))
        for problem in self.problems:
            lines.append(f"  warning: {problem}")
        return "\n".join(lines)


def _session_resolver(session: Any, package_paths: dict[str, Path], cache_root: Path | None) -> ResourceResolver:
    """MESH_RESOURCE URIs: session attachments first, then --package-path, then file paths."""
    from apollo_blender_core.planning.replay_robots import _safe_relative, content_key, default_cache_root

    assets = getattr(session, "assets", {}) or {}
    folder = (cache_root or default_cache_root()) / content_key("markers", assets, hulls=False,
                                                                decomposition=False) / "_marker_files"

    def resolve(uri: str) -> Path | None:
        if uri in assets:
            relative = _safe_relative(uri)
            if relative is not None:
                target = folder / relative
                if not target.exists():
                    target.parent.mkdir(parents=True, exist_ok=True)
                    target.write_bytes(assets[uri])
                return target
        if uri.startswith("package://"):
            package, _, rest = uri[len("package://"):].partition("/")
            if package in package_paths:
                return package_paths[package] / rest
            return None
        if uri.startswith("file://"):
            return Path(uri[len("file://"):])
        return Path(uri) if "://" not in uri else None

    return resolve


def replay_to_scene(
    source: str | Path,
    options: Any = None,
    *,
    urdf: str | Path | None = None,
    urdd: str | Path | None = None,
    package_paths: dict[str, Path] | None = None,
    hulls: bool = False,
    decomposition: bool = False,
    cache_dir: str | Path | None = None,
    camera: str = "auto",
    look: str = "studio",
    new_file: bool = True,
    stage: Any = None,
    progress: bool = False,
) -> ReplayResult:
    """Read ``source``, plan the replay, build the scene (in a fresh empty file unless ``new_file=False``).

    Args:
        source: a session, ROS 1 bag, ROS 2 bag folder or bare MCAP.
        options: :class:`~apollo_blender_core.planning.replay.ReplayOptions`.
        urdf, urdd, package_paths, hulls, decomposition, cache_dir: the robot (see
            :func:`apollo_blender_core.planning.replay_robots.robots_for_replay`).
        camera: ``"auto"`` (frame robots and markers over the whole replay), ``"none"``, or a camera object name.
        look: ``"studio"`` (lights + ground plane), another lighting preset of blender/scene.py, or ``"none"``.
        stage: optional callable ``stage(name)`` called as each stage starts (progress reporting).
        progress: a progress bar over the messages while reading.
    """
    import time

    from apollo_blender_core.planning.marker_stream import read_session_for_replay
    from apollo_blender_core.planning.replay import ReplayOptions, plan_replay
    from apollo_blender_core.planning.replay_robots import robots_for_replay

    timings: dict[str, float] = {}
    current: dict[str, Any] = {"name": "", "t": time.perf_counter()}

    def begin(name: str) -> None:
        now = time.perf_counter()
        if current["name"]:
            timings[current["name"]] = now - current["t"]
        current["name"], current["t"] = name, now
        if stage is not None and name:
            stage(name)

    options = options or ReplayOptions()
    source = Path(source)
    package_paths = dict(package_paths or {})
    cache_root = Path(cache_dir).expanduser() if cache_dir else None
    begin("read")
    # markers go straight into the planner while reading: the session never holds every marker message
    session, marker_stream = read_session_for_replay(source, progress=progress,
                                                     max_points=options.max_marker_points)
    has_markers = marker_stream.num_events > 0
    begin("robot")
    problems: list[str] = []
    robot_sources = robots_for_replay(session, urdf=urdf, urdd=urdd, package_paths=package_paths, hulls=hulls,
                                      decomposition=decomposition, cache_root=cache_root, problems=problems)
    if not robot_sources and not has_markers:
        raise ReplayError(f"{source} has nothing to replay: no usable robot and no markers"
                          + (f" ({'; '.join(problems)})" if problems else ""))
    begin("plan")
    plan = plan_replay(session, [s.robot for s in robot_sources], options, markers=marker_stream)
    begin("scene")
    if new_file:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    built = build_replay_scene(plan, chains=[s.chain for s in robot_sources],
                               resolve_resource=_session_resolver(session, package_paths, cache_root))
    begin("camera")
    _camera_and_look(built, plan, camera, look)
    begin("")
    all_problems = problems + [p for p in plan.problems if p not in problems] + built.problems
    return ReplayResult(source, plan, built, robot_sources, all_problems, timings)


STUDIO_WORLD_RGB = (0.55, 0.58, 0.62)  # linear: a light blue-grey backdrop (sRGB ~0.77) behind the grey ground


def _camera_and_look(built: ReplayScene, plan: ReplayPlan, camera: str, look: str) -> None:
    from apollo_blender_core.blender import scene as scene_helpers

    scene = built.scene
    subject = [o for o in built.collection.all_objects if o.type in ("MESH", "FONT", "CURVE")]
    if camera == "auto":
        if subject:
            scene_helpers.frame_camera(subject, frame_range=(int(plan.frame_numbers[0]), int(plan.frame_numbers[-1])),
                                       scene=scene)
        else:
            cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
            scene.collection.objects.link(cam)
            cam.location = (3.0, -3.0, 2.0)
            cam.rotation_euler = (1.1, 0.0, 0.785)
            scene.camera = cam
    elif camera != "none":
        cam = bpy.data.objects.get(camera)
        if cam is None or cam.type != "CAMERA":
            raise ReplayError(f"--camera {camera!r}: no camera object of that name; use 'auto'")
        scene.camera = cam
    if look != "none" and subject:
        scene_helpers.add_lighting("studio" if look == "studio" else look, subject, scene=scene)
        if look == "studio":
            scene_helpers.add_ground_plane(subject, z=None, scene=scene)
            scene_helpers.set_world_color(STUDIO_WORLD_RGB, scene=scene)
