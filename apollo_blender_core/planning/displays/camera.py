"""``sensor_msgs/CameraInfo`` -> a Blender camera at the optical frame; ``Image`` / ``CompressedImage`` -> the
picture on a plane in that camera's frustum (pure).

Frames. The ROS optical frame looks along +z with x right and y down; a Blender camera looks along -z with y up,
so ``T_optical_camera`` turns 180 degrees about x. Pixels: ROS puts pixel centres at integers (the first pixel's
centre is ``u = 0``, its left edge ``u = -0.5``); Blender's frame runs from the left edge (0) to the right edge
(``width``), so a ROS pixel ``u`` is at Blender ``u + 0.5``.

Intrinsics. From ``K`` (``projection="K"``), or from ``P``'s ``fx, fy, cx, cy`` with its ``Tx, Ty`` offset moving
the camera by ``(-Tx / fx, -Ty / fy, 0)`` in the optical frame (``"P"``; the rectified image of a stereo pair), as
RViz's camera display does; ``R`` is not applied. ``"auto"`` uses ``P`` when a paired image topic's name says
``rect`` and ``P`` is set, else ``K``. A region of interest shifts the principal point, binning divides the
focal lengths and the resolution. With a horizontal sensor fit the Blender camera gets::

    lens / sensor_width = fx / width
    shift_x = (width / 2 - (cx + 0.5)) / width
    shift_y = ((cy + 0.5) - height / 2) / width * (fx / fy)
    pixel_aspect_y / pixel_aspect_x = fx / fy   (the smaller of the two is 1)

so that a point projects to the same pixel through it (render resolution ``width x height``) as through the
pinhole ``u = fx x / z + cx``, ``v = fy y / z + cy``.

Pairing. An image topic belongs to the CameraInfo topic in its namespace (``/cam/image_raw`` ->
``/cam/camera_info``, as RViz's camera display looks it up), else to a CameraInfo topic whose frame id it shares.
Images are posed with TF at their own header stamp; the camera object at each replay frame has the pose of the
latest CameraInfo (TF at its header stamp). Each image replaces the one before; at most ``max_versions`` images
(picked evenly through the replay) are kept as textures.
"""

from __future__ import annotations

import posixpath
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ApolloBlenderError, ReplayError
from apollo_blender_core.planning.displays.maps import MAX_TEXTURE_PIXELS, TexturedPlane, keep_versions
from apollo_blender_core.planning.displays.model import (
    DisplayContext,
    DisplayCounts,
    DisplayTrack,
    PlanDisplay,
    report_unresolved,
)
from apollo_blender_core.planning.frame_time import arrival_stamps
from apollo_blender_core.session.decode.camera import SHOWN_ENCODINGS, CompressedImage, compressed_pixels, shown_as
from apollo_blender_core.session.decode.checks import usable_projections
from apollo_blender_core.session.display_reading import DisplayMessages, skipped_line

CAMERA_KIND = "camera"
IMAGE_KIND = "camera_image"
CAMERA_INFO_TYPE = "sensor_msgs/msg/CameraInfo"
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
Projection = Literal["auto", "K", "P"]
PROJECTIONS = ("auto", "K", "P")
SENSOR_WIDTH_MM = 36.0
#: ROS optical frame -> Blender camera frame: 180 degrees about x
T_OPTICAL_BLENDER = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass(frozen=True)
class CameraModel:
    """A pinhole camera and the Blender camera that projects like it.

    Attributes:
        width, height: image (and render) resolution in pixels.
        fx, fy, cx, cy: the pinhole used (ROS convention: pixel centres at integers).
        T_optical_camera: (4, 4) the Blender camera's pose in the optical frame (P's offset, then 180 deg about x).
        lens_mm, sensor_width_mm, shift_x, shift_y, pixel_aspect_x, pixel_aspect_y: Blender camera settings
            (``sensor_fit`` horizontal).
        projection: ``"K"`` or ``"P"``, where the intrinsics came from.
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    T_optical_camera: NDArray[np.float64]
    lens_mm: float
    sensor_width_mm: float
    shift_x: float
    shift_y: float
    pixel_aspect_x: float
    pixel_aspect_y: float
    projection: str

    def plane_corners(self, distance_m: float) -> NDArray[np.float64]:
        """(4, 3) corners of the image at ``distance_m`` in front of the camera, in the optical frame: bottom
        left, bottom right, top right, top left (texture (0,0), (1,0), (1,1), (0,1))."""
        u = np.array([0.0, self.width, self.width, 0.0]) - 0.5
        v = np.array([self.height, self.height, 0.0, 0.0]) - 0.5
        rays = np.stack([(u - self.cx) / self.fx, (v - self.cy) / self.fy, np.ones(4)], axis=1)
        corners: NDArray[np.float64] = self.T_optical_camera[:3, 3] + distance_m * rays
        return corners


def camera_model(info: Any, projection: str = "K") -> CameraModel:
    """The :class:`CameraModel` of a CameraInfo (``session.decode.camera.CameraInfo``) with ``K`` or ``P``.

    Raises:
        ReplayError: zero focal lengths or an empty image.
    """
    if projection not in ("K", "P"):
        raise ReplayError(f"camera projection {projection!r}: use 'K' or 'P'")
    matrix = np.asarray(info.P if projection == "P" else info.K, dtype=np.float64)
    fx, fy, cx, cy = matrix[0, 0], matrix[1, 1], matrix[0, 2], matrix[1, 2]
    tx, ty = (matrix[0, 3], matrix[1, 3]) if projection == "P" else (0.0, 0.0)
    if not (np.isfinite(matrix).all() and fx > 0 and fy > 0):
        raise ReplayError(f"CameraInfo {projection} has focal lengths fx={fx:g}, fy={fy:g} (entries "
                          f"{np.round(matrix.reshape(-1), 6).tolist()}); a camera needs both positive and every entry "
                          "finite (is the camera calibrated?)")
    offset = np.array([-tx / fx, -ty / fy, 0.0])
    x_offset, y_offset, roi_height, roi_width = info.roi
    width, height = (roi_width or info.width), (roi_height or info.height)
    cx, cy = cx - x_offset, cy - y_offset
    bx, by = (max(int(b), 1) for b in info.binning)
    width, height = width // bx, height // by
    fx, fy, cx, cy = fx / bx, fy / by, (cx + 0.5) / bx - 0.5, (cy + 0.5) / by - 0.5
    if width < 1 or height < 1:
        raise ReplayError(f"CameraInfo of an image of {width} x {height} pixels; nothing to show")
    T = np.eye(4)
    T[:3, 3] = offset
    ratio = fx / fy  # Blender's ycor = pixel_aspect_y / pixel_aspect_x
    return CameraModel(
        int(width), int(height), float(fx), float(fy), float(cx), float(cy), T @ T_OPTICAL_BLENDER,
        lens_mm=float(fx * SENSOR_WIDTH_MM / width), sensor_width_mm=SENSOR_WIDTH_MM,
        shift_x=float((width / 2 - (cx + 0.5)) / width), shift_y=float(((cy + 0.5) - height / 2) * ratio / width),
        pixel_aspect_x=float(max(1.0, 1.0 / ratio)), pixel_aspect_y=float(max(1.0, ratio)), projection=projection)


@dataclass(frozen=True)
class CameraGeometry:
    """The Blender camera of one CameraInfo topic: its model and its world pose keyed on ``frames`` (the pose
    holds from each key to the next; before the first CameraInfo the first pose holds)."""

    model: CameraModel
    frames: NDArray[np.int64]
    T_world_camera: NDArray[np.float64]
    image_topics: tuple[str, ...]


@dataclass(frozen=True)
class CameraImageGeometry:
    """The images of one image topic as planes (world corners) at ``distance_m`` in ``camera_topic``'s frustum."""

    camera_topic: str
    distance_m: float
    versions: tuple[TexturedPlane, ...]


TRANSPORTS = ("compressed", "compressedDepth", "theora", "zstd", "ffmpeg")
"""Last names image_transport gives the topics of an image carried another way (``/cam/image_raw/compressed``)."""


def image_name(topic: str) -> str:
    """The image topic ``topic`` carries: itself, or without its image_transport suffix (:data:`TRANSPORTS`)."""
    name = topic.rstrip("/")
    return posixpath.dirname(name) if posixpath.basename(name) in TRANSPORTS else name


def pair_cameras(topics: Mapping[str, DisplayMessages]) -> dict[str, str]:
    """Image topic -> its CameraInfo topic (same namespace, an image_transport suffix left out, else the same frame
    id)."""
    infos = {name: t for name, t in topics.items() if t.msgtype == CAMERA_INFO_TYPE}
    by_namespace = {posixpath.dirname(name.rstrip("/")): name for name in infos}
    by_frame = {t.messages[0].frame_id.lstrip("/"): name for name, t in infos.items() if len(t.messages)}
    pairs = {}
    for name, t in topics.items():
        if t.msgtype not in IMAGE_TYPES:
            continue
        info = by_namespace.get(posixpath.dirname(image_name(name)))
        if info is None and len(t.messages):
            info = by_frame.get(t.messages[0].frame_id.lstrip("/"))
        if info is not None:
            pairs[name] = info
    return pairs


def _is_rectified(image_topic: str) -> bool:
    return "rect" in posixpath.basename(image_name(image_topic))


def resolve_projection(projection: str, info: Any, image_topics: list[str]) -> str:
    """``K`` or ``P`` for ``projection`` (``auto``: P for rectified image topics when P is set). Where the matrix
    asked for cannot project and the other can (:func:`~apollo_blender_core.session.decode.checks.usable_projections`),
    the other is used."""
    if projection not in PROJECTIONS:
        raise ReplayError(f"camera projection {projection!r}: use one of {', '.join(PROJECTIONS)}")
    usable = usable_projections(info)
    if projection == "auto":
        projection = "P" if "P" in usable and any(_is_rectified(t) for t in image_topics) else "K"
    if projection not in usable and usable:
        return usable[0]
    return projection


def plan_camera(messages: DisplayMessages, context: DisplayContext, *, image_topics: list[str] | None = None,
                projection: str = "auto") -> DisplayTrack:
    """One CameraInfo topic -> a ``camera`` track (geometry None when no message can be posed)."""
    counts = DisplayCounts(messages=len(messages.messages))
    problems: list[str] = []
    images = sorted(image_topics or [])
    order = np.argsort(messages.log_times_ns, kind="stable")
    infos = [messages.messages[i] for i in order]
    times = messages.log_times_ns[order]
    T = context.message_transforms(infos, times) if infos else np.zeros((0, 4, 4))
    ok = np.isfinite(T).all(axis=(1, 2))
    counts.skipped_unresolved = int((~ok).sum())
    report_unresolved(problems, messages.topic, {infos[i].frame_id for i in np.flatnonzero(~ok)},
                      context.fixed_frame, counts.skipped_unresolved)
    if not ok.any():
        return DisplayTrack(messages.topic, messages.msgtype, CAMERA_KIND, None, counts, problems)
    first_info = infos[int(np.flatnonzero(ok)[0])]
    chosen = resolve_projection(projection, first_info, images)
    try:
        model = camera_model(first_info, chosen)
    except ReplayError as error:
        problems.append(f"{messages.topic}: {error}; the camera is not shown")
        return DisplayTrack(messages.topic, messages.msgtype, CAMERA_KIND, None, counts, problems)
    if any(not (np.array_equal(i.K, first_info.K, equal_nan=True) and np.array_equal(i.P, first_info.P, equal_nan=True))
           for i in infos):
        problems.append(f"{messages.topic}: the calibration changes during the session; the camera keeps the "
                        "first one")
    T_world_camera = T[ok] @ model.T_optical_camera
    latest = np.searchsorted(times[ok], arrival_stamps(context.frame_stamps_ns), side="right") - 1
    poses = T_world_camera[np.maximum(latest, 0)]
    changed = np.append(True, ~np.isclose(poses[1:], poses[:-1], rtol=0.0, atol=1e-12).all(axis=(1, 2)))
    counts.kept = int(np.unique(latest[latest >= 0]).size)
    geometry = CameraGeometry(model, np.asarray(context.frame_numbers)[changed].astype(np.int64), poses[changed],
                              tuple(images))
    return DisplayTrack(messages.topic, messages.msgtype, CAMERA_KIND, geometry, counts, problems)


def image_rgba(image: Any) -> NDArray[np.uint8]:
    """(height, width, 4) sRGB bytes, top row first, of an Image or CompressedImage (``session.decode.camera``).

    8-bit colour and mono encodings are taken as they are (BGR swapped, 16-bit shifted to 8), other single-channel
    images (depth ``16UC1``, ``32FC1``, ...) are stretched from their finite minimum to maximum, as RViz does.

    Raises:
        ReplayError: an encoding other than these (Bayer, YUV, multi-channel non-colour).
    """
    if isinstance(image, CompressedImage):
        pixels, encoding = compressed_pixels(image), "rgb8"
    else:
        pixels, encoding = image.pixels, image.encoding.lower()
    channels = pixels.shape[2]
    if encoding in ("bgr8", "bgra8", "bgr16", "bgra16", "8uc3", "8uc4"):
        pixels = pixels[..., [2, 1, 0, 3][:channels]]
    shown = shown_as(encoding, pixels.dtype, channels)
    if shown == "colour":
        values = pixels.astype(np.uint8) if pixels.dtype == np.uint8 else (pixels >> 8).astype(np.uint8)
    elif shown == "stretched":
        data = pixels.astype(np.float64)
        finite = np.isfinite(data)
        low, high = (data[finite].min(), data[finite].max()) if finite.any() else (0.0, 1.0)
        scaled = np.where(finite, (data - low) / max(high - low, 1e-12), 0.0)
        values = np.round(255 * scaled).astype(np.uint8)
    else:
        raise ReplayError(f"image encoding {image.encoding!r} cannot be shown (use {SHOWN_ENCODINGS})")
    rgba = np.full((*values.shape[:2], 4), 255, np.uint8)
    rgba[..., :3] = values[..., :3] if values.shape[2] >= 3 else values[..., :1]
    if values.shape[2] == 4:
        rgba[..., 3] = values[..., 3]
    return rgba


def plan_camera_images(messages: DisplayMessages, context: DisplayContext, info: DisplayMessages | None, *,
                       distance_m: float = 1.0, max_versions: int = 16, projection: str = "auto",
                       alpha: float = 1.0) -> DisplayTrack:
    """One Image or CompressedImage topic, shown in the frustum of ``info`` (its CameraInfo topic) -> a
    ``camera_image`` track (geometry None without a CameraInfo or a posed image)."""
    if not (np.isfinite(distance_m) and distance_m > 0):
        raise ReplayError(f"camera image distance {distance_m!r}: must be a positive number of metres")
    if int(max_versions) < 1:
        raise ReplayError(f"camera image max_versions={max_versions!r}: must be >= 1")
    counts = DisplayCounts(messages=len(messages.messages))
    problems: list[str] = []
    if info is None:
        problems.append(f"{messages.topic}: no CameraInfo topic in its namespace or frame; its images are not "
                        "shown (record the camera's camera_info)")
        return DisplayTrack(messages.topic, messages.msgtype, IMAGE_KIND, None, counts, problems)
    if not len(info.messages):
        problems.append(f"{messages.topic}: its CameraInfo topic {info.topic} has no message that can be shown; its "
                        "images are not shown")
        return DisplayTrack(messages.topic, messages.msgtype, IMAGE_KIND, None, counts, problems)
    chosen = resolve_projection(projection, info.messages[0], [messages.topic])
    try:
        model = camera_model(info.messages[0], chosen)
    except ReplayError as error:
        problems.append(f"{messages.topic}: its camera {info.topic} cannot project ({error}); its images are not "
                        "shown")
        return DisplayTrack(messages.topic, messages.msgtype, IMAGE_KIND, None, counts, problems)
    shown = context.shown_messages(messages.log_times_ns)
    images = [messages.messages[i] for i in shown]
    T = context.message_transforms(images, messages.log_times_ns[shown]) if images else np.zeros((0, 4, 4))
    ok = np.isfinite(T).all(axis=(1, 2))
    counts.skipped_unresolved = int((~ok).sum())
    report_unresolved(problems, messages.topic, {images[i].frame_id for i in np.flatnonzero(~ok)},
                      context.fixed_frame, counts.skipped_unresolved)
    kept = np.flatnonzero(ok)
    first, stop = context.spans(messages.log_times_ns[shown][kept])
    limit = min(int(max_versions), max(1, MAX_TEXTURE_PIXELS // (model.width * model.height)))
    picked, version_first, version_stop = keep_versions(first, stop, np.zeros(kept.size, bool), limit)
    if picked.size < kept.size:
        problems.append(f"{messages.topic}: {kept.size} images shown on the replay's frames; {picked.size} of them "
                        "(evenly through the replay) are kept, each until the next one kept")
    starts, ends = context.blender_frames(version_first, version_stop)
    corners = np.c_[model.plane_corners(distance_m), np.ones(4)]
    versions = []
    unshown: list[str] = []  # why each image that cannot be shown is not (the read's display rule lets none by)
    for k, s, e in zip(picked, starts, ends, strict=True):
        image = images[int(kept[k])]
        try:
            rgba = image_rgba(image)
        except ApolloBlenderError as error:
            unshown.append(str(error))
            continue
        if rgba.shape[:2] != (model.height, model.width):
            problems.append(f"{messages.topic}: an image of {rgba.shape[1]} x {rgba.shape[0]} pixels for a camera "
                            f"of {model.width} x {model.height}; it is stretched over the frustum")
        rgba[..., 3] = np.round(rgba[..., 3] * float(alpha)).astype(np.uint8)
        world = (corners @ T[int(kept[k])].T)[:, :3]
        versions.append(TexturedPlane(world, np.ascontiguousarray(rgba[::-1]), int(s), int(e)))
    if unshown:
        counts.skipped_invalid = len(unshown)
        problems.append(skipped_line(messages.topic, messages.msgtype, len(unshown), picked.size, unshown[0]))
    counts.kept = len(versions)
    geometry = CameraImageGeometry(info.topic, float(distance_m), tuple(versions))
    return DisplayTrack(messages.topic, messages.msgtype, IMAGE_KIND, geometry, counts, problems)


def plan_camera_topic(messages: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """The registered CameraInfo planner: the images paired with it come from ``context.topics``."""
    options = context.options.for_topic(messages.topic)
    images = [image for image, info in pair_cameras(context.topics).items() if info == messages.topic]
    return plan_camera(messages, context, image_topics=images, projection=options.camera_projection)


def plan_image_topic(messages: DisplayMessages, context: DisplayContext) -> DisplayTrack:
    """The registered Image / CompressedImage planner: its CameraInfo topic comes from ``context.topics``."""
    options = context.options.for_topic(messages.topic)
    info = pair_cameras({**context.topics, messages.topic: messages}).get(messages.topic)
    return plan_camera_images(messages, context, None if info is None else context.topics[info],
                              distance_m=options.image_distance_m, max_versions=options.max_versions,
                              projection=options.camera_projection, alpha=options.alpha)


PLANNERS: dict[str, PlanDisplay] = {CAMERA_INFO_TYPE: plan_camera_topic,
                                    **{msgtype: plan_image_topic for msgtype in IMAGE_TYPES}}
