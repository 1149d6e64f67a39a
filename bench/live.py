"""Live view delay and CPU: ``.venv/bin/python bench/live.py [--duration 5] [--markers 100 50]``.

A publisher process sends 1 kHz JointState and 30 Hz MarkerArrays (100 LINE_STRIPs x 50 points by default), each
stamped with its publish time; this process mirrors them at 60 steps per second into a Blender scene (bpy as a
module). The delay is measured at the mirror, from the header stamp of the newest joint state (or the newest
marker message) to the moment its objects' matrices are set and evaluated (``LiveView.apply`` then Blender's
``view_layer.update``, which a redraw would do). The baseline, in the same process and against the same load,
steps the engine without a view. Prints p50/p99 delays and CPU shares of one core (this process's utime + stime
over the window, DDS threads included): the mirror's (engine, and engine + ``LiveView.apply``) apart from Blender's
own evaluation of the scene (``view_layer.update``, timed per step and subtracted). ``--showcase-rate`` adds
every marker type, a point cloud and a laser scan at that rate. Aim: p99 < 50 ms, the mirror under 30 % of one
core. Everything stays on loopback (isolate_ros_network).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from apollo_blender_ros.isolation import isolate_ros_network

PY = sys.executable
STEP_HZ = 60.0


def cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def mirror(engine: Any, view: Any, seconds: float) -> dict[str, Any]:
    """Step (and apply, then evaluate the scene) at STEP_HZ for ``seconds``; delays in ms, CPU shares of one core
    (all of it, and Blender's ``view_layer.update`` alone) and that update's wall time per step."""
    import bpy

    joint_ms: list[float] = []
    marker_ms: list[float] = []
    update_ms: list[float] = []
    update_cpu = 0.0
    last_joint = last_marker = steps = 0
    cpu0, wall0 = cpu_seconds(), time.monotonic()
    next_step = wall0
    while time.monotonic() - wall0 < seconds:
        frame = engine.step()
        steps += 1
        if view is not None:
            view.apply(frame, evaluate=False)
            cpu_before, before = cpu_seconds(), time.perf_counter()
            bpy.context.view_layer.update()
            update_ms.append((time.perf_counter() - before) * 1e3)
            update_cpu += cpu_seconds() - cpu_before
        done_ns = time.time_ns()
        if frame.joint_stamp_ns != last_joint:
            joint_ms.append((done_ns - frame.joint_stamp_ns) / 1e6)
            last_joint = frame.joint_stamp_ns
        if frame.marker_stamp_ns != last_marker:
            marker_ms.append((done_ns - frame.marker_stamp_ns) / 1e6)
            last_marker = frame.marker_stamp_ns
        next_step += 1.0 / STEP_HZ
        time.sleep(max(0.0, next_step - time.monotonic()))
    wall = time.monotonic() - wall0
    return {"cpu_percent": 100.0 * (cpu_seconds() - cpu0) / wall, "update_percent": 100.0 * update_cpu / wall,
            "update_ms": update_ms, "joint_ms": joint_ms, "marker_ms": marker_ms, "steps_per_s": steps / wall}


def percentiles(values: list[float]) -> str:
    if not values:
        return "no samples"
    p50, p99 = np.percentile(values, [50, 99])
    return f"p50 {p50:6.1f} ms  p99 {p99:6.1f} ms  ({len(values)} samples)"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=5.0, help="seconds measured per run (default: 5)")
    parser.add_argument("--markers", type=int, nargs=2, default=(100, 50), metavar=("MARKERS", "POINTS"))
    parser.add_argument("--showcase-rate", type=float, default=0.0, metavar="HZ",
                        help="also every marker type, a point cloud and a scan at HZ (default: off)")
    args = parser.parse_args()
    isolate_ros_network(keep_domain=False)
    import bpy

    from apollo_blender_core.blender.live import LiveView
    from apollo_blender_ros.live.engine import LiveEngine, LiveSettings
    from apollo_blender_ros.testing.live_traffic import write_robot

    work = Path(tempfile.mkdtemp(prefix="apollo_live_bench_"))
    urdf, package, package_dir = write_robot(work)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    engine = LiveEngine(LiveSettings(package_paths={package: package_dir}, cache_root=work / "urdd"),
                        log=lambda line: None)
    engine.connect()
    go, log = work / "go", work / "traffic.log"
    total = 2 * args.duration + 2.0
    with log.open("wb") as out:
        traffic = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.live_traffic", "--description", str(urdf),
                                    "--duration", str(total), "--joint-rate", "1000", "--marker-array-rate", "30",
                                    "--marker-array-size", *map(str, args.markers), "--go-file", str(go),
                                    "--showcase-rate", str(args.showcase_rate), "--showcase-variants", "1000000",
                                    "--showcase-frame", "base_link"],
                                   stdout=out, stderr=subprocess.STDOUT)
        view = LiveView()
        try:
            deadline = time.monotonic() + 120.0
            publishers = 3 + (3 if args.showcase_rate > 0 else 0)
            while engine.step().robot is None or len([t for t in engine.topics() if t.publishers]) < publishers:
                if time.monotonic() > deadline:
                    raise SystemExit(f"no robot or publishers after 120 s:\n{log.read_text()[-2000:]}")
                time.sleep(0.05)
            view.apply(engine.step())
            go.touch()
            mirror(engine, view, 1.0)  # warm-up: the first marker meshes are built here
            baseline = mirror(engine, None, args.duration)
            live = mirror(engine, view, args.duration)
        finally:
            traffic.wait(total + 60)
            engine.close()
    sent = json.loads(log.read_text().splitlines()[-1]).get("sent", {})
    showcase = f" + {args.showcase_rate:g} Hz showcase" if args.showcase_rate > 0 else ""
    print(f"live view: 1 kHz JointState + 30 Hz MarkerArray ({args.markers[0]} x {args.markers[1]} points)"
          f"{showcase}, {STEP_HZ:g} steps/s, {args.duration:g} s per run; sent {sent}")
    for label, run in (("engine only (baseline)", baseline), ("engine + Blender view", live)):
        print(f"  {label:<24} CPU {run['cpu_percent']:5.1f} % of one core, {run['steps_per_s']:5.1f} steps/s")
        print(f"    joint state -> applied  {percentiles(run['joint_ms'])}")
        print(f"    markers     -> applied  {percentiles(run['marker_ms'])}")
    mirror_cpu = live["cpu_percent"] - live["update_percent"]
    print(f"  with the view: Blender's view_layer.update {live['update_percent']:5.1f} % of one core "
          f"({percentiles(live['update_ms'])} per step); the mirror (engine + LiveView.apply) {mirror_cpu:5.1f} %")
    print(f"  mirror with view / engine only CPU: {mirror_cpu / max(baseline['cpu_percent'], 1e-9):.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
