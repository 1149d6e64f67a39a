"""Camera and light placement maths for the Blender scene helpers (pure numpy).

A Blender camera looks down its local -z with +y up. :func:`frame_points` places a perspective (or
orthographic) camera on a given viewing direction so that a set of points fills the picture up to a margin,
exactly: for a fixed orientation the smallest distance and the lateral shift that fit every point are found in
closed form, not by iteration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import RenderError
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz

FloatArray = NDArray[np.float64]


def view_direction(azimuth_deg: float, elevation_deg: float) -> FloatArray:
    """Unit vector from the subject towards the camera: azimuth about +z from +x, elevation above the xy plane."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def look_rotation(direction_to_camera: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> FloatArray:
    """``(3, 3)`` camera rotation (columns: image right, image up, back) for a camera looking along ``-direction``.

    ``direction_to_camera`` points from the subject to the camera; ``up`` is the world direction that should appear
    up in the image (a direction parallel to it falls back to +y as up).
    """
    back = np.asarray(direction_to_camera, dtype=np.float64)
    norm = np.linalg.norm(back)
    if back.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
        raise RenderError(f"the viewing direction must be a non-zero 3-vector, got {direction_to_camera!r}")
    back = back / norm
    up_arr = np.asarray(up, dtype=np.float64)
    right = np.cross(up_arr, back)
    if np.linalg.norm(right) < 1e-9:
        right = np.cross((0.0, 1.0, 0.0), back)
    right /= np.linalg.norm(right)
    image_up = np.cross(back, right)
    return np.column_stack([right, image_up, back])


def lens_tangents(lens_mm: float, sensor_mm: float, width: int, height: int) -> tuple[float, float]:
    """``tan`` of the half field of view (horizontal, vertical) of a Blender camera with sensor fit AUTO."""
    if lens_mm <= 0 or sensor_mm <= 0 or width < 1 or height < 1:
        raise RenderError(f"bad camera: lens {lens_mm} mm, sensor {sensor_mm} mm, image {width}x{height}")
    half = 0.5 * sensor_mm / lens_mm  # AUTO fits the sensor width to the larger image side
    if width >= height:
        return half, half * height / width
    return half * width / height, half


@dataclass(frozen=True)
class CameraPlacement:
    """Where to put the camera: ``location (3,)`` m, ``rotation_wxyz (4,)``, ``rotation (3, 3)``, ``distance`` m
    from the points' centre along the view, and ``ortho_scale`` (m) for an orthographic camera."""

    location: FloatArray
    rotation: FloatArray
    rotation_wxyz: FloatArray
    distance: float
    ortho_scale: float
    clip_start: float
    clip_end: float


def _framed_points(points: ArrayLike, margin: float) -> FloatArray:
    """``points`` as ``(n, 3)`` float64, checked: at least one, all finite, and a margin in [0, 0.5)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0 or not np.all(np.isfinite(p)):
        raise RenderError("nothing to frame: the chosen objects have no finite geometry; pass objects with meshes")
    if not 0.0 <= margin < 0.5:
        raise RenderError(f"margin must be within [0, 0.5) of the frame, got {margin}")
    return p


def frame_points(
    points: ArrayLike,
    direction_to_camera: ArrayLike,
    *,
    tan_half_x: float,
    tan_half_y: float,
    margin: float = 0.08,
    up: ArrayLike = (0.0, 0.0, 1.0),
) -> CameraPlacement:
    """The camera on ``direction_to_camera`` that sees all ``points (n, 3)`` with ``margin`` (fraction of the frame)
    left free on the tightest side.

    For a point with camera-frame coordinates ``(x, y, z)`` relative to the centre (camera at ``(sx, sy, t)``),
    it is inside when ``|x - sx| <= tx (t - z)``. The smallest ``t`` over all points and the shift ``sx`` that
    centres them follow in closed form: ``t = (A + B) / 2``, ``sx = tx (A - B) / 2`` with
    ``A = max(x / tx + z)``, ``B = max(-x / tx + z)``; likewise for y.
    """
    p = _framed_points(points, margin)
    R = look_rotation(direction_to_camera, up)
    centre = 0.5 * (p.min(axis=0) + p.max(axis=0))
    local = (p - centre) @ R  # camera-frame coordinates (right, up, back)
    tx, ty = tan_half_x * (1.0 - 2.0 * margin), tan_half_y * (1.0 - 2.0 * margin)
    x, y, z = local[:, 0], local[:, 1], local[:, 2]
    A, B = np.max(x / tx + z), np.max(-x / tx + z)
    C, D = np.max(y / ty + z), np.max(-y / ty + z)
    t = max(0.5 * (A + B), 0.5 * (C + D))
    sx, sy = 0.5 * tx * (A - B), 0.5 * ty * (C - D)
    extent = float(np.max(np.ptp(local, axis=0))) if len(p) > 1 else 0.0
    t = max(t, float(np.max(z)) + max(extent, 1e-3) * 0.05)  # keep the camera in front of every point
    location = centre + R @ np.array([sx, sy, t])
    depth = t - z
    width_needed = np.ptp(x) / (1.0 - 2.0 * margin) if len(p) > 1 else 1.0
    height_needed = np.ptp(y) / (1.0 - 2.0 * margin) if len(p) > 1 else 1.0
    aspect = tan_half_x / tan_half_y
    ortho = float(max(width_needed, height_needed * aspect, 1e-3)) if aspect >= 1 else float(
        max(width_needed / aspect, height_needed, 1e-3)
    )
    return CameraPlacement(
        location=location,
        rotation=R,
        rotation_wxyz=matrix_to_quaternion_wxyz(R),
        distance=float(t),
        ortho_scale=ortho,
        clip_start=float(max(1e-3, 0.5 * depth.min())),
        clip_end=float(max(10.0, 4.0 * depth.max())),
    )


def frame_points_orthographic(points: ArrayLike, direction_to_camera: ArrayLike, *, aspect: float,
                               margin: float = 0.08, up: ArrayLike = (0.0, 0.0, 1.0)) -> CameraPlacement:
    """The orthographic camera looking along ``-direction_to_camera`` that sees all ``points (n, 3)`` centred, with
    ``margin`` (fraction of the frame) left free on the tightest side, in a picture of ``aspect`` (width / height).

    ``ortho_scale`` is the width the picture's larger side spans (Blender's sensor fit AUTO); the camera stands
    in front of every point, and its clipping range holds them all.
    """
    p = _framed_points(points, margin)
    if not (np.isfinite(aspect) and aspect > 0):
        raise RenderError(f"the picture's aspect (width / height) must be positive, got {aspect}")
    R = look_rotation(direction_to_camera, up)
    local = p @ R  # (right, up, back)
    low, high = local.min(axis=0), local.max(axis=0)
    extent = max(float(np.max(high - low)), 1e-3)
    width, height = (high[:2] - low[:2]) / (1.0 - 2.0 * margin)
    ortho = float(max(width, height * aspect, 1e-3)) if aspect >= 1 else float(max(width / aspect, height, 1e-3))
    distance = float(high[2] - low[2]) + extent  # from the farthest point: the nearest is ``extent`` in front
    centre = 0.5 * (low + high)
    location = R @ np.array([centre[0], centre[1], low[2] + distance])
    return CameraPlacement(
        location=location,
        rotation=R,
        rotation_wxyz=matrix_to_quaternion_wxyz(R),
        distance=float(distance - 0.5 * (high[2] - low[2])),
        ortho_scale=ortho,
        clip_start=float(max(1e-3, 0.5 * extent)),
        clip_end=float(distance + extent),
    )


def project_points(points: ArrayLike, placement: CameraPlacement, tan_half_x: float,
                   tan_half_y: float) -> FloatArray:
    """Normalised image coordinates ``(n, 2)`` in [-1, 1] (x right, y up) of ``points (n, 3)`` seen by a
    perspective camera at ``placement`` (for checks and tests)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    local = (p - placement.location) @ placement.rotation
    depth = -local[:, 2]
    return np.column_stack([local[:, 0] / (depth * tan_half_x), local[:, 1] / (depth * tan_half_y)])


@dataclass(frozen=True)
class LightSpec:
    """One light of a preset: ``kind`` (AREA, SUN, POINT), ``direction`` (3,) from the subject to the light,
    ``distance_factor`` (times the subject size), ``power_factor`` (area/point lights: W per m^2 of distance^2;
    sun: strength), ``size_factor`` (times the subject size), ``color`` linear RGB."""

    name: str
    kind: str
    direction: tuple[float, float, float]
    distance_factor: float
    power_factor: float
    size_factor: float
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)


LIGHTING_PRESETS: dict[str, tuple[LightSpec, ...]] = {
    # Powers suit the Standard view and a world that lights at 0.4 (``blender.scene.PAPER_AMBIENT``): an upward
    # face under the studio rig shows about its own colour, as Workbench shows it.
    # key, fill and rim: the classic product-shot rig
    "studio": (
        LightSpec("key", "AREA", (1.0, -1.2, 1.4), 3.0, 5.0, 1.2, (1.0, 0.97, 0.92)),
        LightSpec("fill", "AREA", (-1.4, -0.6, 0.6), 3.0, 1.5, 2.0, (0.9, 0.95, 1.0)),
        LightSpec("rim", "AREA", (-0.4, 1.5, 1.2), 3.0, 3.0, 1.0),
    ),
    # one large soft source from above plus a faint sun for direction
    "soft": (
        LightSpec("top", "AREA", (0.2, -0.3, 1.0), 3.0, 6.0, 4.0),
        LightSpec("sun", "SUN", (0.6, -0.8, 1.0), 0.0, 0.25, 0.02),
    ),
    # a single sun: crisp shadows on a ground plane
    "sun": (LightSpec("sun", "SUN", (0.5, -0.7, 1.0), 0.0, 0.75, 0.01),),
    # nothing but the world colour
    "flat": (),
}


def light_placements(preset: str, centre: ArrayLike, size: float) -> list[tuple[LightSpec, FloatArray, FloatArray,
                                                                                  float, float]]:
    """For each light of ``preset``: ``(spec, location (3,), rotation_wxyz (4,), power, size)``.

    ``centre (3,)`` and ``size`` (m, the subject's bounding diagonal) scale the rig; lights aim at the centre.
    """
    specs = LIGHTING_PRESETS.get(preset)
    if specs is None:
        raise RenderError(f"unknown lighting preset {preset!r}; choose one of {sorted(LIGHTING_PRESETS)}")
    c = np.asarray(centre, dtype=np.float64)
    s = max(float(size), 1e-3)
    out = []
    for spec in specs:
        d = np.asarray(spec.direction, dtype=np.float64)
        d /= np.linalg.norm(d)
        R = look_rotation(d)  # lights, like cameras, shine down their local -z
        distance = spec.distance_factor * s
        location = c + d * distance
        power = spec.power_factor if spec.kind == "SUN" else spec.power_factor * distance**2
        out.append((spec, location, matrix_to_quaternion_wxyz(R), float(power), spec.size_factor * s))
    return out
