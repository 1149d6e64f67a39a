"""``sensor_msgs/msg/MultiEchoLaserScan`` CDR -> :class:`~.laserscan.LaserScan` (Cartographer's backpack logs).

Each ray holds any number of returns (``sensor_msgs/LaserEcho``, a ``float32[]``), the same geometry and the same
validity rule as a LaserScan (:func:`~.laserscan.valid_returns`). Every valid return becomes a point, tagged with its
rank among its ray's valid returns (``echo``, 0 = the first) and their number (``echoes``), so that the display can
show the first, the last or all of them (``DisplayOptions.echo``: :func:`select_echoes`) without decoding again.

CDR layout after the header and the seven ``float32`` of a LaserScan: ``sequence<LaserEcho> ranges`` then
``sequence<LaserEcho> intensities`` (empty, or one echo list per ray with one intensity per range).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.session.decode.cdr_cursor import CdrCursor
from apollo_blender_core.session.decode.checks import take_points
from apollo_blender_core.session.decode.laserscan import LaserScan, read_scan_head, scan_of_returns, valid_returns

MULTI_ECHO_LASER_SCAN_TYPE = "sensor_msgs/msg/MultiEchoLaserScan"
ECHO_MODES = ("first", "last", "all")


def _echo_lists(cur: CdrCursor) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """A ``sequence<LaserEcho>``: every value in one array and the number of values of each ray."""
    n_rays = cur.count(4)
    values, counts = [], np.zeros(n_rays, np.int64)
    for ray in range(n_rays):
        echoes = cur.sequence("f4")
        values.append(echoes)
        counts[ray] = echoes.size
    return (np.concatenate(values) if values else np.zeros(0, np.float32)), counts


def decode_multi_echo_laser_scan(data: bytes) -> LaserScan:
    """Decode one MultiEchoLaserScan CDR message into its valid returns, every echo of every ray.

    Raises:
        MalformedMessageError: truncated bytes, or intensities present but not one per range.
    """
    cur = CdrCursor(data, MULTI_ECHO_LASER_SCAN_TYPE)
    frame_id, stamp_ns, geometry = read_scan_head(cur)
    ranges, per_ray = _echo_lists(cur)
    intensities, intensities_per_ray = _echo_lists(cur)
    if intensities_per_ray.size and not np.array_equal(intensities_per_ray, per_ray):
        cur.fail(f"intensities of {intensities_per_ray.size} rays ({int(intensities_per_ray.sum())} values) do not "
                 f"match the ranges of {per_ray.size} rays ({int(per_ray.sum())} values); expected one intensity "
                 "per range, or none")
    values = ranges.astype(np.float64)
    rays_of_values = np.repeat(np.arange(per_ray.size, dtype=np.int64), per_ray)
    keep = valid_returns(values, geometry)
    kept = np.flatnonzero(keep)
    rays = rays_of_values[kept]
    valid_per_ray = np.bincount(rays, minlength=per_ray.size)
    first_of_ray = np.cumsum(valid_per_ray) - valid_per_ray  # kept returns stay in ray order, echoes in order
    echo = (np.arange(kept.size) - first_of_ray[rays]).astype(np.int16)
    return scan_of_returns(frame_id, stamp_ns, geometry, int(per_ray.size), rays, values[kept],
                           intensities[kept] if intensities_per_ray.size else None, echo=echo,
                           echoes=valid_per_ray[rays].astype(np.int16))


def select_echoes(scan: LaserScan, mode: str) -> LaserScan:
    """``scan`` with the returns ``mode`` asks for: ``"first"`` (each ray's first valid return), ``"last"`` (its
    last) or ``"all"``; a single-echo scan is returned as it is.

    Raises:
        ValueError: an unknown ``mode``.
    """
    if mode not in ECHO_MODES:
        raise ValueError(f"echo {mode!r}: use one of {', '.join(ECHO_MODES)}")
    if scan.echo is None or scan.echoes is None or mode == "all":
        return scan
    chosen = scan.echo == 0 if mode == "first" else scan.echo == scan.echoes - 1
    selected: LaserScan = take_points(scan, np.flatnonzero(chosen))
    return selected


DECODERS = {MULTI_ECHO_LASER_SCAN_TYPE: decode_multi_echo_laser_scan}
