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
