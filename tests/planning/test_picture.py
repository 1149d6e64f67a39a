"""The picture's camera model (pure): metres per pixel at a depth, projection to pixels, sizes with units, and the
display sizes a planned scene measures from its camera."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from support.display_session import write_display_session

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.transforms import matrix_to_quaternion_wxyz
from apollo_blender_core.planning.displays import ArrowSet, DisplayOptions, PointSet, PolylineSet
from apollo_blender_core.planning.displays.sizes import measured_sizes
from apollo_blender_core.planning.picture import (
    FIGURE_RESOLUTION,
    PictureCamera,
    Size,
    parse_size,
    plan_picture_camera,
)
from apollo_blender_core.planning.scene_camera import sizing_boxes
from apollo_blender_core.planning.scene_geometry import CameraPlacement
from apollo_blender_core.planning.scene_plan import plan_scene


def looking_down_minus_z(resolution: tuple[int, int] = (1920, 1080), lens_mm: float = 50.0) -> PictureCamera:
    """A camera at the origin looking down -z, image x along world x and image y along world y."""
    R = np.eye(3)
    placement = CameraPlacement(np.zeros(3), R, matrix_to_quaternion_wxyz(R), 10.0, 1.0, 0.01, 1000.0)
    return PictureCamera(placement, resolution, lens_mm, 36.0)


@pytest.mark.parametrize(("depth", "lens_mm", "width"), [(10.0, 50.0, 1920), (2.5, 35.0, 640), (80.0, 50.0, 3840)])
def test_a_size_in_pixels_spans_that_many_pixels_at_its_depth(depth: float, lens_mm: float, width: int) -> None:
    camera = looking_down_minus_z((width, width * 9 // 16), lens_mm)
    # a pixel at depth d spans d * sensor / (focal * width) metres (sensor fit AUTO: the width holds the sensor)
    expected = depth * 36.0 / (lens_mm * width)
    np.testing.assert_allclose(camera.metres_per_pixel(depth), expected, rtol=1e-12)
    box = np.array([[-0.1, -0.1, -depth - 0.01], [0.1, 0.1, -depth + 0.01]])
    size = camera.size_m(Size(3.0, "px"), box)
    ends = np.array([[0.0, 0.0, -depth], [size, 0.0, -depth]])
    pixels = camera.pixels(ends)
    np.testing.assert_allclose(pixels[1, 0] - pixels[0, 0], 3.0, rtol=1e-3)
    np.testing.assert_allclose(pixels[0], [width / 2, width * 9 // 16 / 2], atol=1e-9)  # the view's centre
    assert camera.size_m(Size(0.02, "m"), box) == 0.02  # metres stay metres


def test_a_display_is_sized_at_its_centre_never_nearer_than_its_nearest_corner() -> None:
    camera = looking_down_minus_z()
    assert camera.box_depth([[-1, -1, -12], [1, 1, -8]]) == pytest.approx(10.0)
    # a floor from 1 m to 50 m in front: its centre, 25.5 m
    assert camera.box_depth([[-5, -5, -50], [5, 5, -1]]) == pytest.approx(25.5)
    # a box behind the camera gets the near clip's size, not a negative one
    assert camera.box_depth([[-1, -1, 1], [1, 1, 2]]) == pytest.approx(0.01)


@pytest.mark.parametrize(("text", "expected"), [
    ("3px", Size(3.0, "px")), (" 2.5 PX ", Size(2.5, "px")), ("0.02m", Size(0.02, "m")), ("0.02", Size(0.02, "m")),
    (0.05, Size(0.05, "m")), ("1e-2m", Size(0.01, "m")), (".5px", Size(0.5, "px")),
])
def test_sizes_take_a_unit_and_a_bare_number_is_metres(text: Any, expected: Size) -> None:
    assert parse_size(text) == expected


@pytest.mark.parametrize(("text", "says"), [
    ("3 furlongs", "unknown unit 'furlongs'"), ("3mm", "unknown unit 'mm'"), ("px", "give a size such as 3px"),
    ("-3px", "positive"), ("0px", "positive"), ("0", "positive"), ("nan", "give a size"), ("3px5", "give a size"),
])
def test_bad_sizes_are_errors_that_say_how_to_write_one(text: str, says: str) -> None:
    with pytest.raises(ReplayError, match=r"--point-size") as caught:
        parse_size(text)
    assert says in str(caught.value)


def test_pixel_sizes_turn_into_metres_and_metre_sizes_stay() -> None:
    camera = looking_down_minus_z()
    box = np.array([[-1, -1, -21], [1, 1, -19]])
    mpp = float(camera.metres_per_pixel(20.0))
    sizes = measured_sizes(DisplayOptions(), camera, box)
    d = DisplayOptions()
    assert sizes["point_size_m"] == pytest.approx(d.point_size_px * mpp)
    assert sizes["line_width_m"] == pytest.approx(d.line_width_px * mpp)
    assert sizes["arrow_scale"] * 1.3 == pytest.approx(d.arrow_length_px * mpp)
    fixed = measured_sizes(DisplayOptions(point_size_m=0.05, line_width_m=0.1, arrow_scale=0.5), camera, box)
    assert fixed == {}


def test_a_camera_planned_for_points_sees_them_inside_its_margin() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform([-40, -5, 0], [40, 5, 2], (500, 3))
    camera = plan_picture_camera(points, (640, 360), margin=0.1)
    pixels = camera.pixels(points)
    width, height = camera.resolution
    # the margin is a share of the half picture measured from the centre, on the tightest side
    inner = np.abs(pixels - [width / 2, height / 2]) / [width / 2, height / 2]
    assert inner.max() == pytest.approx(0.8, abs=1e-6)
    assert np.all(camera.depths(points) > 0)


@pytest.fixture(scope="module")
def display_plans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    path = write_display_session(tmp_path_factory.mktemp("sizes") / "displays.mcap")
    return {
        "default": plan_scene(path, look="none"),
        "draft": plan_scene(path, look="none", resolution=(640, 360)),
        "metres": plan_scene(path, look="none", display_options=DisplayOptions(point_size_m=0.02, line_width_m=0.05,
                                                                               arrow_scale=0.4)),
        "none": plan_scene(path, camera="none", look="none"),
    }


def test_every_display_is_sized_in_pixels_at_its_own_distance(display_plans: dict[str, Any]) -> None:
    plan = display_plans["default"]
    camera = plan.picture
    assert camera is not None and camera.resolution == FIGURE_RESOLUTION
    boxes = sizing_boxes(plan.displays, plan.framing.frame_numbers)
    d = DisplayOptions()
    seen = set()
    for track in plan.displays:
        g = track.geometry
        if not isinstance(g, (PointSet, PolylineSet, ArrowSet)):
            continue
        mpp = float(camera.metres_per_pixel(camera.box_depth(boxes[track.topic])))
        if isinstance(g, PointSet):
            assert 2 * g.radius_m == pytest.approx(d.point_size_px * mpp, rel=1e-9), track.topic
        elif isinstance(g, PolylineSet):
            assert 2 * g.radius_m == pytest.approx(d.line_width_px * mpp, rel=1e-9), track.topic
        else:  # an odometry trail is measured on its arrows before they are spaced: a slightly longer trail
            rel = 0.1 if track.topic == "/odom" else 1e-9
            assert g.length_m == pytest.approx(d.arrow_length_px * mpp, rel=rel), track.topic
        seen.add(type(g))
    assert seen == {PointSet, PolylineSet, ArrowSet}


def test_sizes_are_a_share_of_the_picture_so_a_draft_agrees(display_plans: dict[str, Any]) -> None:
    full, draft = display_plans["default"], display_plans["draft"]
    for a, b in zip(full.displays, draft.displays, strict=True):
        if isinstance(a.geometry, PointSet):
            # the same picture at a third of the width: pixel sizes count the draft's pixels, three times larger
            assert b.geometry.radius_m == pytest.approx(3 * a.geometry.radius_m, rel=0.02)


def test_sizes_in_metres_are_kept_and_a_scene_without_camera_still_measures_them(
        display_plans: dict[str, Any]) -> None:
    for track in display_plans["metres"].displays:
        g = track.geometry
        if isinstance(g, PointSet):
            assert g.radius_m == pytest.approx(0.01)
        elif isinstance(g, PolylineSet):
            assert g.radius_m == pytest.approx(0.025)
        elif isinstance(g, ArrowSet):
            assert g.length_m == pytest.approx(0.4 * 1.3)
    none = display_plans["none"]
    assert none.picture is None
    radii = {t.topic: t.geometry.radius_m for t in none.displays if isinstance(t.geometry, PointSet)}
    assert radii == {t.topic: t.geometry.radius_m for t in display_plans["default"].displays
                     if isinstance(t.geometry, PointSet)}


def test_the_odometry_trail_is_spaced_by_the_measured_arrow_length(display_plans: dict[str, Any]) -> None:
    (odom,) = [t.geometry for t in display_plans["default"].displays if t.topic == "/odom"]
    assert odom.counts.size >= 1
    steps = np.linalg.norm(np.diff(odom.T_world_arrow[:, :3, 3], axis=0), axis=1)
    assert np.all(steps >= odom.length_m - 1e-9)
    assert not math.isclose(odom.length_m, 1.3)  # measured in pixels, not RViz's 1.3 m
