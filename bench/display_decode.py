"""Display message decoding speed: ours vs rosbags' deserialize_cdr followed by the same numpy work.

Run: ``.venv/bin/python bench/display_decode.py [--quick]``. CPU time (process_time), best of several runs, in
this process on the same bytes.

1. PointCloud2, 30k points in PCL's XYZRGB layout (x, y, z float32, 4 padding bytes, rgb float32, 12 padding
   bytes: point_step 32), 5 % NaN points: ``decode_point_cloud2`` vs ``deserialize_cdr`` + a structured-dtype view
   of ``msg.data``, the NaN filter and the colour unpacking.
2. Image, 640 x 480 rgb8: ``decode_image`` vs ``deserialize_cdr`` + reshaping ``msg.data``.
3. nav_msgs/Path of 2000 poses: ``decode_path`` vs ``deserialize_cdr`` + collecting the poses into arrays.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from apollo_blender_core.session.decode.camera import IMAGE_TYPE, decode_image
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, decode_point_cloud2
from apollo_blender_core.session.decode.poses import PATH_TYPE, decode_path
from apollo_blender_core.session.decode.typestores import default_store

STORE = default_store()
T = STORE.types


def best_cpu(fn: Callable[[], Any], repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        fn()
        best = min(best, time.process_time() - start)
    return best


def header() -> Any:
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="lidar")


def cloud_message(n: int) -> bytes:
    rng = np.random.default_rng(0)
    points = np.zeros(n, np.dtype({"names": ["x", "y", "z", "rgb"], "formats": ["<f4", "<f4", "<f4", "<u4"],
                                   "offsets": [0, 4, 8, 16], "itemsize": 32}))
    for axis in "xyz":
        points[axis] = rng.uniform(-30, 30, n)
    points["x"][rng.random(n) < 0.05] = np.nan
    points["rgb"] = rng.integers(0, 2**24, n) | 0xFF000000
    fields = [T["sensor_msgs/msg/PointField"](name=name, offset=offset, datatype=7, count=1)
              for name, offset in (("x", 0), ("y", 4), ("z", 8), ("rgb", 16))]
    msg = T["sensor_msgs/msg/PointCloud2"](header=header(), height=1, width=n, fields=fields, is_bigendian=False,
                                           point_step=32, row_step=32 * n,
                                           data=np.frombuffer(points.tobytes(), np.uint8), is_dense=False)
    return bytes(STORE.serialize_cdr(msg, POINT_CLOUD2_TYPE))


def rosbags_cloud(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """What a caller of rosbags does: deserialise, then view the data with the fields' dtype."""
    msg = STORE.deserialize_cdr(data, POINT_CLOUD2_TYPE)
    offsets = {f.name: f.offset for f in msg.fields}
    dtype = np.dtype({"names": ["x", "y", "z", "rgb"], "formats": ["<f4", "<f4", "<f4", "<u4"],
                      "offsets": [offsets["x"], offsets["y"], offsets["z"], offsets["rgb"]],
                      "itemsize": msg.point_step})
    cloud = np.asarray(msg.data).view(dtype)
    xyz = np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=-1).astype(np.float64)
    keep = np.isfinite(xyz).all(axis=1)
    packed = cloud["rgb"][keep]
    rgb = ((packed[:, None] >> np.array([16, 8, 0], np.uint32)) & 0xFF).astype(np.float32) / 255
    return xyz[keep], rgb


def image_message(width: int, height: int) -> bytes:
    pixels = np.random.default_rng(1).integers(0, 256, width * height * 3, dtype=np.uint8)
    msg = T["sensor_msgs/msg/Image"](header=header(), height=height, width=width, encoding="rgb8", is_bigendian=False,
                                     step=3 * width, data=pixels)
    return bytes(STORE.serialize_cdr(msg, IMAGE_TYPE))


def rosbags_image(data: bytes) -> np.ndarray:
    msg = STORE.deserialize_cdr(data, IMAGE_TYPE)
    return np.asarray(msg.data).reshape(msg.height, msg.step)[:, : msg.width * 3].reshape(msg.height, msg.width, 3)


def path_message(n: int) -> bytes:
    pose_stamped = T["geometry_msgs/msg/PoseStamped"]
    poses = [pose_stamped(header=header(), pose=T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))) for i in range(n)]
    return bytes(STORE.serialize_cdr(T["nav_msgs/msg/Path"](header=header(), poses=poses), PATH_TYPE))


def rosbags_path(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    msg = STORE.deserialize_cdr(data, PATH_TYPE)
    positions = np.array([(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in msg.poses])
    orientations = np.array([(p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                              p.pose.orientation.w) for p in msg.poses])
    return positions, orientations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    repeats = 5 if parser.parse_args().quick else 20
    cloud, image, path = cloud_message(30_000), image_message(640, 480), path_message(2000)
    ours_xyz = decode_point_cloud2(cloud)
    theirs_xyz, theirs_rgb = rosbags_cloud(cloud)
    assert np.array_equal(ours_xyz.points, theirs_xyz) and np.array_equal(ours_xyz.rgb, theirs_rgb)
    assert np.array_equal(decode_image(image).pixels, rosbags_image(image))
    assert np.array_equal(decode_path(path).positions, rosbags_path(path)[0])
    print(f"{'message':<34} {'ours ms':>9} {'rosbags+numpy ms':>17} {'ratio':>7}")
    for label, data, ours, theirs in (
        (f"PointCloud2 30k pts ({len(cloud) >> 10} KiB)", cloud, decode_point_cloud2, rosbags_cloud),
        (f"Image 640x480 rgb8 ({len(image) >> 10} KiB)", image, decode_image, rosbags_image),
        ("Path 2000 poses", path, decode_path, rosbags_path),
    ):
        ours_s = best_cpu(lambda d=data, f=ours: f(d), repeats)
        theirs_s = best_cpu(lambda d=data, f=theirs: f(d), repeats)
        print(f"{label:<34} {ours_s * 1e3:9.3f} {theirs_s * 1e3:17.3f} {theirs_s / max(ours_s, 1e-9):6.1f}x")


if __name__ == "__main__":
    main()
