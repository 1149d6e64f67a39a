"""Live world displays, per update: ``.venv/bin/python bench/live_displays.py [--updates 60] [--map 200 150]
[--image 640 480]``.

For each kind of live display (a path, a polygon, a goal pose, a pose array, an odometry trail, a map, a point
cloud, a camera: its CameraInfo and Image) a ``LiveView`` gets one new message of each topic per step and shows
it (``LiveView.apply`` then Blender's ``view_layer.update``, as a redraw would). The baseline, in the same process
and on the same planned frames, shows each message the way a view that rebuilds does: the topic's objects are
removed and replay's applier makes new ones. The scene also holds ``--objects`` other objects (a robot's links,
markers), since rebuilding the scene's relations, which a new data-block causes, costs more the more it holds.
Prints the p50 milliseconds per update of both and their ratio. The messages are serialised and planned before
timing (only the Blender side is measured).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from typing import Any

import numpy as np

from apollo_blender_ros.isolation import isolate_ros_network

MSGTYPES = {"path": "nav_msgs/msg/Path", "polygon": "geometry_msgs/msg/PolygonStamped",
            "pose": "geometry_msgs/msg/PoseStamped", "poses": "geometry_msgs/msg/PoseArray",
            "odom": "nav_msgs/msg/Odometry", "map": "nav_msgs/msg/OccupancyGrid",
            "cloud": "sensor_msgs/msg/PointCloud2", "camera_info": "sensor_msgs/msg/CameraInfo",
            "image": "sensor_msgs/msg/Image"}
#: Bench kind -> the synthetic message kinds it publishes each step (one topic ``/<message kind>`` each).
KINDS = {**{kind: (kind,) for kind in ("path", "polygon", "pose", "poses", "odom", "map", "cloud")},
         "camera": ("camera_info", "image")}


def planned_frames(kind: str, updates: int, sizes: Any) -> list[Any]:
    """The live frames after each of ``updates`` steps of ``kind`` (all in the frame ``map``; ``sizes``: the
    messages' ``DisplaySizes``)."""
    from rclpy.serialization import serialize_message

    from apollo_blender_core.live.mirror import Mirror, RobotBuilder
    from apollo_blender_ros.testing.synthetic_displays import display_message

    mirror = Mirror(RobotBuilder(log=lambda line: None), fixed_frame="map")
    frames = []
    for i in range(updates):
        for sent in KINDS[kind]:
            message = display_message(sent, i, sizes)
            message.header.frame_id = "map"
            mirror.feed("displays", f"/{sent}", [bytes(serialize_message(message))], now_ns=i * 10**8,
                        msgtype=MSGTYPES[sent])
        frames.append(mirror.frame(i * 10**8))
    return frames


def fill_scene(objects: int) -> None:
    """``objects`` small mesh objects with a modifier each (a scene's robot links and markers)."""
    import bpy

    mesh = bpy.data.meshes.new("filler")
    mesh.from_pydata([(0, 0, 0), (0.01, 0, 0), (0, 0.01, 0)], [], [(0, 1, 2)])
    for k in range(objects):
        obj = bpy.data.objects.new(f"filler.{k}", mesh)
        obj.modifiers.new("weld", "WELD")
        bpy.context.scene.collection.objects.link(obj)


def per_update_ms(frames: list[Any], rebuild: bool, objects: int) -> list[float]:
    """Wall time of showing each frame in turn, in a fresh view (the first, which builds the objects, excluded);
    ``rebuild``: the topic's objects are removed and made anew each time."""
    import bpy

    from apollo_blender_core.blender.live import LiveView

    bpy.ops.wm.read_factory_settings(use_empty=True)
    fill_scene(objects)
    view = LiveView()
    view.apply(frames[0])
    times = []
    for frame in frames[1:]:
        if rebuild:
            frame = dataclasses.replace(frame, removed_displays=frame.changed_displays)
        before = time.perf_counter()
        view.apply(frame)
        times.append((time.perf_counter() - before) * 1e3)
    view.remove()
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--updates", type=int, default=60, help="messages shown per kind and run (default: 60)")
    parser.add_argument("--map", type=int, nargs=2, default=(200, 150), metavar=("WIDTH", "HEIGHT"),
                        help="cells of the map (default: 200 150)")
    parser.add_argument("--image", type=int, nargs=2, default=(640, 480), metavar=("WIDTH", "HEIGHT"),
                        help="pixels of the camera's images (default: 640 480)")
    parser.add_argument("--objects", type=int, default=300,
                        help="other objects in the scene, each with a modifier (default: 300)")
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=list(KINDS))
    args = parser.parse_args()
    isolate_ros_network(keep_domain=False)
    from apollo_blender_ros.testing.synthetic_displays import DisplaySizes

    sizes = DisplaySizes(map=tuple(args.map), image=tuple(args.image))
    print(f"live displays: {args.updates} updates per kind, map {args.map[0]} x {args.map[1]} cells, "
          f"images {args.image[0]} x {args.image[1]} pixels, {args.objects} other objects; p50 ms per update "
          "(LiveView.apply + view_layer.update)")
    for kind in args.kinds:
        frames = planned_frames(kind, args.updates, sizes)
        rebuilt = float(np.median(per_update_ms(frames, True, args.objects)))
        shown = float(np.median(per_update_ms(frames, False, args.objects)))
        print(f"  {kind:<8} rebuilt (baseline) {rebuilt:7.2f} ms   LiveView {shown:7.2f} ms   "
              f"{rebuilt / max(shown, 1e-9):5.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
