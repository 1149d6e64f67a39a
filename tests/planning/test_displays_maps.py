"""Map displays (OccupancyGrid): plane corners and cell colours against a cell-by-cell reference, TF at the header
stamp, replacement at each message's frame, identical maps merged, the version bound."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_messages import cdr, occupancy_grid, reference_matrices
from support.display_scenes import S, T_world, frames, moving_lookup

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays
from apollo_blender_core.planning.displays.maps import MapGeometry, cell_colors, keep_versions
from apollo_blender_core.session.decode.display_decoders import decode_display
from apollo_blender_core.session.decode.occupancy import OCCUPANCY_GRID_TYPE, OccupancyGrid

RNG = np.random.default_rng(5)


def grid(cells: Any, *, frame: str = "base", stamp_ns: int = 0, resolution: float = 0.05,
         origin: Any = (1.0, -2.0, 0.1, 0.0, 0.0, 0.3826834, 0.9238795)) -> OccupancyGrid:
    data = np.asarray(cells, dtype=np.int8)
    T = reference_matrices(np.asarray(origin, dtype=np.float64))
    return OccupancyGrid(frame, stamp_ns, resolution, data.shape[1], data.shape[0], T, data, 0)


def plan(grids: list[OccupancyGrid], log_s: list[float], name: str = "/map", fixed: str = "world",
         **options: Any) -> Any:
    stamps, numbers = frames(10, 3.0)
    messages = DisplayMessages(name, OCCUPANCY_GRID_TYPE, np.array([round(t * S) for t in log_s], np.int64), grids)
    (track,) = plan_displays([messages], stamps, numbers, fixed, moving_lookup, 0, DisplayOptions(**options))
    return track


def reference_color(value: int, scheme: str) -> tuple[int, int, int, int]:
    """RViz's palettes, written out value by value."""
    if value == -1:
        return (0x70, 0x89, 0x86, 255)
    if scheme == "map":
        grey = 255 - (255 * value) // 100
        return (grey, grey, grey, 255)
    if value == 0:
        return (0, 0, 0, 0)
    if value == 99:
        return (0, 255, 255, 255)
    if value == 100:
        return (255, 0, 255, 255)
    red = (255 * value) // 100
    return (red, 0, 255 - red, 255)


@pytest.mark.parametrize("scheme", ["map", "costmap"])
def test_cell_colours_match_rvizs_palette_cell_by_cell(scheme: str) -> None:
    cells = RNG.integers(-1, 101, (7, 9))
    track = plan([grid(cells)], [0.25], map_color_scheme=scheme)
    (version,) = track.geometry.versions
    for row in range(7):
        for col in range(9):
            assert tuple(version.rgba[row, col]) == reference_color(int(cells[row, col]), scheme)
    assert track.geometry.scheme == scheme


def test_palette_edges_illegal_values_and_alpha() -> None:
    colors = cell_colors(np.array([[101, 127, -128, -2, 50]], np.int8), "map", alpha=0.5)
    assert colors[0, :2].tolist() == [[0, 255, 0, 128]] * 2
    assert colors[0, 2].tolist() == [255, 0, 0, 128] and colors[0, 3].tolist() == [255, 255, 0, 128]
    assert colors[0, 4].tolist() == [128, 128, 128, 128]
    assert cell_colors(np.array([[0]], np.int8), "costmap", alpha=0.5)[0, 0, 3] == 0
    assert cell_colors(np.array([[7]], np.int8), "raw")[0, 0].tolist() == [7, 7, 7, 255]
    with pytest.raises(ReplayError, match="color scheme 'jet'"):
        plan([grid([[0]])], [0.1], map_color_scheme="jet")


def test_auto_scheme_is_costmap_for_costmap_topics() -> None:
    assert plan([grid([[0]])], [0.1], name="/local_costmap/costmap").geometry.scheme == "costmap"
    assert plan([grid([[0]])], [0.1], name="/map").geometry.scheme == "map"


def test_plane_corners_follow_the_origin_and_tf_at_the_header_stamp() -> None:
    cells = np.zeros((4, 6), np.int8)
    stamp = round(0.8 * S)
    track = plan([grid(cells, stamp_ns=stamp, resolution=0.25)], [1.3])
    (version,) = track.geometry.versions
    T_origin = reference_matrices(np.array([1.0, -2.0, 0.1, 0.0, 0.0, 0.3826834, 0.9238795]))
    T = T_world("base", stamp) @ T_origin
    expected = [(T @ np.array([x, y, 0.0, 1.0]))[:3] for x, y in ((0, 0), (1.5, 0), (1.5, 1.0), (0, 1.0))]
    np.testing.assert_allclose(version.corners_world, expected, atol=1e-9)
    # cell (row 1, col 2) is at texture row 1 (bottom-up) and its centre at (2.5, 1.5) cells from the origin
    centre = T @ np.array([2.5 * 0.25, 1.5 * 0.25, 0.0, 1.0])
    u, v = (2.5 / 6, 1.5 / 4)
    c = version.corners_world
    np.testing.assert_allclose(c[0] + u * (c[1] - c[0]) + v * (c[3] - c[0]), centre[:3], atol=1e-9)


def test_each_map_replaces_the_one_before_at_its_frame() -> None:
    a, b, c = (grid(np.full((2, 2), v)) for v in (0, 50, 100))
    track = plan([b, a, c], [1.0, 0.25, 2.02])  # out of log-time order on purpose
    spans = [(v.start_frame, v.end_frame, int(v.rgba[0, 0, 0])) for v in track.geometry.versions]
    # frames are 1 + 10 t: 0.25 s -> frame 4 (t = 0.3), 1.0 s -> 11, 2.02 s -> 22 (t = 2.1), shown to the end
    assert spans[0][:2] == (4, 11) and spans[1][:2] == (11, 22) and spans[2][0] == 22
    assert spans[2][1] >= 2**31 - 1
    assert [s[2] for s in spans] == [255, 128, 0]


def test_identical_maps_are_one_version_and_versions_are_bounded() -> None:
    same = [grid(np.full((3, 3), 20), frame="world") for _ in range(3)]
    track = plan(same, [0.1, 0.5, 0.9])
    assert len(track.geometry.versions) == 1 and track.geometry.versions[0].start_frame == 2
    changing = [grid(np.full((3, 3), k)) for k in range(20)]
    track = plan(changing, [0.1 * k + 0.05 for k in range(20)], max_versions=4)
    versions = track.geometry.versions
    assert len(versions) == 4 and any("20 different maps; 4" in p for p in track.problems)
    assert [v.end_frame for v in versions[:-1]] == [v.start_frame for v in versions[1:]]  # no gaps
    index, first, stop = keep_versions(np.arange(5), np.arange(1, 6), np.zeros(5, bool), 2)
    assert index.tolist() == [0, 4] and first.tolist() == [0, 4] and stop.tolist() == [4, 5]


def test_unresolved_frames_are_skipped_and_reported() -> None:
    track = plan([grid([[0]], frame="nowhere"), grid([[100]], frame="world")], [0.1, 0.2])
    assert track.counts.skipped_unresolved == 1 and len(track.geometry.versions) == 1
    assert any("nowhere" in p for p in track.problems)
    assert isinstance(track.geometry, MapGeometry)


def test_a_decoded_message_plans_like_the_dataclass() -> None:
    cells = np.array([-1, 0, 100, 50, 0, -1])
    decoded = decode_display(OCCUPANCY_GRID_TYPE, cdr(occupancy_grid(3, 2, cells, np.array([1, 2, 0, 0, 0, 0, 1.0])),
                                                      OCCUPANCY_GRID_TYPE))
    track = plan([decoded], [0.5], fixed="map")
    (version,) = track.geometry.versions
    np.testing.assert_allclose(version.corners_world[2], [1.15, 2.1, 0.0], atol=1e-6)
    assert version.rgba.shape == (2, 3, 4) and tuple(version.rgba[1, 0]) == reference_color(50, "map")
