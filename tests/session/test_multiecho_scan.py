"""MultiEchoLaserScan (Cartographer's backpack logs): every valid return decodes to a point along its ray, ranked
among its ray's returns; the display shows the first, the last or all of them; bad bytes are refused clearly."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from support.display_messages import STORE, cdr, multi_echo_laser_scan

from apollo_blender_core.planning.displays import DisplayMessages, DisplayOptions, plan_displays
from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.display_decoders import decode_display, decode_shown
from apollo_blender_core.session.decode.multiecho import (
    MULTI_ECHO_LASER_SCAN_TYPE,
    decode_multi_echo_laser_scan,
    select_echoes,
)

ECHOES = [[1.0, 2.5], [], [float("nan"), 3.0], [0.05, 4.0, 9.5], [2.0]]  # ray 3: 0.05 and 9.5 out of range
ANGLE_MIN, INCREMENT = -0.4, 0.2


def multi_echo(ranges: list[list[float]], intensities: list[list[float]] | None = None) -> Any:
    return multi_echo_laser_scan(ranges, intensities, angle_min=ANGLE_MIN, angle_increment=INCREMENT)


def reference(ranges: list[list[float]]) -> list[tuple[int, int, int, float]]:
    """(ray, rank among the ray's valid returns, valid returns of the ray, range) of every valid return."""
    out = []
    for ray, echoes in enumerate(ranges):
        valid = [r for r in echoes if math.isfinite(r) and 0.1 <= r <= 8.0]
        out.extend((ray, k, len(valid), r) for k, r in enumerate(valid))
    return out


@pytest.mark.parametrize("little_endian", [True, False])
def test_every_valid_return_is_a_point_along_its_ray(little_endian: bool) -> None:
    intensities = [[float(10 * ray + k) for k in range(len(r))] for ray, r in enumerate(ECHOES)]
    data = cdr(multi_echo(ECHOES, intensities), MULTI_ECHO_LASER_SCAN_TYPE, little_endian=little_endian)
    scan = decode_multi_echo_laser_scan(data)
    want = reference(ECHOES)
    assert scan.frame_id == "horizontal_laser_link" and scan.stamp_ns == 7_000_000_011 and scan.num_rays == 5
    assert scan.rays.tolist() == [w[0] for w in want]
    assert scan.echo is not None and scan.echo.tolist() == [w[1] for w in want]
    assert scan.echoes is not None and scan.echoes.tolist() == [w[2] for w in want]
    np.testing.assert_allclose(scan.ranges, [w[3] for w in want], rtol=1e-7)
    angles = ANGLE_MIN + INCREMENT * np.array([w[0] for w in want])
    expected = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1) * scan.ranges[:, None]
    np.testing.assert_allclose(scan.points, expected, atol=1e-12)
    kept_intensity = [10.0 * ray + ECHOES[ray].index(r) for ray, _, _, r in want]
    assert scan.intensity is not None and scan.intensity.tolist() == kept_intensity
    assert decode_display(MULTI_ECHO_LASER_SCAN_TYPE, data).rays.tolist() == scan.rays.tolist()


def test_first_last_and_all_echoes() -> None:
    scan = decode_multi_echo_laser_scan(cdr(multi_echo(ECHOES), MULTI_ECHO_LASER_SCAN_TYPE))
    assert scan.intensity is None
    first, last, every = (select_echoes(scan, mode) for mode in ("first", "last", "all"))
    assert first.ranges.tolist() == [1.0, 3.0, 4.0, 2.0] and first.rays.tolist() == [0, 2, 3, 4]
    assert last.ranges.tolist() == [2.5, 3.0, 4.0, 2.0]
    assert every is scan and len(every) == 5
    with pytest.raises(ValueError, match="echo 'second'"):
        select_echoes(scan, "second")


def test_the_display_shows_the_echoes_asked_for() -> None:
    data = cdr(multi_echo(ECHOES), MULTI_ECHO_LASER_SCAN_TYPE)
    checked = decode_shown(MULTI_ECHO_LASER_SCAN_TYPE, data).message
    topic = DisplayMessages("/horizontal_laser_2d", MULTI_ECHO_LASER_SCAN_TYPE, np.array([0], np.int64), [checked])
    stamps, numbers = np.array([0, 10**8], np.int64), np.array([1, 2], np.int64)

    def shown(**options: Any) -> np.ndarray:
        (track,) = plan_displays([topic], stamps, numbers, "horizontal_laser_link", None, 0, DisplayOptions(**options))
        assert track.kind == "points"
        return np.asarray(track.geometry.points, np.float64)

    assert shown().shape == (4, 3)  # first echoes by default
    assert shown(echo="all").shape == (5, 3)
    np.testing.assert_allclose(np.linalg.norm(shown(echo="last"), axis=1), [2.5, 3.0, 4.0, 2.0], rtol=1e-6)
    from apollo_blender_core.errors import ReplayError

    with pytest.raises(ReplayError, match="display echo 'both'"):
        DisplayOptions(echo="both")


def test_bad_bytes_are_refused_with_the_reason() -> None:
    data = cdr(multi_echo(ECHOES, [[1.0]] * 5), MULTI_ECHO_LASER_SCAN_TYPE)
    with pytest.raises(MalformedMessageError, match=r"intensities of 5 rays .* do not match the ranges"):
        decode_multi_echo_laser_scan(data)
    good = cdr(multi_echo(ECHOES), MULTI_ECHO_LASER_SCAN_TYPE)
    for cut in (len(good) - 3, len(good) // 2, 30):
        with pytest.raises(MalformedMessageError, match="MultiEchoLaserScan"):
            decode_multi_echo_laser_scan(good[:cut])


def test_the_type_is_in_the_typestore_the_reader_uses() -> None:
    assert "sensor_msgs/msg/MultiEchoLaserScan" in STORE.types
