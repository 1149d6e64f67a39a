"""Grouping raw CDR messages by byte length, so the JointState and TF decoders can read each group's fields as
numpy columns (messages of one publisher repeat one byte layout, and equal layouts imply equal lengths)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

#: A length group holding more distinct layouts than this is decoded message by message.
MAX_LAYOUTS_PER_LENGTH = 64


def length_groups(datas: Sequence[bytes]) -> list[NDArray[np.intp]]:
    """Indices into ``datas`` of the messages of each byte length: ascending lengths, message order within one."""
    lengths = np.fromiter(map(len, datas), dtype=np.int64, count=len(datas))
    order = np.argsort(lengths, kind="stable")
    return [group for group in np.split(order, np.flatnonzero(np.diff(lengths[order])) + 1) if group.size]


def byte_rows(datas: Sequence[bytes], group: NDArray[np.intp]) -> tuple[list[bytes], NDArray[np.uint8]]:
    """The messages ``group`` names (all of one length L) and their bytes as a read-only ``(len(group), L)`` uint8
    matrix, one message per row."""
    members = [datas[i] for i in group.tolist()]
    block = np.frombuffer(b"".join(members), dtype=np.uint8).reshape(len(members), len(members[0]))
    return members, block
