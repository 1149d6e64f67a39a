"""When a message that arrives at some log time is first shown (pure numpy), the one rule every planner keeps.

A replay frame ``k`` shows the source log time ``stamps_ns[k]``. A message that arrives at log time ``t`` is shown
from the first frame whose time is ``>= t``, with one exception: the first frame also shows what arrives before the
second one. A log's topics start within microseconds of each other (the map, the first scan and the static TF a
moment after the first joint state that opened the replay), and a first frame without them would show a scene that
was never there.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def arrival_stamps(frame_stamps_ns: ArrayLike) -> NDArray[np.int64]:
    """(F,) the latest log time whose arrivals each frame shows: the frame's own time, and for the first frame
    (with more than one) 1 ns before the second frame's."""
    stamps = np.array(frame_stamps_ns, dtype=np.int64).reshape(-1)
    if stamps.size > 1:
        stamps[0] = max(int(stamps[0]), int(stamps[1]) - 1)
    return stamps


def first_frames(frame_stamps_ns: ArrayLike, log_times_ns: ArrayLike) -> NDArray[np.int64]:
    """(n,) the index of the first frame that shows what arrives at each of ``log_times_ns`` (F: none does)."""
    first: NDArray[np.int64] = np.searchsorted(arrival_stamps(frame_stamps_ns),
                                               np.asarray(log_times_ns, dtype=np.int64), side="left").astype(np.int64)
    return first
