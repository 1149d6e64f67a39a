"""A picture as coloured quads: runs of equal cells per row, transparent cells left out, a budget kept by averaging
blocks of cells, and the quads tiling exactly the opaque cells."""

from __future__ import annotations

import numpy as np
import pytest

from apollo_blender_core.planning.displays.cell_quads import CellQuads, cell_quads


def _opaque(rows: int, columns: int, value: int = 255) -> np.ndarray:
    picture = np.full((rows, columns, 4), value, np.uint8)
    picture[..., 3] = 255
    return picture


def covered(quads: CellQuads, rows: int, columns: int) -> np.ndarray:
    """How many quads cover each cell (rows, columns)."""
    count = np.zeros((rows, columns), int)
    for (u0, u1), (v0, v1) in zip(quads.u, quads.v, strict=True):
        count[round(v0 * rows):round(v1 * rows), round(u0 * columns):round(u1 * columns)] += 1
    return count


def test_runs_of_equal_cells_become_one_quad_each() -> None:
    picture = _opaque(3, 5, 0)
    picture[1, 2] = (255, 0, 0, 255)
    quads = cell_quads(picture)
    assert len(quads) == 5  # row 0, row 1 split in three, row 2
    assert quads.rgba.tolist()[1:4] == [[0, 0, 0, 255], [255, 0, 0, 255], [0, 0, 0, 255]]
    np.testing.assert_allclose(quads.u[2], [0.4, 0.6])
    np.testing.assert_allclose(quads.v[2], [1 / 3, 2 / 3])
    assert (covered(quads, 3, 5) == 1).all()


def test_transparent_cells_have_no_quad() -> None:
    picture = _opaque(4, 4)
    picture[1:3, 1:3, 3] = 0
    quads = cell_quads(picture)
    count = covered(quads, 4, 4)
    assert (count[1:3, 1:3] == 0).all() and count.sum() == 12
    assert (quads.rgba[:, 3] == 255).all()


def test_a_picture_over_the_budget_is_averaged_over_blocks_and_still_covers_every_cell() -> None:
    rng = np.random.default_rng(0)
    picture = rng.integers(0, 256, (30, 41, 4), dtype=np.uint8)
    picture[..., 3] = 255
    quads = cell_quads(picture, max_quads=200)
    assert 0 < len(quads) <= 200
    assert (covered(quads, 30, 41) == 1).all()
    # a uniform picture's block mean is the picture's colour
    flat = cell_quads(_opaque(30, 41, 77), max_quads=1)
    assert len(flat) <= 30 and (flat.rgba[:, :3] == 77).all()


def test_a_picture_must_be_rgba_bytes() -> None:
    with pytest.raises(ValueError, match=r"\(rows, columns, 4\)"):
        cell_quads(np.zeros((3, 3, 3), np.uint8))
