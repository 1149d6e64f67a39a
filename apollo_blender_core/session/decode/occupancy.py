"""``nav_msgs/msg/OccupancyGrid`` CDR -> :class:`OccupancyGrid`.

Cells are row-major from the map origin: cell ``(row, col)`` covers ``[col, col + 1) x [row, row + 1)`` times
``resolution`` metres in the origin's frame, whose pose in the header frame is ``info.origin``. Values are
occupancy probabilities 0..100, -1 for unknown.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.model.transforms import pose_matrices
from apollo_blender_core.session.decode.cdr_cursor import CdrCursor

OCCUPANCY_GRID_TYPE = "nav_msgs/msg/OccupancyGrid"

#: the value of a cell nobody has observed
UNKNOWN = -1


@dataclass(frozen=True)
class OccupancyGrid:
    """One map.

    Attributes:
        resolution: metres per cell.
        T_frame_origin: (4, 4) the pose of cell (0, 0)'s corner in ``frame_id``.
        data: (height, width) int8, 0..100 or -1 (:data:`UNKNOWN`); row 0 is the origin's row.
        map_load_time_ns: ``info.map_load_time``.
        origin: (7,) ``info.origin`` as sent (position, xyzw), or None.
    """

    frame_id: str
    stamp_ns: int
    resolution: float
    width: int
    height: int
    T_frame_origin: NDArray[np.float64]
    data: NDArray[np.int8]
    map_load_time_ns: int
    origin: NDArray[np.float64] | None = None


def decode_occupancy_grid(data: bytes) -> OccupancyGrid:
    """Decode one OccupancyGrid CDR message.

    Raises:
        MalformedMessageError: truncated bytes, or a cell count other than ``width * height``.
    """
    cur = CdrCursor(data, OCCUPANCY_GRID_TYPE)
    frame_id, stamp_ns = cur.header()
    load_ns = cur.stamp_ns()
    (resolution,) = cur.values("f")
    width, height = cur.values("II")
    origin = cur.poses(1)[0]
    cells = cur.sequence("i1")
    if cells.size != width * height:
        cur.fail(f"{cells.size} cells for a {width} x {height} map (expected width * height = {width * height})")
    return OccupancyGrid(frame_id, stamp_ns, float(resolution), width, height,
                         pose_matrices(origin[:3], origin[3:]), cells.reshape(height, width), load_ns, origin)


DECODERS = {OCCUPANCY_GRID_TYPE: decode_occupancy_grid}
