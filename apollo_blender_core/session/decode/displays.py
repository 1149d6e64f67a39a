"""Every display decoder by message type: :data:`DISPLAY_DECODERS` maps a ROS 2 type name to the function that
turns one CDR message of it into its numpy dataclass (point clouds, scans, maps, poses, camera messages, planned
trajectories)."""

from __future__ import annotations

from collections.abc import Callable

from apollo_blender_core.session.decode import camera, laserscan, occupancy, pointcloud, poses, trajectory
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError

DISPLAY_DECODERS: dict[str, Callable[[bytes], object]] = {
    **pointcloud.DECODERS,
    **laserscan.DECODERS,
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
