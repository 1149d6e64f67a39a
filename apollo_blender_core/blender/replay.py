"""Build a Blender scene from a :class:`apollo_blender_core.replay.ReplayPlan`.

The scene gets: one collection ``replay`` holding a collection per robot (spawned through its URDD with
:class:`ChainBlender`, joints keyed as bulk F-curves, the base keyed per frame when TF moves it) and
``markers`` with one collection per marker identity (see :mod:`.replay_markers`); the frame range and fps of the
plan; and the source time of every frame as custom properties: ``scene["apollo_stamp_s"]`` (keyed, seconds from
the session start), ``scene["apollo_frame_time_s"]`` (an array, one value per frame) and
``scene["apollo_session_start_ns"]`` (a string: ns do not fit Blender's 32-bit integer properties).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender.animation import keyframe_channel
from apollo_blender_core.blender.replay_markers import ResourceResolver, build_marker_objects
from apollo_blender_core.replay import ReplayPlan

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
        plan: from :func:`apollo_blender_core.replay.plan_replay`.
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
