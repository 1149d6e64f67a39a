"""The picture a replay is made for (pure numpy): its camera, planned from the framing, and the conversion of sizes
given in pixels of that picture into metres at each display.

A :class:`PictureCamera` is a perspective Blender camera (sensor fit AUTO: the sensor width spans the image's larger
side) at a :class:`~.scene_geometry.CameraPlacement`, seeing a picture of ``resolution`` pixels. Something at depth
``d`` (metres along the view axis) in front of it measures ``2 d tan(fov_x / 2) / W`` metres per pixel, with ``W``
the image width; :meth:`PictureCamera.metres_per_pixel` is that one definition, used for points, scans, lines and
arrows alike.

Pixels are those of the figure (:data:`FIGURE_RESOLUTION`, the ``final`` quality's 1920x1080, unless a resolution is
asked for): a draft or preview render, a smaller image of the same picture, shows every size as the same fraction
of the image, so draft and final agree.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.scene_geometry import CameraPlacement, frame_points, lens_tangents, view_direction

FloatArray = NDArray[np.float64]
FIGURE_RESOLUTION = (1920, 1080)
"""The picture's pixels that sizes in ``px`` count, unless a resolution is given (the ``final`` quality's)."""
LENS_MM = 50.0
SENSOR_MM = 36.0
AZIMUTH_DEG = -50.0
ELEVATION_DEG = 22.0
FRAME_MARGIN = 0.06
"""Share of the picture left free on the tightest side around everything framed (feet, bases, arrow tips)."""

SizeUnit = Literal["px", "m"]
_SIZE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([a-zA-Z]*)\s*$")


@dataclass(frozen=True)
class Size:
    """A display size: ``value`` in pixels of the picture (``"px"``) or in metres (``"m"``)."""

    value: float
    unit: SizeUnit

    def __str__(self) -> str:
        return f"{self.value:g}{self.unit}"


def parse_size(text: str | float, option: str = "--point-size") -> Size:
    """``"3px"`` -> 3 pixels, ``"0.02m"`` -> 0.02 metres; a bare number is metres (``"0.02"``, ``0.02``). Errors
    name ``option`` and the text (the text alone when ``option`` is empty).

    Raises:
        ReplayError: another unit, a negative, zero or non-finite value, or text that is not a number.
    """
    named = f"{option} {text!r}" if option else repr(text)
    if isinstance(text, (int, float)):
        value, unit = float(text), "m"
    else:
        match = _SIZE.match(str(text))
        if match is None:
            raise ReplayError(f"{named}: give a size such as 3px (pixels of the picture) or 0.02m (metres)")
        value, unit = float(match.group(1)), match.group(2).lower() or "m"
        if unit not in ("px", "m"):
            raise ReplayError(f"{named}: unknown unit {match.group(2)!r}; use px (pixels of the picture) or m "
                              "(metres), e.g. 3px or 0.02m")
    if not math.isfinite(value) or value <= 0:
        raise ReplayError(f"{named}: the size must be a positive finite number")
    return Size(value, "px" if unit == "px" else "m")


@dataclass(frozen=True)
class PictureCamera:
    """A perspective camera and the picture it takes.

    Attributes:
        placement: where it is and how it is turned (its rotation's columns: image right, image up, back).
        resolution: ``(width, height)`` pixels of the picture.
        lens_mm, sensor_mm: focal length and sensor width (sensor fit AUTO).
    """

    placement: CameraPlacement
    resolution: tuple[int, int] = FIGURE_RESOLUTION
    lens_mm: float = LENS_MM
    sensor_mm: float = SENSOR_MM

    @property
    def tangents(self) -> tuple[float, float]:
        """``tan`` of the half field of view, horizontal and vertical."""
        return lens_tangents(self.lens_mm, self.sensor_mm, *self.resolution)

    def depths(self, points: ArrayLike) -> FloatArray:
        """(n,) distance in front of the camera, along its view axis, of ``points (n, 3)`` (negative: behind)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        depth: FloatArray = -((p - self.placement.location) @ self.placement.rotation[:, 2])
        return depth

    def metres_per_pixel(self, depth: float | ArrayLike) -> FloatArray:
        """Metres one pixel of the picture spans at ``depth`` metres in front of the camera."""
        tx, _ = self.tangents
        mpp: FloatArray = 2.0 * np.asarray(depth, np.float64) * tx / self.resolution[0]
        return mpp

    def pixels(self, points: ArrayLike) -> FloatArray:
        """(n, 2) pixel coordinates of ``points (n, 3)`` in the picture: x right from its left edge, y down from its
        top edge (0 .. width, 0 .. height inside it)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        local = (p - self.placement.location) @ self.placement.rotation
        depth = -local[:, 2]
        tx, ty = self.tangents
        width, height = self.resolution
        x = (local[:, 0] / (depth * tx) + 1.0) * 0.5 * width
        y = (1.0 - local[:, 1] / (depth * ty)) * 0.5 * height
        return np.column_stack([x, y])

    def box_depth(self, box: ArrayLike) -> float:
        """The depth a display in the world box ``(2, 3)`` is sized at: its centre's, but never nearer than its
        nearest corner nor than the camera's near clip (a box around the camera still gets a size)."""
        b = np.asarray(box, np.float64).reshape(2, 3)
        corners = np.array([[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        centre = float(self.depths(b.mean(axis=0))[0])
        nearest = float(self.depths(corners).min())
        return max(centre, nearest, self.placement.clip_start)

    def size_m(self, size: Size, box: ArrayLike) -> float:
        """``size`` in metres for a display in the world ``box (2, 3)``: pixels at its :meth:`box_depth`."""
        if size.unit == "m":
            return size.value
        return float(size.value * self.metres_per_pixel(self.box_depth(box)))


def plan_picture_camera(points: ArrayLike, resolution: tuple[int, int] = FIGURE_RESOLUTION, *,
                        azimuth_deg: float = AZIMUTH_DEG, elevation_deg: float = ELEVATION_DEG,
                        lens_mm: float = LENS_MM, sensor_mm: float = SENSOR_MM,
                        margin: float = FRAME_MARGIN) -> PictureCamera:
    """The camera that sees every world point ``points (n, 3)`` in a picture of ``resolution``, ``margin`` of the
    picture left free on its tightest side (:func:`~.scene_geometry.frame_points`).

    Raises:
        RenderError: no finite point, or a bad resolution or lens.
    """
    width, height = (int(v) for v in resolution)
    tx, ty = lens_tangents(lens_mm, sensor_mm, width, height)
    placement = frame_points(points, view_direction(azimuth_deg, elevation_deg), tan_half_x=tx, tan_half_y=ty,
                             margin=margin)
    return PictureCamera(placement, (width, height), lens_mm, sensor_mm)
