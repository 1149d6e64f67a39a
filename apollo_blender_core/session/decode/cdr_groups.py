"""Grouping raw CDR messages by byte length, so the JointState and TF decoders can read each group's fields as
numpy columns (messages of one publisher repeat one byte layout, and equal layouts imply equal lengths)."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

LayoutT = TypeVar("LayoutT")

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


def layout_rounds(
    datas: Sequence[bytes],
    group: NDArray[np.intp],
    parse_layout: Callable[[bytes], LayoutT | None],
    same_layout: Callable[[LayoutT, NDArray[np.uint8], NDArray[np.uint8]], NDArray[np.bool_]],
    singles: list[int],
) -> Iterator[tuple[LayoutT, NDArray[np.uint8], NDArray[np.intp]]]:
    """Split one length group (:func:`length_groups`) into runs of one byte layout each.

    Each round parses the first message left (``parse_layout(data)``, None when it cannot be read column-wise)
    and asks ``same_layout(layout, rows, first_row)`` which of the remaining ``rows (k, L)`` share its layout (the
    first row must be among them, so every round makes progress).

    Yields:
        ``(layout, rows (m, L) uint8, indices (m,) into datas)`` per layout.

    Messages to decode one by one (no layout, or past :data:`MAX_LAYOUTS_PER_LENGTH` rounds) go to ``singles``.
    """
    members, block = byte_rows(datas, group)
    remaining = np.arange(len(members))
    for _ in range(MAX_LAYOUTS_PER_LENGTH):
        if remaining.size == 0:
            return
        first = int(remaining[0])
        layout = parse_layout(members[first])
        if layout is None:
            singles.append(int(group[first]))
            remaining = remaining[1:]
            continue
        rows = block if remaining.size == block.shape[0] else block[remaining]
        keep = same_layout(layout, rows, block[first])
        keep[0] = True
        yield layout, rows[keep], group[remaining[keep]]
        remaining = remaining[~keep]
    singles.extend(int(i) for i in group[remaining])
