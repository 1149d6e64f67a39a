"""World displays benchmark: a synthetic session (1 kHz 7-DoF joint states, a 10 Hz PointCloud2 of 30 000 points
and a 40 Hz LaserScan of 720 rays, sensors fixed on the robot by /tf_static) replayed at 30 fps with the default
display options, as ``apollo-blender replay session.mcap -o scene.blend`` does. Prints wall and CPU time per stage
(CPU time is the fair figure on a loaded machine), the points kept per display topic, peak RSS and the .blend size;
the baseline in the same process is the same replay with ``--displays none``.

    .venv/bin/python bench/displays.py            # 5 minutes of session time (the target: < 60 s, < 2 GB)
    .venv/bin/python bench/displays.py --quick    # 1 minute

Messages are CDR templates serialised once by rosbags, their stamps and data patched per message. The session is
written once into the temp folder (not part of the timings).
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

S = 1_000_000_000
T0 = 1_700_000_000 * S
JOINTS = [f"joint_{i + 1}" for i in range(7)]
ARM_URDF = "<robot name='arm7'><link name='base_link'><visual><geometry><box size='0.3 0.3 0.1'/></geometry>" \
    "</visual></link>" + "".join(
        f"<link name='link_{i + 1}'><visual><geometry><box size='0.05 0.05 0.2'/></geometry></visual></link>"
        f"<joint name='joint_{i + 1}' type='revolute'><parent link='{'base_link' if i == 0 else f'link_{i}'}'/>"
        f"<child link='link_{i + 1}'/><origin xyz='0 0 0.2'/><axis xyz='{'0 0 1' if i % 2 == 0 else '0 1 0'}'/>"
        "<limit lower='-3' upper='3' effort='1' velocity='1'/></joint>" for i in range(7)) + "</robot>"
CLOUD_POINTS, CLOUD_HZ = 30_000, 10
SCAN_RAYS, SCAN_HZ = 720, 40
JOINT_HZ = 1000


def write_session(path: Path, minutes: float) -> None:
    from rosbags.typesys import Stores, get_typestore

    from apollo_blender_core.session import SessionWriter

    store = get_typestore(Stores.ROS2_HUMBLE)
    T = store.types

    def header(frame: str) -> Any:
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=frame)

    def serialize(msg: Any, msgtype: str) -> bytes:
        return bytes(store.serialize_cdr(msg, msgtype))

    def stamped(template: bytes, ns: int) -> bytearray:
        """The template with its header stamp (bytes 4..12, after the CDR header) set to ``ns``."""
        out = bytearray(template)
        out[4:12] = np.array([ns // S, ns % S], "<u4").tobytes()
        return out

    rng = np.random.default_rng(0)
    fields = [T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
              for i, n in enumerate(("x", "y", "z", "intensity"))]
    clouds = []  # a few clouds of a rotating lidar around the robot, cycled
    for k in range(8):
        angle = rng.uniform(0, 2 * np.pi, CLOUD_POINTS) + k * 0.1
        reach = rng.uniform(1, 20, CLOUD_POINTS)
        xyzi = np.stack([reach * np.cos(angle), reach * np.sin(angle), rng.uniform(-1, 2, CLOUD_POINTS),
                         rng.uniform(0, 255, CLOUD_POINTS)], axis=1).astype("<f4")
        clouds.append(serialize(T["sensor_msgs/msg/PointCloud2"](
            header=header("lidar"), height=1, width=CLOUD_POINTS, fields=fields, is_bigendian=False, point_step=16,
            row_step=16 * CLOUD_POINTS, data=np.frombuffer(xyzi.tobytes(), np.uint8).copy(), is_dense=True),
            "sensor_msgs/msg/PointCloud2"))
    scans = [serialize(T["sensor_msgs/msg/LaserScan"](
        header=header("laser"), angle_min=-np.pi, angle_max=np.pi, angle_increment=2 * np.pi / SCAN_RAYS,
        time_increment=0.0, scan_time=1 / SCAN_HZ, range_min=0.1, range_max=30.0,
        ranges=rng.uniform(0.5, 10, SCAN_RAYS).astype(np.float32),
        intensities=rng.uniform(0, 1, SCAN_RAYS).astype(np.float32)), "sensor_msgs/msg/LaserScan") for _ in range(4)]
    static = [T["geometry_msgs/msg/TransformStamped"](
        header=header("base_link"), child_frame_id=child, transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=z),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
        for child, z in (("lidar", 1.0), ("laser", 0.3))]
    js_template = serialize(T["sensor_msgs/msg/JointState"](header=header(""), name=JOINTS,
                                                            position=np.full(7, 1e9), velocity=np.zeros(0),
                                                            effort=np.zeros(0)), "sensor_msgs/msg/JointState")
    js_at = js_template.find(np.float64(1e9).tobytes())
    duration_ns = int(minutes * 60 * S)
    with SessionWriter(path) as writer:
        rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
        writer.write(rd, serialize(T["std_msgs/msg/String"](data=ARM_URDF), "std_msgs/msg/String"), T0)
        tf_static = writer.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", qos={"durability": "transient_local"})
        writer.write(tf_static, serialize(T["tf2_msgs/msg/TFMessage"](transforms=static), "tf2_msgs/msg/TFMessage"),
                     T0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        points = writer.add_topic("/points", "sensor_msgs/msg/PointCloud2")
        scan = writer.add_topic("/scan", "sensor_msgs/msg/LaserScan")
        buffer = bytearray(js_template)
        phases = np.arange(7) * 0.3
        for k in range(duration_ns * JOINT_HZ // S + 1):
            t = T0 + k * S // JOINT_HZ
            buffer[js_at:js_at + 56] = np.sin(0.5 * k / JOINT_HZ + phases).tobytes()
            writer.write(js, bytes(buffer), t)
            if k % (JOINT_HZ // SCAN_HZ) == 0:
                writer.write(scan, bytes(stamped(scans[k % len(scans)], t)), t)
            if k % (JOINT_HZ // CLOUD_HZ) == 0:
                writer.write(points, bytes(stamped(clouds[k // (JOINT_HZ // CLOUD_HZ) % len(clouds)], t)), t)


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class CpuStages:
    """CPU seconds (``time.process_time``: fair on a loaded machine) per stage, from the ``stage`` callbacks of
    ``plan_scene`` and ``apply_scene_plan``; :meth:`begin` starts a stage, :meth:`end` ends the running one."""

    def __init__(self) -> None:
        self.cpu_s: dict[str, float] = {}
        self._name, self._started = "", 0.0

    def begin(self, name: str) -> None:
        self.end()
        self._name, self._started = name, time.process_time()

    def end(self) -> None:
        if self._name:
            self.cpu_s[self._name] = self.cpu_s.get(self._name, 0.0) + time.process_time() - self._started
        self._name = ""


def replay(session: Path, out: Path, displays: str) -> tuple[dict[str, float], dict[str, float], Any]:
    """Replay as the CLI does (plan, apply, save); returns the wall and CPU seconds per stage and the result."""
    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.cli.replay import display_choice
    from apollo_blender_core.planning.scene_plan import plan_scene

    args = argparse.Namespace(displays=displays, decay=0.0, color_by="auto", color_map="turbo", color_range=None,
                              point_size=0.01, voxel=0.0, max_points_per_message=20_000, time_stride=0.0)
    options, topics = display_choice(args)
    cpu = CpuStages()
    t, c = time.perf_counter(), time.process_time()
    plan = plan_scene(session, display_options=options, display_topics=topics, stage=cpu.begin)
    result = apply_scene_plan(plan, stage=cpu.begin)
    saved = time.perf_counter()
    cpu.begin("save")
    result.save(out)
    cpu.end()
    times = {**result.timings_s, "save": time.perf_counter() - saved}
    times["total"] = time.perf_counter() - t
    cpu.cpu_s["total"] = time.process_time() - c
    return times, cpu.cpu_s, result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="one minute of session time")
    parser.add_argument("--minutes", type=float, default=5.0, help="session length (default 5)")
    args = parser.parse_args()
    minutes = 1.0 if args.quick else args.minutes
    folder = Path(tempfile.gettempdir()) / "apollo_bench_displays"
    folder.mkdir(exist_ok=True)
    os.environ.setdefault("APOLLO_BLENDER_CACHE", str(folder / "cache"))
    session = folder / f"session_{minutes:g}min.mcap"
    if not session.exists():
        t = time.perf_counter()
        write_session(session, minutes)
        print(f"(wrote {session.name}: {session.stat().st_size / 1e6:.0f} MB in {time.perf_counter() - t:.1f} s; "
              "not part of the timings)")
    print(f"session: {minutes:g} min, {CLOUD_HZ} Hz cloud of {CLOUD_POINTS} points, {SCAN_HZ} Hz scan of "
          f"{SCAN_RAYS} rays, {JOINT_HZ} Hz joint states ({session.stat().st_size / 1e6:.0f} MB)")
    rows = []
    for label, displays in (("--displays none (baseline)", "none"), ("default displays", "all")):
        out = folder / f"scene_{displays}.blend"
        times, cpu_s, result = replay(session, out, displays)
        rows.append((label, times, peak_rss_mb()))
        print(f"{label}: {times['total']:.1f} s, CPU {cpu_s['total']:.1f} s  (wall / CPU: " + ", ".join(
            f"{k} {v:.2f} / {cpu_s.get(k, float('nan')):.2f} s" for k, v in times.items() if k != "total") + ")")
        print(f"  peak RSS so far {rows[-1][2]:.0f} MB, .blend {out.stat().st_size / 1e6:.0f} MB")
        for track in result.displays:
            c = track.counts
            print(f"  {track.topic}: {c.kept} of {c.messages} messages read kept, {c.points_kept} points "
                  f"({c.points_kept / max(c.points_in, 1):.0%} of {c.points_in})")
        for problem in result.problems:
            print(f"  warning: {problem}")
    base, shown = rows[0][1]["total"], rows[1][1]["total"]
    print(f"displays cost: {shown - base:.1f} s ({shown / base:.2f}x the replay without them)")
    target = 60.0 if minutes >= 5 else 60.0 * minutes / 5
    ok = shown < target and rows[1][2] < 2048
    print(f"target (< {target:.0f} s, < 2048 MB peak): {'met' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
