"""Camera framing and light placement maths (pure)."""

from __future__ import annotations

import numpy as np
import pytest

from apollo_blender_core.errors import RenderError
from apollo_blender_core.model.transforms import quaternion_wxyz_to_matrix
from apollo_blender_core.planning.scene_geometry import (
    LIGHTING_PRESETS,
    frame_points,
    lens_tangents,
    light_placements,
    look_rotation,
    project_points,
    view_direction,
)

RNG = np.random.default_rng(11)


def test_view_direction_and_look_rotation() -> None:
    np.testing.assert_allclose(view_direction(0, 0), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(view_direction(90, 90), [0, 0, 1], atol=1e-12)
    R = look_rotation(view_direction(-50, 20))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert R[2, 0] == pytest.approx(0.0, abs=1e-12)  # image right stays horizontal
    assert R[2, 1] > 0  # image up points up
    straight_down = look_rotation([0, 0, 1])
    np.testing.assert_allclose(straight_down.T @ straight_down, np.eye(3), atol=1e-12)
    with pytest.raises(RenderError, match="non-zero 3-vector"):
        look_rotation([0, 0, 0])


def test_lens_tangents_follow_blender_sensor_fit_auto() -> None:
    tx, ty = lens_tangents(50, 36, 1600, 1000)
    assert tx == pytest.approx(0.36) and ty == pytest.approx(0.36 * 1000 / 1600)
    tx, ty = lens_tangents(50, 36, 1000, 1600)
    assert ty == pytest.approx(0.36) and tx == pytest.approx(0.36 * 1000 / 1600)
    with pytest.raises(RenderError, match="bad camera"):
        lens_tangents(0, 36, 10, 10)


@pytest.mark.parametrize("azimuth", [-50.0, 30.0, 160.0])
def test_frame_points_fits_exactly_with_margin(azimuth: float) -> None:
    points = RNG.normal(size=(200, 3)) * [1.0, 0.3, 0.6] + [2.0, -1.0, 0.5]
    tx, ty = lens_tangents(50, 36, 1280, 800)
    margin = 0.1
    placement = frame_points(points, view_direction(azimuth, 25), tan_half_x=tx, tan_half_y=ty, margin=margin)
    uv = project_points(points, placement, tx, ty)
    limit = 1.0 - 2.0 * margin
    assert np.all(np.abs(uv) <= limit + 1e-9)
    # tight: one axis touches the limit on both sides (the shift centres the points)
    touching = [np.isclose(uv[:, a].max(), limit) and np.isclose(uv[:, a].min(), -limit) for a in (0, 1)]
    assert any(touching), (uv.min(0), uv.max(0))
    np.testing.assert_allclose(quaternion_wxyz_to_matrix(placement.rotation_wxyz), placement.rotation,
                               atol=1e-12)
    assert 0 < placement.clip_start < placement.clip_end


def test_frame_points_errors() -> None:
    with pytest.raises(RenderError, match="nothing to frame"):
        frame_points(np.zeros((0, 3)), [1, 0, 0], tan_half_x=0.3, tan_half_y=0.2)
    with pytest.raises(RenderError, match="margin"):
        frame_points(np.zeros((2, 3)), [1, 0, 0], tan_half_x=0.3, tan_half_y=0.2, margin=0.6)


def test_lights_aim_at_the_subject_and_scale_with_it() -> None:
    centre = np.array([1.0, 2.0, 0.5])
    for preset in LIGHTING_PRESETS:
        small = light_placements(preset, centre, 1.0)
        large = light_placements(preset, centre, 2.0)
        for (spec, location, q, power, _), (_, location2, _, power2, _) in zip(small, large, strict=True):
            R = quaternion_wxyz_to_matrix(q)
            if spec.kind != "SUN":
                to_centre = (centre - location) / np.linalg.norm(centre - location)
                np.testing.assert_allclose(-R[:, 2], to_centre, atol=1e-12)
                assert np.linalg.norm(location2 - centre) == pytest.approx(2 * np.linalg.norm(location - centre))
                assert power2 == pytest.approx(4 * power)
    with pytest.raises(RenderError, match="unknown lighting preset 'disco'"):
        light_placements("disco", centre, 1.0)
