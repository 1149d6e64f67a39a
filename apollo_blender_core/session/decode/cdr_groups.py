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


def byte_rows(datas: Sequence[bytes], group: NDArray[np.intp]) -> NDArray[np.uint8]:
    """The bytes of the messages ``group`` names (all of one length L) as a read-only ``(len(group), L)`` uint8
    matrix, one message per row."""
    members = [datas[i] for i in group.tolist()]
    return np.frombuffer(b"".join(members), dtype=np.uint8).reshape(len(members), len(members[0]))


def message_layout_rounds(
    datas: Sequence[bytes],
    group: NDArray[np.intp],
    parse_layout: Callable[[bytes], LayoutT | None],
    same_layout: Callable[[LayoutT, NDArray[np.uint8], NDArray[np.uint8]], NDArray[np.bool_]],
    singles: list[int],
) -> Iterator[tuple[LayoutT, NDArray[np.uint8], NDArray[np.intp]]]:
    """:func:`layout_rounds` of one length group of ``datas``: indices (yielded and in ``singles``) into
    ``datas``."""
    local: list[int] = []
    for layout, rows, chosen in layout_rounds(byte_rows(datas, group), parse_layout, same_layout, local):
        yield layout, rows, group[chosen]
    singles.extend(int(group[i]) for i in local)


def layout_rounds(
    block: NDArray[np.uint8],
    parse_layout: Callable[[bytes], LayoutT | None],
    same_layout: Callable[[LayoutT, NDArray[np.uint8], NDArray[np.uint8]], NDArray[np.bool_]],
    singles: list[int],
) -> Iterator[tuple[LayoutT, NDArray[np.uint8], NDArray[np.intp]]]:
    """Split messages of one length (``block`` (k, L) uint8, one per row; see :func:`length_groups` and
    :func:`byte_rows`) into runs of one byte layout each.

    Each round parses the first message left (``parse_layout(data)``, None when it cannot be read column-wise)
    and asks ``same_layout(layout, rows, first_row)`` which of the remaining ``rows (k, L)`` share its layout (the
    first row must be among them, so every round makes progress).

    Yields:
        ``(layout, rows (m, L) uint8, row indices (m,) into block)`` per layout.

    Rows to decode one by one (no layout, or past :data:`MAX_LAYOUTS_PER_LENGTH` rounds) go to ``singles``.
    """
    remaining = np.arange(block.shape[0])
    for _ in range(MAX_LAYOUTS_PER_LENGTH):
        if remaining.size == 0:
            return
        first = int(remaining[0])
        layout = parse_layout(block[first].tobytes())
        if layout is None:
            singles.append(first)
            remaining = remaining[1:]
            continue
        rows = block if remaining.size == block.shape[0] else block[remaining]
        keep = same_layout(layout, rows, block[first])
        keep[0] = True
        yield layout, rows[keep], remaining[keep]
        remaining = remaining[~keep]
    singles.extend(int(i) for i in remaining)
