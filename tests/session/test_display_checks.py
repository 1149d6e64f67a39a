"""The display rule (``session.decode.checks``) on tiny messages of every display type: non-finite values, bad
quaternions, zero sizes, empty messages, big-endian clouds and uncalibrated cameras; and how the reading of a
session counts and reports what it skips."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.display_messages import STORE, T, cdr, header, point_cloud2
from support.display_session import display_message
from support.malformed_displays import HAS_PILLOW, MALFORMED, MESSAGES, big_endian_xyz, write_malformed_session

from apollo_blender_core.session.decode.cdr_cursor import MalformedMessageError
from apollo_blender_core.session.decode.checks import (
    MAX_COORDINATE_M,
    NotShownError,
    check_display,
    check_quaternions,
)
from apollo_blender_core.session.decode.display_decoders import decode_display, decode_shown
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE
from apollo_blender_core.session.display_reading import DisplayReading
from apollo_blender_core.session.reader import read_session

NAN = float("nan")
TYPES = {"/points": POINT_CLOUD2_TYPE, "/scan": "sensor_msgs/msg/LaserScan", "/map": "nav_msgs/msg/OccupancyGrid",
         "/plan": "nav_msgs/msg/Path", "/goal": "geometry_msgs/msg/PoseStamped",
         "/particles": "geometry_msgs/msg/PoseArray", "/odom": "nav_msgs/msg/Odometry",
         "/camera/camera_info": "sensor_msgs/msg/CameraInfo", "/camera/image_raw": "sensor_msgs/msg/Image",
         "/display_planned_path": "moveit_msgs/msg/DisplayTrajectory",
         "/footprint": "geometry_msgs/msg/PolygonStamped"}


def shown(topic: str, change: Any = None) -> Any:
    """The good message of ``topic`` changed by ``change(message)``, decoded and checked."""
    message = copy.deepcopy(display_message(topic, 0, 0))
    if change is not None:
        change(message)
    return decode_shown(TYPES[topic], cdr(message, TYPES[topic]))


def rejected(topic: str, change: Any) -> str:
    with pytest.raises(NotShownError) as info:
        shown(topic, change)
    return str(info.value)


def test_good_messages_of_every_type_pass_unchanged() -> None:
    for topic, msgtype in TYPES.items():
        data = cdr(display_message(topic, 0, 1), msgtype)
        checked = decode_shown(msgtype, data)
        assert checked.note == "", topic
        decoded = decode_display(msgtype, data)
        assert type(checked.message) is type(decoded), topic


# ----------------------------------------------------------------------------------------------------------------
# non-finite values


def test_non_finite_positions_orientations_and_covariances_are_rejected_naming_the_value() -> None:
    def goal_x(m: Any) -> None:
        m.pose.position.x = NAN

    def particle_w(m: Any) -> None:
        m.poses[3].orientation.w = float("inf")

    def odom_twist(m: Any) -> None:
        m.twist.twist.angular.z = NAN

    def odom_cov(m: Any) -> None:
        m.pose.covariance = np.full(36, NAN)

    def path_y(m: Any) -> None:
        m.poses[2].pose.position.y = -float("inf")

    assert rejected("/goal", goal_x) == "position (nan, 0.2, 0) is not finite"
    assert rejected("/particles", particle_w) == "orientations[3] (0, 0, 0, inf) is not finite"
    assert rejected("/odom", odom_twist) == "angular_velocity (0, 0, nan) is not finite"
    assert rejected("/odom", odom_cov).startswith("pose_covariance[0] (nan, nan")
    assert rejected("/plan", path_y) == "positions[2] (1, -inf, 0) is not finite"


def test_non_finite_scan_angles_ranges_and_times_are_rejected() -> None:
    for field in ("angle_min", "angle_max", "angle_increment", "range_min", "range_max", "time_increment",
                  "scan_time"):
        def change(m: Any, field: str = field) -> None:
            setattr(m, field, NAN)
        assert rejected("/scan", change) == f"{field} nan is not finite"


def test_scan_rays_with_a_non_finite_intensity_are_dropped() -> None:
    def intensities(m: Any) -> None:
        m.intensities = np.ones(20, np.float32)
        m.intensities[[3, 7]] = np.nan

    checked = shown("/scan", intensities)
    assert len(checked.message.points) == 18 and 3 not in checked.message.rays and 7 not in checked.message.rays
    assert checked.note.startswith("2 point(s) with a non-finite intensity")


def test_inf_ranges_are_no_return_not_a_fault() -> None:
    def some_inf(m: Any) -> None:
        m.ranges[:5] = np.inf

    checked = shown("/scan", some_inf)
    assert len(checked.message.points) == 15 and np.isfinite(checked.message.points).all()


def test_non_finite_map_origin_and_camera_intrinsics_are_rejected() -> None:
    def origin(m: Any) -> None:
        m.info.origin.position.z = NAN

    def camera_d(m: Any) -> None:
        m.d = np.array([0.0, NAN, 0, 0, 0])

    def camera_both(m: Any) -> None:
        m.k = np.full(9, NAN)
        m.p = np.zeros(12)

    assert rejected("/map", origin) == "origin position (-0.5, -0.4, nan) is not finite"
    assert rejected("/camera/camera_info", camera_d) == "D (0, nan, 0, 0, 0) is not finite"
    reason = rejected("/camera/camera_info", camera_both)
    assert reason.startswith("K (nan, nan, nan") and "is not finite and P has focal lengths fx=0, fy=0" in reason


def test_coordinates_beyond_the_bound_are_rejected_and_far_cloud_points_dropped() -> None:
    def far(m: Any) -> None:
        m.pose.position.y = 1e12

    assert rejected("/goal", far) == f"position (0, 1e+12, 0) lies beyond {MAX_COORDINATE_M:g} m"
    xyz = np.array([[1.0, 2, 3], [1e30, 0, 0], [4, 5, 6]], "<f4")
    fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]
    checked = decode_shown(POINT_CLOUD2_TYPE, cdr(point_cloud2(1, 3, fields, 12, 36, xyz.tobytes()),
                                                  POINT_CLOUD2_TYPE))
    np.testing.assert_array_equal(checked.message.points, [[1, 2, 3], [4, 5, 6]])
    assert checked.note == (f"1 point(s) with a non-finite intensity or a coordinate beyond {MAX_COORDINATE_M:g} m "
                            "dropped")


def test_cloud_points_with_a_non_finite_intensity_are_dropped_with_their_colour() -> None:
    rows = np.zeros(3, [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
    rows["x"] = [1, 2, 3]
    rows["intensity"] = [0.5, NAN, 2.0]
    fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1)]
    checked = decode_shown(POINT_CLOUD2_TYPE, cdr(point_cloud2(1, 3, fields, 16, 48, rows.tobytes()),
                                                  POINT_CLOUD2_TYPE))
    np.testing.assert_array_equal(checked.message.points[:, 0], [1, 3])
    np.testing.assert_array_equal(checked.message.intensity, np.array([0.5, 2.0], np.float32))


# ----------------------------------------------------------------------------------------------------------------
# quaternions


def test_quaternions_zero_or_far_from_unit_are_rejected_near_unit_normalised_with_a_note() -> None:
    def q(values: tuple[float, float, float, float]) -> Any:
        def change(m: Any) -> None:
            o = m.pose.orientation
            o.x, o.y, o.z, o.w = values
        return change

    assert rejected("/goal", q((0, 0, 0, 0))) == "orientation (0, 0, 0, 0) is zero (no rotation is given)"
    assert rejected("/goal", q((0, 0, 0.6, 0.6))) == "orientation (0, 0, 0.6, 0.6) has norm 0.848528, far from 1"
    checked = shown("/goal", q((0, 0, 0, 1.05)))
    np.testing.assert_allclose(checked.message.orientation, [0, 0, 0, 1])
    assert checked.note == "orientation (0, 0, 0, 1.05) of norm 1.05 is normalised (as RViz does)"
    unchanged = shown("/goal", q((0, 0, 0, 1.0004)))  # float32 round-off: taken as it is
    assert unchanged.note == "" and unchanged.message.orientation[3] == 1.0004


def test_check_quaternions_handles_batches() -> None:
    q = np.array([[0, 0, 0, 1.0], [0, 0, 0.0, 0.95]])
    out, note = check_quaternions("rotations", q)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), [1, 1])
    assert note == "rotations[1] (0, 0, 0, 0.95) of norm 0.95 is normalised (as RViz does)"
    with pytest.raises(NotShownError, match=r"rotations\[1\] \(0, 0, 0, 0\) is zero"):
        check_quaternions("rotations", np.array([[0, 0, 0, 1.0], [0, 0, 0, 0]]))


def test_trajectory_rotations_and_positions_follow_the_rule() -> None:
    def nan_position(m: Any) -> None:
        m.trajectory[0].joint_trajectory.points[0].positions = np.array([NAN])

    def start_nan(m: Any) -> None:
        m.trajectory_start.joint_state.position = np.array([NAN])

    assert rejected("/display_planned_path", nan_position) == "trajectory[0] points positions[0] (nan) is not finite"
    assert rejected("/display_planned_path", start_nan) == "start state positions (nan) is not finite"


# ----------------------------------------------------------------------------------------------------------------
# zero or negative sizes, empty messages


def test_zero_and_negative_resolutions_increments_and_sizes_are_rejected() -> None:
    def resolution(value: float) -> Any:
        def change(m: Any) -> None:
            m.info.resolution = value
        return change

    def increment(m: Any) -> None:
        m.angle_increment = 0.0

    def range_max(m: Any) -> None:
        m.range_max = -1.0

    def no_width(m: Any) -> None:
        m.width = 0

    assert rejected("/map", resolution(0.0)) == "resolution 0 m is not positive"
    assert rejected("/map", resolution(-0.05)).startswith("resolution -0.05")
    assert rejected("/scan", increment) == "angle_increment 0 for 20 rays"
    assert rejected("/scan", range_max) == "range_max -1 m is not positive"
    assert rejected("/camera/camera_info", no_width) == "empty: an image of 0 x 6 pixels"


def test_empty_messages_are_rejected() -> None:
    def no_ranges(m: Any) -> None:
        m.ranges = np.zeros(0, np.float32)

    def no_returns(m: Any) -> None:
        m.ranges = np.full(20, np.nan, np.float32)

    def no_poses(m: Any) -> None:
        m.poses = []

    def no_corners(m: Any) -> None:
        m.polygon.points = []

    def no_cells(m: Any) -> None:
        m.info.width, m.data = 0, np.zeros(0, np.int8)

    assert rejected("/scan", no_ranges) == "empty: a scan of 0 rays"
    assert rejected("/scan", no_returns) == "no valid returns among its 20 rays (range 0.1 .. 10 m)"
    assert rejected("/plan", no_poses) == "empty: no poses"
    assert rejected("/particles", no_poses) == "empty: no poses"
    assert rejected("/footprint", no_corners) == "empty: no points"
    assert rejected("/map", no_cells) == "empty: a map of 0 x 8 cells"
    nan_cloud = point_cloud2(1, 4, [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)], 12, 48,
                             np.full(12, np.nan, "<f4").tobytes())
    with pytest.raises(NotShownError, match=r"^no finite points among its 4$"):
        decode_shown(POINT_CLOUD2_TYPE, cdr(nan_cloud, POINT_CLOUD2_TYPE))
    empty_cloud = point_cloud2(0, 0, [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)], 12, 0, b"")
    with pytest.raises(NotShownError, match=r"^empty: a cloud of 0 x 0 points$"):
        decode_shown(POINT_CLOUD2_TYPE, cdr(empty_cloud, POINT_CLOUD2_TYPE))


def test_not_shown_is_a_malformed_message_so_every_reader_skips_it() -> None:
    assert issubclass(NotShownError, MalformedMessageError)


# ----------------------------------------------------------------------------------------------------------------
# big-endian clouds, cameras


def test_big_endian_clouds_decode_to_the_same_points_as_little_endian() -> None:
    xyz = big_endian_xyz(7)
    for order, big in ((">", True), ("<", False)):
        rows = np.zeros(7, [("x", order + "f4"), ("y", order + "f4"), ("z", order + "f4"), ("rgb", order + "u4"),
                            ("intensity", order + "u2"), ("pad", "u1", 2)])
        rows["x"], rows["y"], rows["z"] = xyz.T
        rows["rgb"] = 0x00FF8000 + np.arange(7)
        rows["intensity"] = np.arange(7) * 300
        fields = [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("rgb", 12, 6, 1), ("intensity", 16, 4, 1)]
        message = point_cloud2(1, 7, fields, 20, 140, rows.tobytes(), big_endian=big)
        for cdr_little in (True, False):
            data = bytes(STORE.serialize_cdr(message, POINT_CLOUD2_TYPE, little_endian=cdr_little))
            cloud = decode_shown(POINT_CLOUD2_TYPE, data).message
            np.testing.assert_allclose(cloud.points, xyz.astype(np.float32), rtol=0, atol=0)
            np.testing.assert_array_equal(cloud.intensity, np.arange(7) * 300)
            np.testing.assert_allclose(cloud.rgb[:, :2], np.tile([1.0, 128 / 255], (7, 1)), rtol=1e-6)
            np.testing.assert_allclose(cloud.rgb[:, 2], np.arange(7) / 255, rtol=1e-6)


def test_camera_info_with_k_unset_projects_with_p_and_says_so() -> None:
    def k_zero(m: Any) -> None:
        m.k = np.zeros(9)

    checked = shown("/camera/camera_info", k_zero)
    assert checked.note == "K has focal lengths fx=0, fy=0; the camera projects with P"

    def both_zero(m: Any) -> None:
        m.k, m.p = np.zeros(9), np.zeros(12)

    assert rejected("/camera/camera_info", both_zero).startswith(
        "K has focal lengths fx=0, fy=0 and P has focal lengths fx=0, fy=0; a camera needs one of them")


def test_unknown_classes_pass() -> None:
    assert check_display("text").message == "text"


# ----------------------------------------------------------------------------------------------------------------
# reading a session: one line per topic, counts, info checks every message


def test_reading_skips_each_malformed_topic_with_one_line_naming_count_and_first_reason(tmp_path: Path) -> None:
    session = read_session(write_malformed_session(tmp_path / "bad.mcap"), displays=DisplayReading())
    for topic, (msgtype, _, reason) in MALFORMED.items():
        lines = [p for p in session.problems if p.startswith(topic + ":")]
        assert lines == [f"{topic}: {MESSAGES} of {MESSAGES} {msgtype} message(s) read are skipped, not shown "
                         f"(first: {lines[0].split('(first: ', 1)[1]}"], topic
        assert reason in lines[0], (topic, lines[0])
        messages = session.displays[topic]
        assert (messages.received, messages.checked, messages.skipped, len(messages.messages)) == (5, 5, 5, 0)
        assert reason in messages.skip_reason
    assert [p for p in session.problems if p.startswith("/near_unit_goal:")] == [
        "/near_unit_goal: orientation (0, 0, 0, 0.98) of norm 0.98 is normalised (as RViz does); 5 of 5 message(s) "
        "read needed it"]
    for good in ("/points", "/scan", "/big_endian_points", "/echoes", "/k_unset/camera_info", "/near_unit_goal",
                 *(["/k_unset/image_compressed"] if HAS_PILLOW else [])):
        assert len(session.displays[good].messages) == MESSAGES and session.displays[good].skipped == 0, good


def test_first_only_reading_checks_every_message_and_keeps_the_first_shown(tmp_path: Path) -> None:
    path = tmp_path / "mixed.mcap"
    from apollo_blender_core.session import SessionWriter

    good = display_message("/goal", 0, 0)
    bad = copy.deepcopy(good)
    bad.pose.position.x = NAN
    with SessionWriter(path) as writer:
        channel = writer.add_topic("/goal", TYPES["/goal"],
                                   msgdef=STORE.generate_msgdef(TYPES["/goal"], ros_version=2)[0])
        for i, message in enumerate([bad, good, bad, good, bad]):
            message.header = header(i, 0, "odom")
            writer.write(channel, cdr(message, TYPES["/goal"]), (i + 1) * 1_000_000_000)
    session = read_session(path, displays=DisplayReading(first_only=True))
    goal = session.displays["/goal"]
    assert (goal.received, goal.checked, goal.skipped, len(goal.messages)) == (5, 5, 3, 1)
    assert goal.messages[0].stamp_ns == 1_000_000_000 and goal.log_times_ns.tolist() == [2_000_000_000]
    assert session.problems == ["/goal: 3 of 5 geometry_msgs/msg/PoseStamped message(s) read are skipped, not shown "
                                "(first: position (nan, 0.2, 0) is not finite)"]


def test_info_reports_checked_and_skipped_counts(tmp_path: Path, capsys: Any) -> None:
    from apollo_blender_core.cli import main

    path = write_malformed_session(tmp_path / "bad.mcap")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "  display   /bad/goal_nan  5 messages (all checked, 5 skipped), " in out
    assert ("  problem   /bad/goal_nan: 5 of 5 geometry_msgs/msg/PoseStamped message(s) read are skipped, not shown "
            "(first: position (nan, 0.2, 0) is not finite)") in out
    assert "  display   /points  5 messages (all checked), " in out
    for topic in MALFORMED:
        assert f"problem   {topic}: 5 of 5 " in out, topic


def test_types_match_the_session_builder() -> None:
    from support.display_session import DISPLAY_TOPICS

    assert DISPLAY_TOPICS == TYPES
    assert T["geometry_msgs/msg/PoseStamped"] is not None


def test_wild_values_are_judged_without_numpy_warnings() -> None:
    import warnings

    def infinite_angle(m: Any) -> None:
        m.angle_min = float("inf")

    def huge_quaternion(m: Any) -> None:
        m.pose.orientation.x = 1e300

    def huge_joint(m: Any) -> None:
        m.trajectory[0].joint_trajectory.points[0].positions = np.array([1e30])

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert rejected("/scan", infinite_angle) == "angle_min inf is not finite"
        assert rejected("/goal", huge_quaternion) == "orientation (1e+300, 0, 0, 1) has norm inf, far from 1"
        assert rejected("/display_planned_path", huge_joint) == (
            f"trajectory[0] points positions[0] (1e+30) lies beyond {MAX_COORDINATE_M:g} m")


def test_images_of_encodings_no_display_shows_are_rejected() -> None:
    def yuv(m: Any) -> None:
        m.encoding, m.step = "yuv422", 16
        m.data = np.zeros(6 * 16, np.uint8)

    def depth(m: Any) -> None:
        m.encoding, m.step = "32FC1", 32
        m.data = np.frombuffer(np.full(48, np.nan, "<f4").tobytes(), np.uint8).copy()  # all holes: still an image

    assert rejected("/camera/image_raw", yuv) == ("encoding 'yuv422' cannot be shown (use rgb8, bgr8, mono8, mono16 "
                                                  "or a single-channel depth image)")
    assert shown("/camera/image_raw", depth).message.encoding == "32FC1"


def test_compressed_images_are_shown_only_when_their_bytes_decompress_to_pixels_a_display_shows() -> None:
    from apollo_blender_core.session.decode.camera import CompressedImage

    def image(data: bytes) -> CompressedImage:
        return CompressedImage("camera", 0, "png", data)

    if not HAS_PILLOW:
        with pytest.raises(NotShownError, match=r"needs Pillow \(pip install pillow\)"):
            check_display(image(b"\x89PNG"))
        return
    import io

    from PIL import Image as PILImage

    def png(pixels: np.ndarray, mode: str | None = None) -> bytes:
        out = io.BytesIO()
        PILImage.fromarray(pixels, mode).save(out, format="PNG")
        return out.getvalue()

    good = image(png(np.random.default_rng(0).integers(0, 256, (40, 60, 3), np.uint8)))
    assert check_display(good).message is good
    cut = good.data[: len(good.data) // 2]  # inside the pixel data
    with pytest.raises(NotShownError, match=rf"^CompressedImage \('png'\) bytes of {len(cut)} do not decompress: "):
        check_display(image(cut))
    with pytest.raises(NotShownError, match=r"^CompressedImage \('png'\) bytes of 9 are not an image file Pillow "):
        check_display(image(b"not a png"))
    with pytest.raises(NotShownError, match="its 2-channel uint8 pixels cannot be shown"):
        check_display(image(png(np.zeros((6, 8, 2), np.uint8), "LA")))


def test_multi_echo_scans_follow_the_scan_rule() -> None:
    from support.display_messages import multi_echo_laser_scan

    multi = "sensor_msgs/msg/MultiEchoLaserScan"

    def rejected_echo(message: Any) -> str:
        with pytest.raises(NotShownError) as info:
            decode_shown(multi, cdr(message, multi))
        return str(info.value)

    good = multi_echo_laser_scan([[1.0, 2.0], [3.0], [1.5, 2.5, 4.0]], [[1.0, 2.0], [np.nan], [1.0, 1.0, 1.0]])
    checked = decode_shown(multi, cdr(good, multi))
    assert len(checked.message.points) == 5 and checked.note.startswith("1 point(s) with a non-finite intensity")
    nan_angle = copy.deepcopy(good)
    nan_angle.angle_min = NAN
    assert rejected_echo(nan_angle) == "angle_min nan is not finite"
    assert rejected_echo(multi_echo_laser_scan([[1.0], [2.0]], angle_increment=0.0)) == "angle_increment 0 for 2 rays"
    assert rejected_echo(multi_echo_laser_scan([])) == "empty: a scan of 0 rays"
    assert rejected_echo(multi_echo_laser_scan([[20.0], [np.nan, 30.0]])).startswith(
        "no valid returns among its 2 rays")
