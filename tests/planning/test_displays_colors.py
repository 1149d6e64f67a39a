"""Colours of displays: the automatic field of clouds and scans, colour maps over topic-wide percentile ranges,
``color_range``, and flat colours that stand out against the background."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.display_scenes import S, frames

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import color_map_linear, contrast_ratio, linear_to_srgb, srgb_to_linear
from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays
from apollo_blender_core.planning.displays.arrows import POSE_RED
from apollo_blender_core.planning.displays.lines import PATH_GREEN
from apollo_blender_core.session.decode.laserscan import LASER_SCAN_TYPE, LaserScan
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE, PointCloud
from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE, PATH_TYPE, Odometry, Path

RNG = np.random.default_rng(23)
ATOL = 3e-4  # linear colours come from the maps' tables


def cloud(points: Any, *, rgb: Any = None, alpha: Any = None, intensity: Any = None) -> PointCloud:
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    rgb, alpha, intensity = (None if a is None else np.asarray(a, dtype=np.float32) for a in (rgb, alpha, intensity))
    return PointCloud("world", 0, p, rgb, alpha, intensity, 1, p.shape[0], ())


def scan(ranges: Any, intensity: Any = None) -> LaserScan:
    r = np.asarray(ranges, dtype=np.float64)
    angles = np.linspace(-1.0, 1.0, r.size)
    points = np.stack([r * np.cos(angles), r * np.sin(angles), np.zeros_like(r)], axis=1)
    return LaserScan("world", 0, points, None if intensity is None else np.asarray(intensity, np.float32),
                     np.arange(r.size), r, -1.0, 2.0 / max(r.size - 1, 1), 0.0, 100.0, 0.0, 0.1)


def plan(messages: list[Any], msgtype: str = POINT_CLOUD2_TYPE, **kw: Any) -> Any:
    stamps, numbers = frames(10, 1.0 + len(messages))
    topic = DisplayMessages("/t", msgtype, np.arange(len(messages), dtype=np.int64) * S, messages)
    (track,) = plan_displays([topic], stamps, numbers, "world", None, 0, DisplayOptions(**kw))
    return track


def mapped(values: Any, low: float, high: float, name: str = "turbo") -> np.ndarray:
    return color_map_linear(name, (np.asarray(values, dtype=np.float64) - low) / (high - low))


def test_auto_picks_rgb_then_intensity_then_height_for_clouds() -> None:
    points = RNG.uniform(-1, 1, (200, 3))
    rgb, alpha, intensity = RNG.uniform(0, 1, (200, 3)), RNG.uniform(0, 1, 200), RNG.uniform(0, 9, 200)
    with_rgb = plan([cloud(points, rgb=rgb, intensity=intensity)])
    np.testing.assert_allclose(with_rgb.geometry.colors[:, :3], srgb_to_linear(rgb), atol=1e-6)
    assert with_rgb.geometry.color_scales == () and with_rgb.problems == []
    with_rgba = plan([cloud(points, rgb=rgb, alpha=alpha)]).geometry
    np.testing.assert_allclose(with_rgba.colors[:, 3], alpha, atol=1e-6)
    by_intensity = plan([cloud(points, intensity=intensity)]).geometry
    (scale,) = by_intensity.color_scales
    low, high = np.percentile(intensity, [2, 98])
    assert (scale.field, scale.unit, scale.color_map) == ("intensity", "", "turbo")
    assert (scale.low, scale.high) == (scale.data_low, scale.data_high) == pytest.approx((low, high))
    np.testing.assert_allclose(by_intensity.colors[:, :3], mapped(intensity, low, high), atol=ATOL)
    by_height = plan([cloud(points)]).geometry  # no colour field at all: height, never flat white
    (scale,) = by_height.color_scales
    assert (scale.field, scale.unit) == ("height", "m")
    np.testing.assert_allclose(by_height.colors[:, :3], mapped(points[:, 2], scale.low, scale.high), atol=ATOL)
    assert np.ptp(by_height.colors[:, :3], axis=0).max() > 0.5


def test_auto_picks_intensity_then_range_for_scans() -> None:
    ranges = RNG.uniform(0.5, 8.0, 271)
    with_intensity = plan([scan(ranges, RNG.uniform(100, 900, 271))], LASER_SCAN_TYPE).geometry
    assert [s.field for s in with_intensity.color_scales] == ["intensity"]
    without = plan([scan(ranges)], LASER_SCAN_TYPE).geometry  # a scan without intensities: coloured by range
    (scale,) = without.color_scales
    assert (scale.field, scale.unit) == ("range", "m")
    assert (scale.low, scale.high) == pytest.approx(tuple(np.percentile(ranges, [2, 98])))
    np.testing.assert_allclose(without.colors[:, :3], mapped(ranges, scale.low, scale.high), atol=ATOL)
    constant = plan([scan(ranges, np.zeros(271))], LASER_SCAN_TYPE).geometry  # intensities that never vary
    assert [s.field for s in constant.color_scales] == ["range"]


def test_a_missing_field_falls_back_to_the_automatic_choice_with_a_warning() -> None:
    track = plan([cloud(RNG.uniform(-1, 1, (20, 3)))], color_mode="intensity")
    assert [s.field for s in track.geometry.color_scales] == ["height"]
    assert "color_mode 'intensity' but the messages have no intensity field" in track.problems[0]
    by_range = plan([cloud([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]])], color_mode="range", color_range=(0.0, 5.0))
    np.testing.assert_allclose(by_range.geometry.colors[:, :3], mapped([5.0, 1.0], 0.0, 5.0), atol=ATOL)


def test_the_range_is_the_topic_s_percentiles_so_colours_hold_from_message_to_message() -> None:
    near = scan(RNG.uniform(1.0, 2.0, 500))
    far = scan(np.append(RNG.uniform(1.0, 9.0, 500), 1.5))  # a wider scan that also holds a 1.5 m return
    g = plan([near, far, scan([1.5])], LASER_SCAN_TYPE).geometry
    (scale,) = g.color_scales
    both = np.concatenate([near.ranges, far.ranges, [1.5]])
    assert (scale.low, scale.high) == pytest.approx(tuple(np.percentile(both, [2, 98])))
    np.testing.assert_allclose(g.colors[-2], g.colors[-1])  # 1.5 m is one colour in every message
    outliers = np.append(RNG.uniform(0.0, 1.0, 1000), [500.0, 800.0])  # two stray returns
    (scale,) = plan([cloud(np.c_[np.zeros((1002, 2)), outliers])]).geometry.color_scales
    assert scale.high < 1.0 and scale.low < 0.05  # they do not squeeze the rest into one colour
    (scale,) = plan([cloud(np.c_[np.zeros((50, 2)), np.full(50, 2.0)])]).geometry.color_scales
    assert scale.low == scale.high == 2.0  # one value: the map's middle colour
    flat_z = plan([cloud(np.c_[np.zeros((50, 2)), np.full(50, 2.0)])]).geometry.colors[0, :3]
    np.testing.assert_allclose(flat_z, color_map_linear("turbo", [0.5])[0], atol=ATOL)


def test_color_range_and_color_map_by_hand() -> None:
    z = np.linspace(-1.0, 3.0, 41)
    g = plan([cloud(np.c_[np.zeros((41, 2)), z])], color_range=(0.0, 2.0), color_map="viridis").geometry
    (scale,) = g.color_scales
    assert (scale.field, scale.unit, scale.low, scale.high, scale.color_map) == ("height", "m", 0.0, 2.0, "viridis")
    assert (scale.data_low, scale.data_high) == pytest.approx(tuple(np.percentile(z, [2, 98])))  # measured still
    np.testing.assert_allclose(g.colors[:, :3], mapped(np.clip(z, 0, 2), 0.0, 2.0, "viridis"), atol=ATOL)
    for bad, match in (({"color_range": (2.0, 1.0)}, "color_range"), ({"color_map": "jet"}, "color_map 'jet'"),
                       ({"color_percentiles": (50, 10)}, "color_percentiles"),
                       ({"flat_color": (2.0, 0.0, 0.0)}, "flat_color"), ({"color_mode": "hue"}, "color_mode 'hue'")):
        with pytest.raises(ReplayError, match=match):
            DisplayOptions(**bad)


def line_and_arrow_colours(**kw: Any) -> tuple[np.ndarray, np.ndarray]:
    path = Path("world", 0, np.array([[0.0, 0, 0], [1.0, 0, 0]]), np.tile([0.0, 0, 0, 1], (2, 1)))
    odom = Odometry("world", 0, "base", np.zeros(3), np.array([0.0, 0, 0, 1]), np.zeros((6, 6)), np.zeros(3),
                    np.zeros(3), np.zeros((6, 6)))
    lines = plan([path], PATH_TYPE, **kw).geometry.colors[0]
    arrows = plan([odom], ODOMETRY_TYPE, **kw).geometry.colors[0]
    return lines, arrows


@pytest.mark.parametrize("background", [(1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.05, 0.1, 0.2)])
def test_flat_colours_stand_out_against_the_background(background: tuple[float, float, float]) -> None:
    lines, arrows = line_and_arrow_colours(background_srgb=background)
    flat_points = plan([cloud(RNG.uniform(-1, 1, (5, 3)))], color_mode="flat",
                       background_srgb=background).geometry.colors[0]
    for rgba in (lines, arrows, flat_points):
        assert contrast_ratio(linear_to_srgb(rgba[:3]), background) >= 3.0 - 1e-3
    if background == (1.0, 1.0, 1.0):  # RViz's hues kept: the path stays green, the pose red as given
        assert np.argmax(lines[:3]) == 1 and contrast_ratio(PATH_GREEN, background) < 1.5
        np.testing.assert_allclose(arrows[:3], srgb_to_linear(POSE_RED), atol=1e-6)


def test_a_colour_given_is_kept_as_given() -> None:
    lines, arrows = line_and_arrow_colours(flat_color=(1.0, 1.0, 0.9), alpha=0.5)
    np.testing.assert_allclose(lines, [*srgb_to_linear((1.0, 1.0, 0.9)), 0.5], atol=1e-6)
    np.testing.assert_allclose(arrows, lines)


def test_real_logs_get_their_own_colours_by_default(tmp_path: Any) -> None:
    """A humanoid's coloured depth cloud keeps its rgb; a 2-D laser run without intensities is coloured by range."""
    from conftest import shared_data

    from apollo_blender_core.planning.scene_plan import plan_scene

    cloud_bag = shared_data("bags", "real_world", "jsk_watercan", "watercan.bag")
    scan_bag = shared_data("bags", "real_world", "laser_grid_run1", "run1_fixed.bag")
    (cloud_track,) = plan_scene(cloud_bag, camera="none", look="none", cache_dir=tmp_path).displays
    assert cloud_track.geometry.color_scales == ()
    mean = linear_to_srgb(cloud_track.geometry.colors[:, :3]).mean(axis=0)
    assert np.argmax(mean) == 1 and mean[1] > 0.7  # the watering can's green, as recorded
    (scan_track,) = plan_scene(scan_bag, camera="none", look="none", cache_dir=tmp_path, trails=[],
                               display_options=DisplayOptions(time_stride_s=5.0)).displays
    (scale,) = scan_track.geometry.color_scales
    assert (scale.field, scale.unit, scale.color_map) == ("range", "m", "turbo")
    assert 0.3 < scale.low < 1.5 and 6.0 < scale.high < 10.0  # the run's 2nd-98th percentile ranges
    colours = scan_track.geometry.colors[:, :3]
    assert np.ptp(colours, axis=0).max() > 0.5  # many colours, never one flat white
