"""``sensor_msgs/msg/LaserScan`` CDR -> :class:`LaserScan`: the valid rays as points in the scan's frame.

Ray ``i`` points at ``angle_min + i * angle_increment`` in the frame's xy plane. A range that is not finite or lies
outside ``[range_min, range_max]`` means no return and is dropped (with its intensity), as RViz's LaserScan display
does. Each ray is placed from the one header pose: the per-ray time ``i * time_increment`` is kept as ``rays`` and
``time_increment_s`` for a caller that wants to move rays with a moving frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.session.decode.cdr_cursor import CdrCursor

LASER_SCAN_TYPE = "sensor_msgs/msg/LaserScan"


@dataclass(frozen=True)
class LaserScan:
    """The valid returns of one scan.

    Attributes:
        points: (n, 3) float64 metres in ``frame_id`` (z = 0).
        intensity: (n,) float32 per kept ray, or None when the scan has no intensities.
        rays: (n,) int64, the index of each kept ray in the scan.
        ranges: (n,) float64 metres of each kept ray.
        time_increment_s: seconds between two rays; ``scan_time_s``: seconds between two scans.
        angle_max: the last ray's angle as sent; ``num_rays``: rays in the scan, kept or not.
        echo, echoes: for a multi-echo scan (:mod:`.multiecho`), (n,) int16: the rank of each return among the valid
            returns of its ray (0: the first) and how many valid returns its ray has; None for a single-echo scan.
    """

    frame_id: str
    stamp_ns: int
    points: NDArray[np.float64]
    intensity: NDArray[np.float32] | None
    rays: NDArray[np.int64]
    ranges: NDArray[np.float64]
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    time_increment_s: float
    scan_time_s: float
    angle_max: float = 0.0
    num_rays: int = 0
    echo: NDArray[np.int16] | None = None
    echoes: NDArray[np.int16] | None = None

    def __len__(self) -> int:
        return int(self.points.shape[0])


@dataclass(frozen=True)
class ScanGeometry:
    """The fields of a scan message between its header and its ranges."""

    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float


def read_scan_head(cur: CdrCursor) -> tuple[str, int, ScanGeometry]:
    """The header (frame, stamp ns) and the angles, times and range limits of a LaserScan or MultiEchoLaserScan."""
    frame_id, stamp_ns = cur.header()
    return frame_id, stamp_ns, ScanGeometry(*(float(v) for v in cur.values("7f")))


def valid_returns(ranges: NDArray[np.float64], geometry: ScanGeometry) -> NDArray[np.bool_]:
    """Which ``ranges`` are returns: finite and within ``range_min..range_max`` (RViz's rule)."""
    keep: NDArray[np.bool_] = (ranges >= geometry.range_min) & (ranges <= geometry.range_max)  # false for NaN
    if not math.isfinite(geometry.range_min) or not math.isfinite(geometry.range_max):
        keep &= np.isfinite(ranges)
    return keep


def scan_of_returns(frame_id: str, stamp_ns: int, geometry: ScanGeometry, num_rays: int, rays: NDArray[np.int64],
                    ranges: NDArray[np.float64], intensity: NDArray[np.float32] | None, *,
                    echo: NDArray[np.int16] | None = None, echoes: NDArray[np.int16] | None = None) -> LaserScan:
    """A :class:`LaserScan` of the returns ``ranges`` along the rays ``rays`` (indices into the ``num_rays``)."""
    directions, _ = _ray_directions(geometry.angle_min, geometry.angle_increment, num_rays)
    points = directions.take(rays, axis=0) * ranges[:, None]
    return LaserScan(frame_id, stamp_ns, points, intensity, rays, ranges, geometry.angle_min,
                     geometry.angle_increment, geometry.range_min, geometry.range_max, geometry.time_increment,
                     geometry.scan_time, geometry.angle_max, num_rays, echo, echoes)


def decode_laser_scan(data: bytes) -> LaserScan:
    """Decode one LaserScan CDR message.

    Raises:
        MalformedMessageError: truncated bytes, or intensities present but not one per range.
    """
    cur = CdrCursor(data, LASER_SCAN_TYPE)
    frame_id, stamp_ns, geometry = read_scan_head(cur)
    ranges = cur.sequence("f4", as_type="f8")
    intensities = cur.sequence("f4")
    if intensities.size and intensities.size != ranges.size:
        cur.fail(f"{ranges.size} ranges but {intensities.size} intensities (expected one per range, or none)")
    keep = valid_returns(ranges, geometry)
    if keep.all():  # every ray: no copies
        directions, every_ray = _ray_directions(geometry.angle_min, geometry.angle_increment, ranges.size)
        return LaserScan(frame_id, stamp_ns, directions * ranges[:, None], intensities if intensities.size else None,
                         every_ray, ranges, geometry.angle_min, geometry.angle_increment, geometry.range_min,
                         geometry.range_max, geometry.time_increment, geometry.scan_time, geometry.angle_max,
                         int(ranges.size))
    rays = np.flatnonzero(keep)
    return scan_of_returns(frame_id, stamp_ns, geometry, int(ranges.size), rays, ranges.take(rays),
                           intensities.take(rays) if intensities.size else None)


@lru_cache(maxsize=32)
def _ray_directions(angle_min: float, increment: float, n: int) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The unit vector of each of ``n`` rays, (n, 3) with z = 0, and the ray indices (read-only: shared by every
    scan of this geometry)."""
    rays = np.arange(n, dtype=np.int64)
    with np.errstate(invalid="ignore", over="ignore"):  # non-finite angles: the display rule rejects the scan
        angles = angle_min + rays * float(increment)
        directions = np.stack([np.cos(angles), np.sin(angles), np.zeros(n)], axis=-1)
    directions.flags.writeable = rays.flags.writeable = False
    return directions, rays


DECODERS = {LASER_SCAN_TYPE: decode_laser_scan}
