"""Replay benchmark: a long synthetic session (1 kHz 7-DoF joint states + 30 Hz MarkerArray of 100 line strips)
replayed at 30 fps. Prints wall time per stage (read, resample, markers, keyframe, framing, camera, save), peak RSS
and object count.

    .venv/bin/python bench/replay.py            # 10 minutes of session time (the target case)
    .venv/bin/python bench/replay.py --quick    # 1 minute
    .venv/bin/python bench/replay.py --minutes 3 --points 20

Messages are written as CDR patched into templates serialised once by rosbags (per-message serialisation of
MarkerArrays in Python would take longer than the replay). The session is cached in the temp folder.
Baselines in the same process: keying the same robot frames one ``keyframe_insert`` per frame and channel on a
slice of the frames, extrapolated (the naive way a Blender script would do it); and fitting the camera, lights and
ground to Blender's evaluated objects on the sampled frames (a frame change per sample) instead of to the planned
framing points.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from line_strips import line_strip_array_cdr

S = 1_000_000_000
T0 = 1_700_000_000 * S
JOINTS = [f"joint_{i + 1}" for i in range(7)]
ARM_URDF = "<robot name='arm7'><link name='base_link'/>" + "".join(
    f"<link name='link_{i + 1}'><visual><geometry><box size='0.05 0.05 0.2'/></geometry></visual></link>"
    f"<joint name='joint_{i + 1}' type='revolute'><parent link='{'base_link' if i == 0 else f'link_{i}'}'/>"
    f"<child link='link_{i + 1}'/><origin xyz='0 0 0.2'/><axis xyz='{'0 0 1' if i % 2 == 0 else '0 1 0'}'/>"
    "<limit lower='-3' upper='3' effort='1' velocity='1'/></joint>" for i in range(7)) + "</robot>"


def _sentinel_offsets(data: bytes, values: np.ndarray) -> np.ndarray:
    """Byte offsets of each float64 sentinel value in ``data``."""
    offsets = []
    for v in values.reshape(-1):
        at = data.find(np.float64(v).tobytes())
        if at < 0:
            raise RuntimeError("sentinel not found in the template")
        offsets.append(at)
    return np.asarray(offsets)


def write_session(path: Path, minutes: float, points: int, strips: int = 100) -> None:
    from rosbags.typesys import Stores, get_typestore

    from apollo_blender_core.session import SessionWriter

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types

    def header(frame: str = "") -> Any:
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=frame)

    # JointState template: 7 sentinel positions
    js_sentinels = 1e9 + np.arange(7) * 1.5
    js = T["sensor_msgs/msg/JointState"](header=header(), name=JOINTS, position=js_sentinels.copy(),
                                         velocity=np.zeros(0), effort=np.zeros(0))
    js_template = bytes(store.serialize_cdr(js, "sensor_msgs/msg/JointState"))
    js_offsets = _sentinel_offsets(js_template, js_sentinels)
    # MarkerArray template: `strips` LINE_STRIPs of `points` points with sentinel coordinates
    sentinels = 2e9 + np.arange(strips * points * 3, dtype=np.float64).reshape(strips, points, 3) * 0.25
    ma_template = line_strip_array_cdr(store, sentinels, frame_id="base_link", ns="strips", color=(0.1, 0.4, 0.9, 1.0))
    ma_offsets = _sentinel_offsets(ma_template, sentinels)

    duration_ns = int(minutes * 60 * S)
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, bytes(store.serialize_cdr(T["std_msgs/msg/String"](data=ARM_URDF), "std_msgs/msg/String")),
                     T0)
        js_id = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        ma_id = writer.add_topic("/markers", "visualization_msgs/msg/MarkerArray")
        buffer = bytearray(js_template)
        view = np.frombuffer(buffer, dtype=np.uint8)
        phases = np.arange(7) * 0.3
        for k in range(duration_ns // (S // 1000) + 1):
            t = k / 1000.0
            q = np.sin(0.5 * t + phases)
            for j in range(7):
                view[js_offsets[j]:js_offsets[j] + 8] = np.frombuffer(q[j].tobytes(), np.uint8)
            writer.write(js_id, bytes(buffer), T0 + k * (S // 1000))
        ma_buffer = bytearray(ma_template)
        ma_view = np.frombuffer(ma_buffer, dtype=np.uint8)
        u = np.linspace(0.0, 1.0, points)
        index = (ma_offsets[:, None] + np.arange(8)[None, :]).reshape(-1)
        for k in range(duration_ns * 30 // S + 1):
            t = k / 30.0
            xyz = np.empty((strips, points, 3))
            xyz[:, :, 0] = u[None, :]
            xyz[:, :, 1] = np.arange(strips)[:, None] * 0.02
            xyz[:, :, 2] = 0.1 * np.sin(2 * np.pi * (u[None, :] + 0.2 * t))
            ma_view[index] = np.frombuffer(xyz.reshape(-1).tobytes(), np.uint8)
            writer.write(ma_id, bytes(ma_buffer), T0 + k * S // 30)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="one minute of session time")
    parser.add_argument("--minutes", type=float, default=10.0, help="session length (default 10)")
    parser.add_argument("--points", type=int, default=10, help="points per line strip (default 10)")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--full-read", action="store_true",
                        help="the old path for comparison: read_session keeps every marker message, then plan them")
    args = parser.parse_args()
    minutes = 1.0 if args.quick else args.minutes
    folder = Path(tempfile.gettempdir()) / "apollo_bench_replay"
    folder.mkdir(exist_ok=True)
    os.environ.setdefault("APOLLO_BLENDER_CACHE", str(folder / "cache"))
    session_path = folder / f"session_{minutes:g}min_{args.points}pts.mcap"
    if not session_path.exists():
        t = time.perf_counter()
        write_session(session_path, minutes, args.points)
        print(f"(wrote {session_path.name}: {session_path.stat().st_size / 1e6:.0f} MB in "
              f"{time.perf_counter() - t:.1f} s; not part of the timings)")

    import bpy

    from apollo_blender_core.blender import scene as scene_helpers
    from apollo_blender_core.blender.replay_scene import build_replay_scene, frame_and_light
    from apollo_blender_core.planning.framing import FRAMING_SAMPLES, plan_framing
    from apollo_blender_core.planning.marker_stream import read_session_for_replay
    from apollo_blender_core.planning.replay_plan import ReplayOptions, plan_replay
    from apollo_blender_core.planning.replay_robots import robots_for_replay
    from apollo_blender_core.session import read_session

    stages: dict[str, tuple[float, float]] = {}  # name -> (wall s, CPU s)
    peaks: dict[str, float] = {}  # name -> peak RSS (MB) at the end of the stage

    class Stage:
        def __init__(self, name: str) -> None:
            self.name = name

        def __enter__(self) -> None:
            self.wall, self.cpu = time.perf_counter(), time.process_time()

        def __exit__(self, *exc: object) -> None:
            stages[self.name] = (time.perf_counter() - self.wall, time.process_time() - self.cpu)
            peaks[self.name] = peak_rss_mb()

    # streaming (what plan_scene does): "read" includes reducing each marker version to its geometry + pose
    # numbers as it ends; "markers" is the rest of the planning (frames, TF, per-frame arrays)
    stream = None
    with Stage("read"):
        if args.full_read:
            session = read_session(session_path)
        else:
            session, stream = read_session_for_replay(session_path)
    sources = robots_for_replay(session, use_urdd=False)
    options = ReplayOptions(fps=args.fps)
    session_markers, session.markers = session.markers, []
    with Stage("resample"):  # joint resampling + base only
        plan_replay(session, [s.robot for s in sources], options)
    session.markers = session_markers

    with Stage("markers"):
        plan = plan_replay(session, [s.robot for s in sources], options, markers=stream)
    wall, cpu = stages["markers"]
    stages["markers"] = (max(0.0, wall - stages["resample"][0]), max(0.0, cpu - stages["resample"][1]))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    with Stage("keyframe"):
        built = build_replay_scene(plan)
    with Stage("framing"):  # pure: the points the camera, lights and ground fit, on sampled frames
        framing = plan_framing(plan, [s.chain for s in sources])
    with Stage("camera"):
        frame_and_light(built.scene, framing)
    with Stage("save"):
        out = scene_helpers.save_blend(folder / "bench_replay.blend")
    total = sum(w for w, _ in stages.values())
    total_cpu = sum(c for _, c in stages.values())

    # baseline (same process): the robot's frames keyed with keyframe_insert per frame and joint (on a slice,
    # extrapolated) against the bulk F-curves apollo_blender writes (ChainBlender.keyframe_trajectory)
    robot = built.robots[0]
    n_frames = plan.num_frames
    slice_frames = min(n_frames, 300)
    motions = [robot.motion_object(name) for name in robot.robot.joint_names]
    t = time.perf_counter()
    for f in range(slice_frames):
        for obj in motions:
            obj.keyframe_insert("rotation_euler", index=2, frame=100000 + f)
    naive_robot = (time.perf_counter() - t) / slice_frames * n_frames
    t = time.perf_counter()
    robot.keyframe_trajectory(plan.frame_numbers.astype(float) + 200000, plan.robots[0].q)
    bulk_robot = time.perf_counter() - t

    # baseline (same process): the camera, lights and ground fitted to the evaluated Blender objects
    subject = [o for o in built.collection.all_objects if o.type in ("MESH", "FONT", "CURVE")]
    t = time.perf_counter()
    scene_helpers.frame_camera(subject, frame_range=(int(plan.frame_numbers[0]), plan.frame_end), scene=built.scene)
    scene_helpers.add_lighting("studio", subject, scene=built.scene)
    scene_helpers.add_ground_plane(subject, z=None, scene=built.scene)
    evaluated_camera = time.perf_counter() - t
    planned_camera = stages["framing"][0] + stages["camera"][0]

    keys = sum(len(fc.keyframe_points) for a in bpy.data.actions for fc in _fcurves(a))
    messages = plan.markers.num_events
    print(f"replay benchmark ({'read_session, every marker kept' if args.full_read else 'markers streamed'}): "
          f"{minutes:g} min session, 1 kHz x 7 joints, 30 Hz x 100 LINE_STRIPs x {args.points} "
          f"points, {args.fps:g} fps -> {n_frames} frames  (2-core shared box)")
    print(f"{'stage':<10} {'wall s':>8} {'CPU s':>8} {'peak RSS MB':>12}")
    for name, (wall, cpu) in stages.items():
        print(f"{name:<10} {wall:8.2f} {cpu:8.2f} {peaks[name]:12.0f}")
    print(f"{'total':<10} {total:8.2f} {total_cpu:8.2f}   (aim < 30 s; wall time counts the other users of the box)")
    print(f"peak RSS {peak_rss_mb():.0f} MB (aim < 2048); .blend {out.stat().st_size / 1e6:.0f} MB")
    print(f"objects {len(bpy.data.objects)} for {messages} marker messages ({len(plan.markers.tracks)} tracks); "
          f"keys {keys}")
    print(f"robot keying, {n_frames} frames x 7 joints: bulk F-curves {bulk_robot:.3f} s vs keyframe_insert per "
          f"frame {naive_robot:.1f} s (baseline, {slice_frames} frames measured, extrapolated): "
          f"x{naive_robot / max(1e-9, bulk_robot):.0f} faster")
    print(f"camera, lights and ground, {n_frames} frames ({FRAMING_SAMPLES} sampled): planned points (framing + "
          f"camera) {planned_camera:.3f} s vs Blender's evaluated objects {evaluated_camera:.2f} s (baseline): "
          f"x{evaluated_camera / max(1e-9, planned_camera):.0f} faster")
    return 0


def _fcurves(action: Any) -> list[Any]:
    if hasattr(action, "fcurves") and not hasattr(action, "layers"):
        return list(action.fcurves)
    out = []
    for layer in action.layers:
        for strip in layer.strips:
            for bag in strip.channelbags:
                out.extend(bag.fcurves)
    return out


if __name__ == "__main__":
    sys.exit(main())
