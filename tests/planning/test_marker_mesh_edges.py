"""A geometry table's mesh edges: every line strip's polyline (strips of one length and of mixed lengths, with
stored edges beside them) index the table's points."""

from __future__ import annotations

import numpy as np
import pytest

from apollo_blender_core.planning.markers.model import MarkerGeometries


def _polylines(counts: list[int]) -> list[tuple[int, int]]:
    edges, start = [], 0
    for n in counts:
        edges += [(start + k, start + k + 1) for k in range(n - 1)]
        start += n
    return edges


@pytest.mark.parametrize("counts", [[5, 5, 5, 5], [1, 1], [2], [4, 1, 6, 3]], ids=["equal", "single points",
                                                                                   "one", "mixed"])
def test_strip_edges_are_each_strips_polyline(counts: list[int]) -> None:
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    table = MarkerGeometries(np.zeros((int(offsets[-1]), 3), np.float32), offsets, strips=np.ones(len(counts), bool))
    edges = table.mesh_edges()
    assert edges.dtype == np.int32 and edges.shape == (sum(n - 1 for n in counts), 2)
    assert [tuple(e) for e in edges.tolist()] == _polylines(counts)


def test_stored_edges_follow_the_strips_shifted_to_their_geometry() -> None:
    # two strips of 3 points, then a line list of 4 points with 2 stored edges
    offsets = np.array([0, 3, 6, 10], np.int64)
    table = MarkerGeometries(np.zeros((10, 3), np.float32), offsets, edges=np.array([[0, 1], [2, 3]], np.int32),
                             edge_offsets=np.array([0, 0, 0, 2], np.int64), strips=np.array([True, True, False]))
    assert [tuple(e) for e in table.mesh_edges().tolist()] == [*_polylines([3, 3]), (6, 7), (8, 9)]
