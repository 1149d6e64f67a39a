"""Every display decoder by message type: :data:`DISPLAY_DECODERS` maps a ROS 2 type name to the function that
turns one CDR message of it into its numpy dataclass (point clouds, scans, maps, poses, camera messages, planned
trajectories); :func:`decode_shown` also applies the display rule of :mod:`.checks` (replay, ``info`` and live
decode through it)."""

from __future__ import annotations

from collections.abc import Callable

from apollo_blender_core.session.decode import camera, laserscan, multiecho, occupancy, pointcloud, poses, trajectory
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.checks import Checked, check_display, take_points

SCAN_TYPES = frozenset({laserscan.LASER_SCAN_TYPE, multiecho.MULTI_ECHO_LASER_SCAN_TYPE})
"""The scan types (decoded into ``laserscan.LaserScan``)."""

DISPLAY_DECODERS: dict[str, Callable[[bytes], object]] = {
    **pointcloud.DECODERS,
    **laserscan.DECODERS,
    **multiecho.DECODERS,
    **occupancy.DECODERS,
    **poses.DECODERS,
    **camera.DECODERS,
    **trajectory.DECODERS,
}


def decode_display(msgtype: str, data: bytes) -> object:
    """Decode one CDR message of a display type.

    Raises:
        MalformedMessageError: ``msgtype`` has no display decoder, or the bytes are not a valid message of it.
    """
    decoder = DISPLAY_DECODERS.get(msgtype)
    if decoder is None:
        raise MalformedMessageError(f"no display decoder for {msgtype!r}; known: {sorted(DISPLAY_DECODERS)}")
    return decoder(data)


def decode_shown(msgtype: str, data: bytes, max_points: int = 0) -> Checked:
    """Decode one CDR message of a display type and check it with :func:`~.checks.check_display`: the message as
    it will be shown and the note of what the check changed.

    Args:
        max_points: keep at most this many points of a cloud or scan, evenly spaced through it (0: all).

    Raises:
        MalformedMessageError: the bytes do not decode (see :func:`decode_display`), or, as its subclass
            :class:`~.checks.NotShownError`, the message cannot be shown.
    """
    if msgtype == pointcloud.POINT_CLOUD2_TYPE:
        message: object = pointcloud.decode_point_cloud2(data, max_points)
    else:
        message = decode_display(msgtype, data)
        count = len(getattr(message, "points", ()))
        if max_points and msgtype in SCAN_TYPES and count > max_points:
            message = take_points(message, pointcloud.evenly_spaced(count, max_points))
    return check_display(message)
