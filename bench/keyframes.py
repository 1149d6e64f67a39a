"""Keyframing speed: ChainBlender.keyframe_discrete_trajectory (bulk F-curves) against a per-frame keyframe_insert loop.

A 7-DoF arm (revolute chain, no meshes) is keyed over 100k frames in bulk, and over 1k frames the way the
original library does it (set the joints, ``keyframe_insert`` every joint, next frame), in the same process.
Both are normalised per key. Two more loop rows show ``keyframe_points.insert(options={'FAST'})`` per key and the
paper's ``set_state`` + ``keyframe_state`` per frame. The bulk call is timed on a numpy array and on the paper's
argument, a list of per-frame lists, each as a share of Blender's own floor for bulk keys
(``keyframe_points.add`` + ``foreach_set`` with ready arrays, none of our code) measured in turns with them:
the highest rate any keyframe-point writer can reach. Times are CPU seconds of this process (steady on a loaded
machine): the best of 2 (loop) runs and the median of ``--rounds`` (bulk) runs.
Run: ``.venv/bin/python bench/keyframes.py [--quick]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import bpy
import numpy as np

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.robot_objects import ChainBlender
from apollo_blender_core.urdd.robots import load_robot

N_DOFS = 7


def arm_urdf(n: int = N_DOFS) -> str:
    """A revolute chain of ``n`` joints with alternating axes (no geometry: the bench measures keys only)."""
    links = "".join(f'<link name="l{i}"/>' for i in range(n + 1))
    joints = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
        f'<origin xyz="0 0 0.2"/><axis xyz="{"0 0 1" if i % 2 == 0 else "0 1 0"}"/>'
        f'<limit lower="-3" upper="3" effort="1" velocity="1"/></joint>'
        for i in range(n)
    )
    return f'<robot name="arm7">{links}{joints}</robot>'


def states(n_frames: int) -> np.ndarray:
    t = np.linspace(0.0, 20.0, n_frames)[:, None]
    return np.sin(t * (1.0 + 0.1 * np.arange(N_DOFS))[None, :])


def bulk(robot: object, n_frames: int, *, as_list: bool = False) -> tuple[float, int]:
    """``keyframe_discrete_trajectory`` on a numpy array, or (``as_list``) on the paper's argument: a list of
    per-frame lists of floats, as a script prints or builds it."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = ChainBlender.spawn(robot)
    q = states(n_frames).tolist() if as_list else states(n_frames)
    start = time.process_time()
    arm.keyframe_discrete_trajectory(q, frame_stride=1, start_frame=1)
    return time.process_time() - start, n_frames * N_DOFS


def per_frame_loop(robot: object, n_frames: int) -> tuple[float, int]:
    """The original library's way: pose, then ``keyframe_insert`` on every joint object, frame by frame."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = ChainBlender.spawn(robot)
    motions = [arm.motion_object(f"j{i}") for i in range(N_DOFS)]
    q = states(n_frames)
    start = time.process_time()
    for frame in range(n_frames):
        for i, motion in enumerate(motions):
            motion.rotation_euler[2] = q[frame, i]
            motion.keyframe_insert("rotation_euler", index=2, frame=frame + 1)
    return time.process_time() - start, n_frames * N_DOFS


def fast_insert_loop(robot: object, n_frames: int) -> tuple[float, int]:
    """A middle ground: ``keyframe_points.insert(..., options={'FAST'})`` per key on the same F-curves."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = ChainBlender.spawn(robot)
    curves = []
    for i in range(N_DOFS):
        motion = arm.motion_object(f"j{i}")
        motion.keyframe_insert("rotation_euler", index=2, frame=0)  # creates the F-curve the usual way
        curves.append(compat.find_fcurve(motion, "rotation_euler", 2))
    q = states(n_frames)
    start = time.process_time()
    for frame in range(n_frames):
        for i, fcurve in enumerate(curves):
            key = fcurve.keyframe_points.insert(frame + 1, q[frame, i], options={"FAST"})
            key.interpolation = "LINEAR"
    for fcurve in curves:
        fcurve.update()
    return time.process_time() - start, n_frames * N_DOFS


def paper_loop(robot: object, n_frames: int) -> tuple[float, int]:
    """The paper's frame-by-frame API: ``set_state(q)`` then ``keyframe_state(frame)`` for every frame."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = ChainBlender.spawn(robot)
    q = states(n_frames)
    start = time.process_time()
    for frame in range(n_frames):
        arm.set_state(q[frame])
        arm.keyframe_state(frame + 1)
    return time.process_time() - start, n_frames * N_DOFS


def api_floor(robot: object, n_frames: int, enum_dtype: type = np.uint8) -> tuple[float, int]:
    """Blender's own cost of the same keys, none of ours: on fresh F-curves, ``keyframe_points.add`` and two
    ``foreach_set`` calls (``co``, ``interpolation``) with the arrays ready. No bulk path through keyframe points
    can be faster; ``keyframe_discrete_trajectory`` also checks, unwraps and builds those arrays.

    Blender stores the interpolation in a byte, which ``foreach_set`` copies straight from a uint8 buffer; an int32
    buffer (``enum_dtype``) makes it convert key by key, the floor the earlier figures were measured against."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = ChainBlender.spawn(robot)
    curves = [compat.fcurve_for(arm.motion_object(f"j{i}"), "rotation_euler", 2, None) for i in range(N_DOFS)]
    q = states(n_frames)
    co = [np.stack([np.arange(1, n_frames + 1), q[:, i]], axis=1).astype(np.float32).reshape(-1)
          for i in range(N_DOFS)]
    linear = np.full(n_frames, int(bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value),
                     enum_dtype)
    start = time.process_time()
    for fcurve, values in zip(curves, co, strict=True):
        points = fcurve.keyframe_points
        points.add(n_frames)
        points.foreach_set("co", values)
        points.foreach_set("interpolation", linear)
    return time.process_time() - start, n_frames * N_DOFS


def check(robot: object, n_frames: int) -> float:
    """Largest link-pose error against robot.fk at a few keyed frames (the bulk result must be right too)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = ChainBlender.spawn(robot)
    q = states(n_frames)
    arm.keyframe_discrete_trajectory(q)
    error = 0.0
    for frame in (1, n_frames // 2, n_frames):
        bpy.context.scene.frame_set(frame)
        fk = robot.fk(q[frame - 1])  # type: ignore[attr-defined]
        error = max(error, max(float(np.abs(np.array(o.matrix_world) - fk[i]).max())
                               for i, o in enumerate(arm.link_objects)))
    return error


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10k bulk frames and 200 loop frames")
    parser.add_argument("--frames", type=int, default=None, help="bulk frames (default 100000)")
    parser.add_argument("--loop-frames", type=int, default=None,
                        help="frames of the per-frame loops (default 1000; their cost per key grows with length)")
    parser.add_argument("--rounds", type=int, default=5, help="turns of floor, array and list bulk runs (default 5)")
    args = parser.parse_args()
    bulk_frames = args.frames or (10_000 if args.quick else 100_000)
    loop_frames = args.loop_frames or (200 if args.quick else 1_000)
    robot = load_robot(arm_urdf())
    loop_s, loop_keys = min(per_frame_loop(robot, loop_frames) for _ in range(2))
    fast_s, fast_keys = fast_insert_loop(robot, loop_frames)
    paper_s, paper_keys = paper_loop(robot, loop_frames)
    # both floors and both bulk forms in turns, so a change in the machine's load reaches them alike
    bulk_runs: dict[str, list[float]] = {"floor": [], "floor int32": [], "array": [], "list": []}
    for _ in range(args.rounds):
        bulk_runs["floor"].append(api_floor(robot, bulk_frames)[0])
        bulk_runs["floor int32"].append(api_floor(robot, bulk_frames, np.int32)[0])
        bulk_runs["array"].append(bulk(robot, bulk_frames)[0])
        bulk_runs["list"].append(bulk(robot, bulk_frames, as_list=True)[0])
    floor_s, floor32_s, array_s, list_s = (statistics.median(bulk_runs[name])
                                           for name in ("floor", "floor int32", "array", "list"))
    bulk_keys = bulk_frames * N_DOFS
    error = check(robot, min(bulk_frames, 2_000))
    loop_rate = loop_keys / loop_s
    print(f"bpy {bpy.app.version_string}, {N_DOFS}-DoF arm; CPU seconds; bulk rows: median of {args.rounds} rounds")
    print(f"{'method':<46} {'frames':>8} {'keys':>9} {'time s':>9} {'keys/s':>12} {'of floor':>9} {'of int32':>9}")
    rows = [
        ("per-frame keyframe_insert loop (baseline)", loop_frames, loop_keys, loop_s),
        ("keyframe_points.insert FAST loop", loop_frames, fast_keys, fast_s),
        ("set_state + keyframe_state per frame", loop_frames, paper_keys, paper_s),
        ("keyframe_discrete_trajectory, numpy array", bulk_frames, bulk_keys, array_s),
        ("keyframe_discrete_trajectory, list of lists", bulk_frames, bulk_keys, list_s),
        ("Blender floor: add + foreach_set co, interp.", bulk_frames, bulk_keys, floor_s),
        ("  the same, interpolation from an int32 array", bulk_frames, bulk_keys, floor32_s),
    ]
    for label, frames, keys, seconds in rows:
        shares = (f"{floor_s / seconds:.0%}", f"{floor32_s / seconds:.0%}") if frames == bulk_frames else ("", "")
        print(f"{label:<46} {frames:>8} {keys:>9} {seconds:>9.3f} {keys / seconds:>12,.0f} {shares[0]:>9} "
              f"{shares[1]:>9}")
    print(f"ratio (per key): array {bulk_keys / array_s / loop_rate:,.0f}x, "
          f"list {bulk_keys / list_s / loop_rate:,.0f}x (aim >= 1000x; Blender's floor allows "
          f"{bulk_keys / floor_s / loop_rate:,.0f}x)   "
          f"max pose error vs fk: {error:.1e} m")

if __name__ == "__main__":
    main()
