"""Apply a planned replay to a Blender scene: :func:`apply_scene_plan` takes a
:class:`~apollo_blender_core.planning.scene_plan.ScenePlan` (from ``plan_scene``, which reads the source) and
:func:`build_replay_scene` the :class:`~apollo_blender_core.planning.replay_plan.ReplayPlan` inside it. Nothing here
reads a session.

The scene gets: one collection ``replay`` holding a collection per robot (spawned through its URDD with
:class:`ChainBlender`, joints keyed as bulk F-curves, the base keyed per frame when TF moves it) and
``markers`` with one collection per marker identity (see :mod:`.markers`); a scene plan's world displays
add one collection ``displays/<topic>`` each there too (see :mod:`.displays`); the frame range and fps of the
plan; and the source time of every frame as custom properties: ``scene["apollo_stamp_s"]`` (keyed, seconds from
the session start), ``scene["apollo_frame_time_s"]`` (an array, one value per frame) and
``scene["apollo_session_start_ns"]`` (a string: ns do not fit Blender's 32-bit integer properties).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender.animation import keyframe_channel
from apollo_blender_core.blender.displays import apply_displays
from apollo_blender_core.blender.markers import ResourceResolver, build_marker_objects
from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.replay_plan import ReplayPlan
from apollo_blender_core.planning.scene_camera import FRAMING_CAMERAS
from apollo_blender_core.planning.stages import StageClock
from apollo_blender_core.planning.trails import TRAIL_KIND, trail_frame, trail_length_m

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
    display_collections: dict[str, Any] = field(default_factory=dict)  # topic -> its displays/<topic> collection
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
        plan: from :func:`apollo_blender_core.planning.replay_plan.plan_replay`.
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
    from apollo_blender_core.blender.robot_objects import ChainBlender

    blender_robot = ChainBlender.spawn(chain if chain is not None else motion.robot, collection=collection)
    frames = np.asarray(frame_numbers, dtype=np.float64)
    if motion.robot.num_dofs:
        blender_robot.keyframe_trajectory(frames, motion.q)
    if motion.base_from_tf:
        blender_robot.keyframe_base_poses(frames, motion.T_fixed_root)
    return blender_robot


# ----------------------------------------------------------------------------------------------------------------
# a planned scene: apply a ScenePlan (used by the CLI and the add-on)


@dataclass
class ReplayResult:
    """A replayed scene with what went into it; ``save`` and ``render`` it, print its ``summary``."""

    source: Path
    plan: ReplayPlan
    built: ReplayScene
    robot_sources: list[Any]
    problems: list[str]
    timings_s: dict[str, float] = field(default_factory=dict)
    displays: list[Any] = field(default_factory=list)  # the DisplayTrack of each display topic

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

    def configure_render(self, *, engine: str = "workbench", samples: int | None = None,
                         resolution: tuple[int, int] = (1280, 720), quality: str = "preview") -> None:
        """Set the scene's engine, resolution, samples and look as :meth:`render` with the same arguments does
        (without checking that this machine can render), so that a ``.blend`` saved now renders in Blender as the
        command renders it."""
        from apollo_blender_core.blender.render import configure_render

        configure_render(self.scene, engine=engine, resolution=resolution, samples=samples, quality=quality,
                         probe=False)

    def render(self, path: Path, *, frames: tuple[int, int] | None = None, engine: str = "workbench",
               samples: int | None = None, resolution: tuple[int, int] = (1280, 720), quality: str = "preview",
               progress: bool = False) -> list[Path]:
        """Render to ``.png`` (one frame, default the last; a range gives ``<stem>_####.png``) or ``.mp4``;
        ``quality`` and ``progress`` as in :func:`~apollo_blender_core.blender.render.render_animation`."""
        from apollo_blender_core.blender.render import render_animation, render_still

        how = {"engine": engine, "resolution": resolution, "samples": samples, "quality": quality,
               "progress": progress, "scene": self.scene}
        if path.suffix.lower() == ".mp4":
            start, end = frames or (self.frame_start, self.frame_end)
            return render_animation(path, frame_start=start, frame_end=end, **how)
        if frames is None or frames[0] == frames[1]:
            return [render_still(path, frame=self.frame_end if frames is None else frames[0], **how)]
        prefix = path.with_name(path.stem + "_")
        return render_animation(prefix, frame_start=frames[0], frame_end=frames[1], video=False, **how)

    def summary(self) -> str:
        plan = self.plan
        duration = (int(plan.stamps_ns[-1]) - int(plan.stamps_ns[0])) / 1e9
        lines = [f"replayed {self.source.name}: {plan.num_frames} frames {self.frame_start}..{self.frame_end} at "
                 f"{plan.options.fps:g} fps, {duration:.2f} s of source time (speed {plan.options.speed:g}), "
                 f"fixed frame {plan.fixed_frame!r}"
                 + (f" ({plan.fixed_frame_reason})" if plan.fixed_frame_reason not in ("", "given") else "")]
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
        for track in self.displays:
            c = track.counts
            if track.kind == TRAIL_KIND:
                lines.append(f"  trail {trail_frame(track)}: {trail_length_m(track):.1f} m, {c.points_kept} points")
                continue
            lines.append(f"  display {track.topic} ({track.kind}): {c.received} messages received, {c.kept} shown"
                         + (f", {c.skipped_invalid} skipped" if c.skipped_invalid else "")
                         + (f", {c.points_kept} points" if c.points_kept else ""))
        if self.timings_s:
            lines.append("  time: " + ", ".join(f"{k} {v:.2f} s" for k, v in self.timings_s.items()))
        for problem in self.problems:
            lines.append(f"  warning: {problem}")
        return "\n".join(lines)


def apply_scene_plan(plan: Any, *, new_file: bool = True, stage: Callable[[str], object] | None = None) -> ReplayResult:
    """Build the scene of a planned replay (in a fresh empty file unless ``new_file=False``).

    Args:
        plan: a :class:`~apollo_blender_core.planning.scene_plan.ScenePlan` (from ``plan_scene``): its replay
            plan, robot sources, marker mesh files, framing and camera/look settings are applied as they are.
        stage: optional callable ``stage(name)`` called as each stage (scene, display objects, camera) starts.

    Raises:
        ReplayError: ``plan.camera`` names no camera object of the scene.
    """
    clock = StageClock(stage)
    clock.begin("scene")
    if new_file:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    built = build_replay_scene(plan.replay, chains=plan.chains, resolve_resource=plan.resources.get)
    tracks = getattr(plan, "displays", [])
    if tracks:
        clock.begin("display objects")
        found: list[str] = []
        built.display_collections = apply_displays(tracks, built.collection, problems=found)
        built.problems.extend(p for p in found if p not in plan.problems)
        built.scene.frame_set(built.scene.frame_start)
    clock.begin("camera")
    frame_and_light(built.scene, plan.framing, camera=plan.camera, look=plan.look, ground_z=plan.ground_z,
                    picture=getattr(plan, "picture", None))
    clock.end()
    return ReplayResult(plan.source, plan.replay, built, plan.robot_sources, plan.problems + built.problems,
                        {**plan.timings_s, **clock.timings_s}, list(tracks))


def frame_and_light(scene: Any, framing: Any, *, camera: str = "auto", look: str = "studio",
                    ground_z: float | None = 0.0, picture: Any = None) -> None:
    """Camera, lights and ground of a replayed scene, fitted to a planned
    :class:`~apollo_blender_core.planning.framing.Framing`: the camera to ``framing.points`` (the whole replay), the
    lights and ground to ``framing.start_points`` (with a robot its first frame, or a still's; without one
    everything shown), from the framing's view angles. None or no points: a default camera, no look.

    ``camera``: a mode that fits a camera (``"auto"``, ``"all"``, ``"frame"``, ``"instant"``, ``"robot"``: the
    planned ``picture``, a :class:`~apollo_blender_core.planning.picture.PictureCamera`, when given, else a camera
    fitted here to the framing), ``"none"`` or the name of a camera object; ``look``: a lighting preset
    (``"studio"`` adds a ground plane and a backdrop colour) or ``"none"``;
    ``ground_z``: the studio ground's height in the fixed frame (default 0, where RViz draws its grid), None for no
    ground.
    """
    from apollo_blender_core.blender import scene as scene_helpers

    points = None if framing is None or len(framing.points) == 0 else framing.points
    if camera in FRAMING_CAMERAS:
        if picture is not None:
            scene_helpers.apply_picture_camera(picture, scene)
        elif points is not None:
            scene_helpers.frame_camera(points=points, scene=scene, azimuth_deg=framing.azimuth_deg,
                                       elevation_deg=framing.elevation_deg)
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
    if look != "none" and points is not None:
        scene_helpers.add_lighting(look, points=framing.start_points, scene=scene)
        if look == "studio":
            if ground_z is not None:
                scene_helpers.add_ground_plane(points=framing.start_points, z=ground_z, scene=scene)
            scene_helpers.set_world_color(scene_helpers.PAPER_BACKGROUND_RGB, scene_helpers.PAPER_AMBIENT, scene=scene)
