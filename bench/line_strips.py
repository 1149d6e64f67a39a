"""A MarkerArray of LINE_STRIPs serialised by rosbags (Humble layout), for the benchmarks that read markers."""

from __future__ import annotations

from typing import Any

import numpy as np


def line_strip_array_cdr(store: Any, points: np.ndarray, *, frame_id: str, ns: str, color: tuple[float, ...],
                         stamp_ns: int = 0) -> bytes:
    """CDR of a MarkerArray with one LINE_STRIP (id 0, 1, ...) per row of ``points (n_markers, n_points, 3)``."""
    T = store.types

    def header(frame: str, ns_: int) -> Any:
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns_ // 10**9, nanosec=ns_ % 10**9),
                                        frame_id=frame)

    no_bytes = np.zeros(0, np.uint8)
    markers = [
        T["visualization_msgs/msg/Marker"](
            header=header(frame_id, stamp_ns), ns=ns, id=i, type=4, action=0,
            pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                           w=1.0)),
            scale=T["geometry_msgs/msg/Vector3"](x=0.01, y=0.0, z=0.0),
            color=T["std_msgs/msg/ColorRGBA"](r=color[0], g=color[1], b=color[2], a=color[3]),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
            points=[T["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in strip],
            colors=[], texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](header=header("", 0), format="", data=no_bytes),
            uv_coordinates=[], text="", mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=no_bytes),
            mesh_use_embedded_materials=False)
        for i, strip in enumerate(np.asarray(points, np.float64))
    ]
    return bytes(store.serialize_cdr(T["visualization_msgs/msg/MarkerArray"](markers=markers),
                                     "visualization_msgs/msg/MarkerArray"))
