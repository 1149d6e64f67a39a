"""A moving TF tree and frame grids for the display planner and Blender display tests.

``base`` moves in ``world``: at ``t`` seconds it sits at ``(t, 0.5 t, 0.1)`` turned ``0.3 t`` rad about z, and
``sensor`` is fixed on ``base`` at ``(0.2, 0, 0.4)`` turned 90 degrees about x. Every other frame is unknown.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

S = 1_000_000_000  # ns per second
SENSOR_ON_BASE = np.array([[1.0, 0.0, 0.0, 0.2], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.4], [0.0, 0.0, 0.0, 1.0]])


def T_world_base(t_ns: int) -> np.ndarray:
    """(4, 4) the pose of ``base`` at ``t_ns``, written out term by term."""
    t = t_ns / S
    c, s = math.cos(0.3 * t), math.sin(0.3 * t)
    return np.array([[c, -s, 0.0, t], [s, c, 0.0, 0.5 * t], [0.0, 0.0, 1.0, 0.1], [0.0, 0.0, 0.0, 1.0]])


def T_world(frame: str, t_ns: int) -> np.ndarray:
    """(4, 4) ``T_world_frame`` at ``t_ns`` for ``world``, ``base`` or ``sensor``."""
    if frame == "world":
        return np.eye(4)
    return T_world_base(t_ns) if frame == "base" else T_world_base(t_ns) @ SENSOR_ON_BASE


def moving_lookup(target: str, source: str, stamps_ns: Any) -> np.ndarray | None:
    """The TF lookup the planners get: one matrix per stamp, None for an unknown frame (world only as target)."""
    if target != "world" or source not in ("base", "sensor"):
        return None
    return np.array([T_world(source, int(t)) for t in np.asarray(stamps_ns).reshape(-1)]).reshape(-1, 4, 4)


def frames(fps: int, seconds: float, start_ns: int = 0, first_number: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_ns, numbers) of a replay at ``fps`` frames per second of log time."""
    n = round(seconds * fps) + 1
    stamps = start_ns + (np.arange(n, dtype=np.int64) * S) // fps
    return stamps, first_number + np.arange(n, dtype=np.int64)


def transform_points(T: np.ndarray, points: Any) -> np.ndarray:
    """Each point of ``points`` (n, 3) moved by ``T``, one point at a time."""
    return np.array([(T @ np.append(p, 1.0))[:3] for p in np.asarray(points, dtype=np.float64)]).reshape(-1, 3)


def sorted_rows(points: Any) -> np.ndarray:
    """Rows sorted lexicographically on values rounded to 1e-6 (order-free comparison of point sets whose
    coordinates differ by float noise)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return p[np.lexsort(np.round(p, 6).T[::-1])]


def rviz_rainbow(v: float) -> tuple[float, float, float]:
    """RViz's rainbow as its intensity transformer applies it (value 1 - v through six hue segments)."""
    h = (1.0 - min(max(v, 0.0), 1.0)) * 5.0 + 1.0
    i = math.floor(h)
    f = h - i if i % 2 else 1.0 - (h - i)
    n = 1.0 - f
    return ((n, 0.0, 1.0), (n, 0.0, 1.0), (0.0, n, 1.0), (0.0, 1.0, n), (n, 1.0, 0.0), (1.0, n, 0.0),
            (1.0, n, 0.0))[i]
