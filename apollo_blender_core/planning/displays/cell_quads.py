"""A picture (a map's cells, a camera image) as coloured quads, one per run of equal cells in a row (pure).

Workbench shows colours per vertex or face corner, not image textures, in the colour mode that also shows
per-point colours; a textured plane is therefore also drawn as quads carrying their cells' colour. Runs of equal
cells in a row become one quad (an occupancy grid is mostly long runs of free or unknown cells), and fully
transparent cells none. A picture whose runs exceed a budget is first averaged over blocks of ``k x k`` cells
(the smallest ``k`` that fits), so the quads stay within the budget whatever the picture; the texture that Cycles
and EEVEE show keeps every cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

MAX_QUADS = 250_000
"""Quads one picture becomes at most (a million vertices)."""


@dataclass(frozen=True)
class CellQuads:
    """Quads in texture coordinates: ``u`` (n, 2) their first and last u, ``v`` (n, 2) their first and last v (0..1,
    row 0 of the picture at v = 0), ``rgba`` (n, 4) uint8 their colour (the picture's bytes)."""

    u: NDArray[np.float64]
    v: NDArray[np.float64]
    rgba: NDArray[np.uint8]

    def __len__(self) -> int:
        return int(self.rgba.shape[0])


def _block_mean(rgba: NDArray[np.uint8], k: int) -> NDArray[np.uint8]:
    """``rgba`` (rows, columns, 4) averaged over ``k x k`` blocks (the far edges' partial blocks padded with their
    last row and column)."""
    if k == 1:
        return rgba
    rows, columns = rgba.shape[:2]
    r, c = -(-rows // k), -(-columns // k)
    padded = np.pad(rgba, ((0, r * k - rows), (0, c * k - columns), (0, 0)), mode="edge")
    blocks = padded.reshape(r, k, c, k, 4).astype(np.float32).mean(axis=(1, 3))
    out: NDArray[np.uint8] = np.rint(blocks).astype(np.uint8)
    return out


def _runs(rgba: NDArray[np.uint8]) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """``(row, first, stop)`` of every run of equal RGBA within a row, in row-major order."""
    rows, columns = rgba.shape[:2]
    packed = np.ascontiguousarray(rgba).view(np.uint32).reshape(rows, columns)
    starts = np.ones((rows, columns), dtype=bool)
    starts[:, 1:] = packed[:, 1:] != packed[:, :-1]
    flat = np.flatnonzero(starts)
    row, first = flat // columns, flat % columns
    following = np.append(flat[1:], rows * columns)
    stop = np.minimum(following - row * columns, columns)
    return row, first, stop


def cell_quads(rgba: NDArray[np.uint8], max_quads: int = MAX_QUADS) -> CellQuads:
    """The quads of a picture ``rgba`` (rows, columns, 4) uint8, row 0 at the bottom (see the module's docstring)."""
    picture = np.asarray(rgba, dtype=np.uint8)
    if picture.ndim != 3 or picture.shape[2] != 4:
        raise ValueError(f"a picture must be (rows, columns, 4) uint8, got shape {picture.shape}")
    rows, columns = picture.shape[:2]
    k = 1
    while True:
        coarse = _block_mean(picture, k)
        row, first, stop = _runs(coarse)
        if len(row) <= max_quads or k >= max(rows, columns):
            break
        # runs shrink about as fast as the cells: jump near the factor that fits, then step
        k = max(k + 1, int(np.sqrt(len(row) * k * k / max_quads)))
    colors = coarse[row, first]
    opaque = colors[:, 3] > 0
    row, first, stop, colors = row[opaque], first[opaque], stop[opaque], colors[opaque]
    u = np.stack([first * k, np.minimum(stop * k, columns)], axis=1) / columns
    v = np.stack([row * k, np.minimum((row + 1) * k, rows)], axis=1) / rows
    return CellQuads(u.astype(np.float64), v.astype(np.float64), np.ascontiguousarray(colors))
