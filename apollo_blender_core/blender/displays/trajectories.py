"""Planned trajectories in Blender: a ``trajectory`` track becomes, per kept plan, copies of the robot at its ghost
waypoints, coloured along the plan's gradient and shown on the plan's frame span (the paper's figure); with
``animate``, one more translucent copy plays each plan from its arrival and holds its last state until the next.

Copies are :class:`~apollo_blender_core.blender.robot_objects.ChainBlender` robots sharing their meshes; each is
posed once (the ghosts) or keyed (the animation), and its meshes' visibility is keyed to the frames it is shown on.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from apollo_blender_core.blender import animation
from apollo_blender_core.blender.robot_objects import ChainBlender
from apollo_blender_core.planning.displays.model import DisplayTrack
from apollo_blender_core.planning.displays.trajectories import PlannedMotion, TrajectoryGeometry

HOLD_GAP_FRAMES = 1e-3  # the last state is keyed this close before the next plan starts


def _show_on(robot: ChainBlender, spans: Sequence[tuple[int, int]]) -> None:
    for obj in robot.mesh_objects("plain"):
        animation.keyframe_visibility_spans(obj, spans)


def add_ghosts(name: str, robot_model: Any, motion: PlannedMotion, collection: Any,
               chain: Any | None = None) -> list[ChainBlender]:
    """The ghost copies of one plan (``chain``: the robot's URDD ``Chain`` for its meshes, else the model's)."""
    ghosts = []
    for k, (point, color) in enumerate(zip(motion.ghost_points, motion.ghost_colors, strict=True)):
        ghost = ChainBlender.spawn(chain if chain is not None else robot_model, name=f"{name}:{k}",
                                   collection=collection, base_pose=motion.T_world_base[point])
        ghost.set_state(motion.states[point])
        ghost.set_all_links_plain_mesh_color(color)
        _show_on(ghost, [(motion.start_frame, motion.end_frame)])
        ghosts.append(ghost)
    return ghosts


def add_animation(name: str, geometry: TrajectoryGeometry, collection: Any, chain: Any | None = None) -> ChainBlender:
    """One translucent copy playing every plan in turn (each cut where the next begins, its last state held)."""
    frames, states, bases = [], [], []
    for motion, following in zip(geometry.motions, [*geometry.motions[1:], None], strict=True):
        played = motion.animation_frames < (motion.end_frame if following is not None else np.inf)
        f, q, T = motion.animation_frames[played], motion.states[played], motion.T_world_base[played]
        if following is not None and f[-1] < following.start_frame - HOLD_GAP_FRAMES:
            f = np.append(f, following.start_frame - HOLD_GAP_FRAMES)
            q, T = np.concatenate([q, q[-1:]]), np.concatenate([T, T[-1:]])
        frames.append(f)
        states.append(q)
        bases.append(T)
    robot = ChainBlender.spawn(chain if chain is not None else geometry.robot, name=f"{name}:animation",
                               collection=collection)
    robot.keyframe_trajectory(np.concatenate(frames), np.concatenate(states))
    robot.keyframe_base_poses(np.concatenate(frames), np.concatenate(bases))
    robot.set_all_links_plain_mesh_alpha(geometry.animation_alpha)
    _show_on(robot, [(m.start_frame, m.end_frame) for m in geometry.motions])
    return robot


# No live updater: a live view applies each new plan anew. Its ghosts are whole robot copies (a collection and
# objects per link each) posed through ChainBlender handles the view does not keep, and plans arrive at a planning
# rate (seconds apart), not a sensor's, so rebuilding them costs little next to the display topics updated in place.
def apply_trajectories(track: DisplayTrack, collection: Any, chain: Any | None = None) -> list[Any]:
    """A ``trajectory`` track: the ghosts of every kept plan, and the animated copy when asked for. Returns the
    robots' root objects."""
    geometry = track.geometry
    if geometry is None or not geometry.motions:
        return []
    robots = [ghost for k, motion in enumerate(geometry.motions)
              for ghost in add_ghosts(f"{track.collection_name}:{k}", geometry.robot, motion, collection, chain)]
    if geometry.animate:
        robots.append(add_animation(track.collection_name, geometry, collection, chain))
    return [robot.root_object for robot in robots]
