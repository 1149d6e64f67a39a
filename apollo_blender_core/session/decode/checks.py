"""Whether a decoded display message can be shown: the one rule every display type follows, in replay, ``info`` and
live (pure numpy).

:func:`check_display` takes a decoded message (the dataclasses of :mod:`.display_decoders`) and returns it as it
will be shown (:class:`Checked`), or raises :class:`NotShownError` with the reason and the offending value. The
rule, after RViz's displays (which reject a message that "contains invalid floating point values"):

- every position, orientation, range, angle, origin, resolution and intrinsic is finite, and no coordinate lies
  beyond :data:`MAX_COORDINATE_M` (a value that far is garbage and would overflow Blender's float32);
- a quaternion of norm within :data:`UNIT_TOLERANCE` of 1 is taken as it is; one within
  :data:`NORMALISE_TOLERANCE` is normalised (as RViz does) and :attr:`Checked.note` says so; a zero quaternion, or
  one farther from unit norm, rejects the message;
- resolutions, angle increments (of a scan of more than one ray) and sizes are positive, and a camera's image (and
  region of interest) is at most :data:`MAX_IMAGE_SIDE_PX` on a side;
- an empty message (a scan without rays or returns, a cloud without finite points, a path or pose array without
  poses, a polygon without points, a map or image without cells, a trajectory without points) is not shown;
- the points of a cloud or scan with a non-finite intensity, or beyond :data:`MAX_COORDINATE_M`, are dropped as
  holes are (the note says how many);
- an Image's encoding is one a display can show (:func:`.camera.shown_as`: not Bayer, YUV or multi-channel
  non-colour); a CompressedImage's bytes decompress (:func:`.camera.compressed_pixels`, with Pillow: without it
  none can be shown) to pixels a display can show, of at most :data:`MAX_IMAGE_SIDE_PX` on a side (each image
  checked is decompressed once here and again where it is planned; the pixels are not kept);
- a CameraInfo needs a usable ``K`` or ``P`` (every entry finite and within :data:`MAX_INTRINSIC_PX`, both focal
  lengths at least :data:`MIN_FOCAL_PX` and at most :data:`MAX_PIXEL_ASPECT` times apart), and its binning must
  leave a pixel; with ``K`` unusable and ``P`` usable it is shown through ``P`` (the note says so).

Per-sample fields that are legitimately non-finite stay: a scan's ``inf`` ranges (no return, as REP 117 has it),
the NaN holes of an organised cloud (the decoder drops them), NaN depth pixels.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.session.decode import camera, laserscan, occupancy, pointcloud, poses, trajectory
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError

MAX_COORDINATE_M = 1e8
"""The largest coordinate (metres) a shown message may hold: farther than anything on Earth (UTM northings stay
below 1e7 m), well inside float32."""
MAX_IMAGE_SIDE_PX = 65_536
"""The widest and tallest camera image shown (Blender's largest render resolution)."""
MAX_INTRINSIC_PX = 1e8
"""The largest entry of a K or P that can project (pixels: far beyond any focal length or principal point)."""
MIN_FOCAL_PX = 1e-3
"""The smallest focal length of a K or P that can project (pixels; smaller puts the image plane out of reach)."""
MAX_PIXEL_ASPECT = 200.0
"""The most two focal lengths of a K or P may differ by, as a ratio (Blender's largest pixel aspect)."""
UNIT_TOLERANCE = 1e-3
"""A quaternion whose norm is within this of 1 is a unit quaternion (float32 round-off included)."""
NORMALISE_TOLERANCE = 0.1
"""A quaternion whose norm is within this of 1 (but not within :data:`UNIT_TOLERANCE`) is normalised with a note;
farther, the message is not shown."""


class NotShownError(MalformedMessageError):
    """A message that decodes but holds values no display can show (the message says which, with the value)."""


@dataclass(frozen=True)
class Checked:
    """A message as it will be shown, and what the check changed in it (``note``, "" when nothing)."""

    message: Any
    note: str = ""


def _fmt(values: ArrayLike) -> str:
    flat = np.asarray(values, dtype=np.float64).reshape(-1)
    return "(" + ", ".join(f"{v:g}" for v in flat[:8]) + (", ..." if flat.size > 8 else "") + ")"


def _fail(problem: str) -> Any:
    raise NotShownError(problem)


def _finite(name: str, values: ArrayLike) -> None:
    """Fail unless every value is finite (naming the first row that is not)."""
    array = np.asarray(values, dtype=np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        if array.ndim <= 1:
            _fail(f"{name} {_fmt(array)} is not finite")
        row = int(np.flatnonzero(bad.reshape(array.shape[0], -1).any(axis=1))[0])
        _fail(f"{name}[{row}] {_fmt(array[row])} is not finite")


def _bounded(name: str, values: ArrayLike) -> None:
    """Fail unless every value is finite and within :data:`MAX_COORDINATE_M` of 0."""
    _finite(name, values)
    array = np.asarray(values, dtype=np.float64)
    far = np.abs(array) > MAX_COORDINATE_M
    if far.any():
        if array.ndim <= 1:
            _fail(f"{name} {_fmt(array)} lies beyond {MAX_COORDINATE_M:g} m")
        row = int(np.flatnonzero(far.reshape(array.shape[0], -1).any(axis=1))[0])
        _fail(f"{name}[{row}] {_fmt(array[row])} lies beyond {MAX_COORDINATE_M:g} m")


def _positive(name: str, value: float, unit: str = "") -> None:
    if not (np.isfinite(value) and value > 0):
        _fail(f"{name} {value:g}{unit} is not positive")


def check_quaternions(name: str, quaternions: ArrayLike) -> tuple[NDArray[np.float64], str]:
    """``(..., 4)`` xyzw quaternions as shown (normalised when near unit) and the note ("" when none was changed).

    Raises:
        NotShownError: a quaternion that is not finite, zero, or farther than :data:`NORMALISE_TOLERANCE` from unit
            norm.
    """
    q = np.asarray(quaternions, dtype=np.float64)
    flat = q.reshape(-1, 4)
    _finite(name, flat if q.ndim > 1 else q)
    with np.errstate(over="ignore"):  # a component past 1e154 has an infinite norm: far from unit
        norms = np.linalg.norm(flat, axis=1)
    far = np.abs(norms - 1.0) > NORMALISE_TOLERANCE
    if far.any():
        row = int(np.flatnonzero(far)[0])
        where = f"{name}[{row}]" if q.ndim > 1 else name
        if norms[row] < 1e-12:
            _fail(f"{where} {_fmt(flat[row])} is zero (no rotation is given)")
        _fail(f"{where} {_fmt(flat[row])} has norm {norms[row]:g}, far from 1")
    off = np.abs(norms - 1.0) > UNIT_TOLERANCE
    if not off.any():
        return q, ""
    row = int(np.flatnonzero(off)[0])
    where = f"{name}[{row}]" if q.ndim > 1 else name
    note = f"{where} {_fmt(flat[row])} of norm {norms[row]:g} is normalised (as RViz does)"
    return (flat / norms[:, None]).reshape(q.shape), note


def _pose(prefix: str, position: ArrayLike, orientation: ArrayLike) -> tuple[NDArray[np.float64], str]:
    """The orientation as shown and the note, after checking a pose (``prefix``: "" or "origin " in messages)."""
    _bounded(f"{prefix}position", position)
    return check_quaternions(f"{prefix}orientation", orientation)


def _drop_points(m: Any) -> tuple[Any, str]:
    """A cloud or scan without its points whose intensity is not finite or that lie beyond
    :data:`MAX_COORDINATE_M`, and the note that says how many were dropped ("" when none)."""
    keep = (np.abs(m.points) <= MAX_COORDINATE_M).all(axis=1)
    if m.intensity is not None:
        keep &= np.isfinite(m.intensity)
    if keep.all():
        return m, ""
    dropped = int(keep.size - keep.sum())
    return (take_points(m, np.flatnonzero(keep)),
            f"{dropped} point(s) with a non-finite intensity or a coordinate beyond {MAX_COORDINATE_M:g} m dropped")


def _cloud(m: pointcloud.PointCloud) -> Checked:
    if m.height * m.width == 0:
        _fail(f"empty: a cloud of {m.height} x {m.width} points")
    m, note = _drop_points(m)
    if not len(m.points):
        _fail(f"no finite points among its {m.height * m.width}")
    return Checked(m, note)


def take_points(message: Any, keep: NDArray[np.int64]) -> Any:
    """``message`` (a decoded cloud or scan) with only the points ``keep``: every array field with one row per
    point is indexed (positions, colours, intensities, rays, ranges)."""
    n = len(message.points)
    changes = {f.name: value[keep] for f in dataclasses.fields(message)
               if isinstance(value := getattr(message, f.name), np.ndarray) and value.shape[:1] == (n,)}
    return dataclasses.replace(message, **changes)


def _scan(m: laserscan.LaserScan) -> Checked:
    scalars = {"angle_min": m.angle_min, "angle_max": m.angle_max, "angle_increment": m.angle_increment,
               "range_min": m.range_min, "range_max": m.range_max, "time_increment": m.time_increment_s,
               "scan_time": m.scan_time_s}
    for name, value in scalars.items():
        if not np.isfinite(value):
            _fail(f"{name} {value:g} is not finite")
    if m.num_rays == 0:
        _fail("empty: a scan of 0 rays")
    if m.num_rays > 1 and m.angle_increment == 0:
        _fail(f"angle_increment 0 for {m.num_rays} rays")
    if m.range_max > MAX_COORDINATE_M:
        _fail(f"range_max {m.range_max:g} lies beyond {MAX_COORDINATE_M:g} m")
    _positive("range_max", m.range_max, " m")
    if m.range_min > m.range_max:
        _fail(f"range_min {m.range_min:g} m exceeds range_max {m.range_max:g} m")
    m, note = _drop_points(m)
    if not len(m.points):
        _fail(f"no valid returns among its {m.num_rays} rays (range {m.range_min:g} .. {m.range_max:g} m)")
    return Checked(m, note)


def _grid(m: occupancy.OccupancyGrid) -> Checked:
    _positive("resolution", m.resolution, " m")
    if m.width * m.height == 0:
        _fail(f"empty: a map of {m.width} x {m.height} cells")
    if max(m.width, m.height) * m.resolution > MAX_COORDINATE_M:
        _fail(f"{m.width} x {m.height} cells of {m.resolution:g} m reach beyond {MAX_COORDINATE_M:g} m")
    if m.origin is None:
        _bounded("origin", m.T_frame_origin)
        return Checked(m)
    _, note = _pose("origin ", m.origin[:3], m.origin[3:])
    return Checked(m, note)


def _pose_stamped(m: poses.PoseStamped) -> Checked:
    orientation, note = _pose("", m.position, m.orientation)
    if m.covariance is not None:
        _finite("covariance", m.covariance)
    return Checked(dataclasses.replace(m, orientation=orientation) if note else m, note)


def _pose_array(m: poses.PoseArray) -> Checked:
    if not len(m):
        _fail("empty: no poses")
    _bounded("positions", m.positions)
    orientations, note = check_quaternions("orientations", m.orientations)
    return Checked(dataclasses.replace(m, orientations=orientations) if note else m, note)


def _odometry(m: poses.Odometry) -> Checked:
    orientation, note = _pose("", m.position, m.orientation)
    for name in ("pose_covariance", "linear_velocity", "angular_velocity", "twist_covariance"):
        _finite(name, getattr(m, name))
    return Checked(dataclasses.replace(m, orientation=orientation) if note else m, note)


def _polygon(m: poses.Polygon) -> Checked:
    if not len(m.points):
        _fail("empty: no points")
    _bounded("points", m.points)
    return Checked(m)


def _camera_matrix(matrix: NDArray[np.float64]) -> str:
    """"" when a K or P can project (finite, both focal lengths positive, see the limits above), else what is
    wrong with it."""
    if not np.isfinite(matrix).all():
        return f"{_fmt(matrix)} is not finite"
    fx, fy = float(matrix[0, 0]), float(matrix[1, 1])
    if not (fx > 0 and fy > 0):
        return f"has focal lengths fx={fx:g}, fy={fy:g}"
    if np.abs(matrix).max() > MAX_INTRINSIC_PX:
        return f"{_fmt(matrix)} has an entry beyond {MAX_INTRINSIC_PX:g} pixels"
    if min(fx, fy) < MIN_FOCAL_PX:
        return f"has focal lengths fx={fx:g}, fy={fy:g}, below {MIN_FOCAL_PX:g} pixels"
    if max(fx, fy) / min(fx, fy) > MAX_PIXEL_ASPECT:
        return f"has focal lengths fx={fx:g}, fy={fy:g}, more than {MAX_PIXEL_ASPECT:g} times apart"
    return ""


def usable_projections(info: camera.CameraInfo) -> tuple[str, ...]:
    """Which of ``"K"`` and ``"P"`` of a CameraInfo can project (see :func:`check_display`)."""
    return tuple(name for name in ("K", "P") if not _camera_matrix(np.asarray(getattr(info, name), np.float64)))


def _camera_info(m: camera.CameraInfo) -> Checked:
    if m.width * m.height == 0:
        _fail(f"empty: an image of {m.width} x {m.height} pixels")
    _, _, roi_height, roi_width = m.roi
    for what, width, height in (("an image", m.width, m.height), ("a region of interest", roi_width, roi_height)):
        if max(width, height) > MAX_IMAGE_SIDE_PX:
            _fail(f"{what} of {width} x {height} pixels: larger than {MAX_IMAGE_SIDE_PX} on a side")
    bx, by = (max(int(b), 1) for b in m.binning)
    if (roi_width or m.width) // bx == 0 or (roi_height or m.height) // by == 0:
        _fail(f"binning {m.binning[0]} x {m.binning[1]} leaves no pixel of an image of {roi_width or m.width} x "
              f"{roi_height or m.height}")
    k_problem, p_problem = (_camera_matrix(np.asarray(getattr(m, name), np.float64)) for name in ("K", "P"))
    if k_problem and p_problem:
        _fail(f"K {k_problem} and P {p_problem}; a camera needs one of them with both focal lengths positive, "
              "of like size (is the camera calibrated?)")
    _finite("D", m.D)
    _finite("R", m.R)
    return Checked(m, f"K {k_problem}; the camera projects with P" if k_problem else "")


def _image(m: camera.Image) -> Checked:
    if m.width * m.height == 0:
        _fail(f"empty: an image of {m.width} x {m.height} pixels")
    if camera.shown_as(m.encoding, m.pixels.dtype, m.pixels.shape[2]) is None:
        _fail(f"encoding {m.encoding!r} cannot be shown (use {camera.SHOWN_ENCODINGS})")
    return Checked(m)


def _compressed(m: camera.CompressedImage) -> Checked:
    if not m.data:
        _fail("empty: no image bytes")
    try:
        pixels = camera.compressed_pixels(m)
    except MalformedMessageError as error:
        raise NotShownError(str(error)) from None
    height, width, channels = pixels.shape
    if width * height == 0:
        _fail(f"empty: an image of {width} x {height} pixels")
    if max(width, height) > MAX_IMAGE_SIDE_PX:
        _fail(f"an image of {width} x {height} pixels: larger than {MAX_IMAGE_SIDE_PX} on a side")
    if camera.shown_as("rgb8", pixels.dtype, channels) is None:
        _fail(f"its {channels}-channel {pixels.dtype} pixels cannot be shown (use {camera.SHOWN_ENCODINGS})")
    return Checked(m)


def _joint_trajectory(m: trajectory.JointTrajectoryMsg, name: str = "points") -> None:
    if m.positions is not None:
        _bounded(f"{name} positions", m.positions)
    if m.velocities is not None:
        _finite(f"{name} velocities", m.velocities)
    if len(m) and (np.diff(m.times_from_start_ns) < 0).any():
        row = int(np.flatnonzero(np.diff(m.times_from_start_ns) < 0)[0]) + 1
        _fail(f"{name}[{row}] time_from_start {m.times_from_start_ns[row] / 1e9:g} s comes before the point before it")


def _multi_dof(m: trajectory.MultiDOFTrajectory, name: str = "multi-DOF points") -> tuple[Any, str]:
    _bounded(f"{name} translations", m.translations.reshape(-1, 3))
    rotations, note = check_quaternions(f"{name} rotations", m.rotations)
    return (dataclasses.replace(m, rotations=rotations) if note else m), note


def _robot_state(m: trajectory.RobotStateMsg) -> tuple[Any, str]:
    _bounded("start state positions", m.positions)
    _bounded("start state translations", m.translations)
    rotations, note = check_quaternions("start state rotations", m.rotations)
    return (dataclasses.replace(m, rotations=rotations) if note else m), note


def _joint_trajectory_msg(m: trajectory.JointTrajectoryMsg) -> Checked:
    if not len(m):
        _fail("empty: no points")
    if m.positions is None:
        _fail(f"none of its {len(m)} points has positions")
    _joint_trajectory(m)
    return Checked(m)


def _multi_dof_msg(m: trajectory.MultiDOFTrajectory) -> Checked:
    if not len(m):
        _fail("empty: no points")
    checked, note = _multi_dof(m)
    return Checked(checked, note)


def _display_trajectory(m: trajectory.DisplayTrajectory) -> Checked:
    if not sum(len(t.joint) + len(t.multi_dof) for t in m.trajectories):
        _fail(f"empty: {len(m.trajectories)} trajectories without points")
    notes = []
    parts = []
    for i, t in enumerate(m.trajectories):
        _joint_trajectory(t.joint, f"trajectory[{i}] points")
        multi, note = _multi_dof(t.multi_dof, f"trajectory[{i}] multi-DOF points")
        notes.append(note)
        parts.append(dataclasses.replace(t, multi_dof=multi) if note else t)
    start, note = _robot_state(m.trajectory_start)
    notes.append(note)
    note = next((n for n in notes if n), "")
    return Checked(dataclasses.replace(m, trajectories=tuple(parts), trajectory_start=start) if note else m, note)


def _display_robot_state(m: trajectory.RobotStateMsg) -> Checked:
    state, note = _robot_state(m)
    return Checked(state, note)


CHECKS: dict[type, Callable[[Any], Checked]] = {
    pointcloud.PointCloud: _cloud,
    laserscan.LaserScan: _scan,
    occupancy.OccupancyGrid: _grid,
    poses.PoseStamped: _pose_stamped,
    poses.Path: _pose_array,
    poses.PoseArray: _pose_array,
    poses.Odometry: _odometry,
    poses.Polygon: _polygon,
    camera.CameraInfo: _camera_info,
    camera.Image: _image,
    camera.CompressedImage: _compressed,
    trajectory.JointTrajectoryMsg: _joint_trajectory_msg,
    trajectory.MultiDOFTrajectory: _multi_dof_msg,
    trajectory.DisplayTrajectory: _display_trajectory,
    trajectory.RobotStateMsg: _display_robot_state,
}
"""Decoded message class -> its check. A display type added later registers its decoded class here."""


def check_display(message: Any) -> Checked:
    """``message`` (a decoded display message) as it will be shown, with a note of what was changed.

    Raises:
        NotShownError: it cannot be shown (see the module docstring); the message names the value.
    """
    check = CHECKS.get(type(message))
    return Checked(message) if check is None else check(message)
