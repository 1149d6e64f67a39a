"""geometry_msgs and nav_msgs poses CDR -> numpy: ``PoseStamped``, ``PoseWithCovarianceStamped``, ``PoseArray``,
``nav_msgs/Path``, ``nav_msgs/Odometry`` and ``PolygonStamped``.

Orientations are xyzw quaternions as sent; the ``T_*`` properties turn them into (4, 4) transforms, treating a zero
quaternion (an unset orientation) as the identity. A Path's poses are drawn in the Path's own frame, as RViz does;
each pose's header stamp is kept, its frame id is not.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.model.transforms import pose_matrices
from apollo_blender_core.session.decode.cdr_cursor import CdrCursor

POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
POSE_WITH_COVARIANCE_STAMPED_TYPE = "geometry_msgs/msg/PoseWithCovarianceStamped"
POSE_ARRAY_TYPE = "geometry_msgs/msg/PoseArray"
PATH_TYPE = "nav_msgs/msg/Path"
ODOMETRY_TYPE = "nav_msgs/msg/Odometry"
POLYGON_STAMPED_TYPE = "geometry_msgs/msg/PolygonStamped"


@dataclass(frozen=True)
class PoseStamped:
    """One pose: ``position`` (3,) metres and ``orientation`` (4,) xyzw in ``frame_id``; ``covariance`` (6, 6)
    over (x, y, z, rot x, rot y, rot z) for PoseWithCovarianceStamped, else None."""

    frame_id: str
    stamp_ns: int
    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    covariance: NDArray[np.float64] | None = None

    @property
    def T_frame_pose(self) -> NDArray[np.float64]:
        """(4, 4)."""
        return pose_matrices(self.position, self.orientation)


@dataclass(frozen=True)
class PoseArray:
    """Poses in ``frame_id``: ``positions`` (n, 3) metres, ``orientations`` (n, 4) xyzw."""

    frame_id: str
    stamp_ns: int
    positions: NDArray[np.float64]
    orientations: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @property
    def T_frame_poses(self) -> NDArray[np.float64]:
        """(n, 4, 4)."""
        return pose_matrices(self.positions, self.orientations)


@dataclass(frozen=True)
class Path(PoseArray):
    """A :class:`PoseArray` with each pose's header stamp, ``stamps_ns`` (n,) int64."""

    stamps_ns: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass(frozen=True)
class Odometry:
    """The pose of ``child_frame_id`` in ``frame_id`` and its velocity (in the child frame, as nav_msgs defines).

    Attributes:
        position: (3,) metres; ``orientation``: (4,) xyzw; ``pose_covariance``: (6, 6).
        linear_velocity: (3,) m/s; ``angular_velocity``: (3,) rad/s; ``twist_covariance``: (6, 6).
    """

    frame_id: str
    stamp_ns: int
    child_frame_id: str
    position: NDArray[np.float64]
    orientation: NDArray[np.float64]
    pose_covariance: NDArray[np.float64]
    linear_velocity: NDArray[np.float64]
    angular_velocity: NDArray[np.float64]
    twist_covariance: NDArray[np.float64]

    @property
    def T_frame_child(self) -> NDArray[np.float64]:
        """(4, 4)."""
        return pose_matrices(self.position, self.orientation)


@dataclass(frozen=True)
class Polygon:
    """A closed polygon's corners, ``points`` (n, 3) float64 metres in ``frame_id`` (sent as float32)."""

    frame_id: str
    stamp_ns: int
    points: NDArray[np.float64]


def decode_pose_stamped(data: bytes) -> PoseStamped:
    """Decode one ``geometry_msgs/PoseStamped`` CDR message (raises MalformedMessageError on bad bytes)."""
    cur = CdrCursor(data, POSE_STAMPED_TYPE)
    frame_id, stamp_ns = cur.header()
    pose = cur.poses(1)[0]
    return PoseStamped(frame_id, stamp_ns, pose[:3], pose[3:])


def decode_pose_with_covariance_stamped(data: bytes) -> PoseStamped:
    """Decode one ``geometry_msgs/PoseWithCovarianceStamped`` (``/initialpose``, ``/amcl_pose``) CDR message."""
    cur = CdrCursor(data, POSE_WITH_COVARIANCE_STAMPED_TYPE)
    frame_id, stamp_ns = cur.header()
    pose = cur.poses(1)[0]
    return PoseStamped(frame_id, stamp_ns, pose[:3], pose[3:], cur.array("f8", 36).reshape(6, 6))


def decode_pose_array(data: bytes) -> PoseArray:
    """Decode one ``geometry_msgs/PoseArray`` CDR message."""
    cur = CdrCursor(data, POSE_ARRAY_TYPE)
    frame_id, stamp_ns = cur.header()
    poses = cur.poses(cur.count(56))
    return PoseArray(frame_id, stamp_ns, poses[:, :3], poses[:, 3:])


def decode_path(data: bytes) -> Path:
    """Decode one ``nav_msgs/Path`` CDR message: one pass over the poses' headers, then every pose in one gather."""
    cur = CdrCursor(data, PATH_TYPE)
    frame_id, stamp_ns = cur.header()
    n = cur.count(64)
    stamps = np.empty(n, np.int64)
    starts = np.empty(n, np.intp)
    for i in range(n):
        stamps[i] = cur.stamp_ns()
        cur.take(cur.count(1), 1)  # the pose's frame id
        starts[i] = cur.take(56, 8)
    columns = (starts[:, None] + np.arange(56)).ravel()
    raw = np.frombuffer(data, np.uint8)[columns]
    poses = raw.view(np.dtype("f8").newbyteorder(cur.order)).astype(np.float64).reshape(n, 7)
    return Path(frame_id, stamp_ns, poses[:, :3], poses[:, 3:], stamps)


def decode_odometry(data: bytes) -> Odometry:
    """Decode one ``nav_msgs/Odometry`` CDR message."""
    cur = CdrCursor(data, ODOMETRY_TYPE)
    frame_id, stamp_ns = cur.header()
    child = cur.string().lstrip("/")
    pose = cur.poses(1)[0]
    pose_covariance = cur.array("f8", 36).reshape(6, 6)
    twist = cur.array("f8", 6)
    return Odometry(frame_id, stamp_ns, child, pose[:3], pose[3:], pose_covariance, twist[:3], twist[3:],
                    cur.array("f8", 36).reshape(6, 6))


def decode_polygon_stamped(data: bytes) -> Polygon:
    """Decode one ``geometry_msgs/PolygonStamped`` CDR message."""
    cur = CdrCursor(data, POLYGON_STAMPED_TYPE)
    frame_id, stamp_ns = cur.header()
    return Polygon(frame_id, stamp_ns, cur.sequence("f4", 3).astype(np.float64))


DECODERS = {
    POSE_STAMPED_TYPE: decode_pose_stamped,
    POSE_WITH_COVARIANCE_STAMPED_TYPE: decode_pose_with_covariance_stamped,
    POSE_ARRAY_TYPE: decode_pose_array,
    PATH_TYPE: decode_path,
    ODOMETRY_TYPE: decode_odometry,
    POLYGON_STAMPED_TYPE: decode_polygon_stamped,
}
