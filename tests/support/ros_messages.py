"""Small builders shared by tests that craft ROS 2 messages and TF with rosbags (no rclpy needed)."""

from __future__ import annotations

from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

S = 1_000_000_000  # ns per second
STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


def cdr(msg: object, msgtype: str) -> bytes:
    """``msg`` serialised as CDR bytes, as a recorder stores it."""
    return bytes(STORE.serialize_cdr(msg, msgtype))


def header(ns: int, frame: str = "") -> Any:
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // S, nanosec=ns % S),
                                    frame_id=frame)


def point(x: float, y: float, z: float) -> Any:
    return T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z))


def sliding_base(target: str, source: str, stamps: np.ndarray) -> np.ndarray | None:
    """A TF lookup in which `base` moves along x at 1 m/s in `map`; every other frame pair is unknown."""
    if (target, source) != ("map", "base"):
        return None
    transforms = np.zeros((len(stamps), 4, 4))
    transforms[:] = np.eye(4)
    transforms[:, 0, 3] = np.asarray(stamps, dtype=np.float64) / S
    return transforms


def joint_state(ns: int, names: list[str], positions: list[float]) -> bytes:
    """CDR of a JointState with positions only."""
    msg = T["sensor_msgs/msg/JointState"](header=header(ns), name=list(names),
                                          position=np.asarray(positions, dtype=np.float64), velocity=np.zeros(0),
                                          effort=np.zeros(0))
    return cdr(msg, "sensor_msgs/msg/JointState")


def marker(ns: int, frame: str, *, marker_type: int = 1, marker_id: int = 0, points: Any = None,
           scale: float = 0.1) -> Any:
    """A Marker (ADD, forever) at z = 0.5 in ``frame``; ``points`` (n, 3) for the list types."""
    no_bytes = np.zeros(0, np.uint8)
    return T["visualization_msgs/msg/Marker"](
        header=header(ns, frame), ns="test", id=marker_id, type=marker_type, action=0,
        pose=T["geometry_msgs/msg/Pose"](position=point(0, 0, 0.5),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=T["geometry_msgs/msg/Vector3"](x=scale, y=scale, z=scale),
        color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.5, b=0.0, a=1.0),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
        points=[point(*p) for p in (points if points is not None else [])], colors=[], texture_resource="",
        texture=T["sensor_msgs/msg/CompressedImage"](header=header(0), format="", data=no_bytes),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=no_bytes), mesh_use_embedded_materials=False)


def marker_array(markers: list[Any]) -> bytes:
    """CDR of a MarkerArray."""
    return cdr(T["visualization_msgs/msg/MarkerArray"](markers=markers), "visualization_msgs/msg/MarkerArray")


def tf_message(ns: int, parent: str, child: str, xyz: tuple[float, float, float]) -> bytes:
    """CDR of a TFMessage with one translation-only transform."""
    transform = T["geometry_msgs/msg/TransformStamped"](
        header=header(ns, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)))
    return cdr(T["tf2_msgs/msg/TFMessage"](transforms=[transform]), "tf2_msgs/msg/TFMessage")
