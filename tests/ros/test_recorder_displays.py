"""The recorder records the world-display types for real: a publisher process on an isolated loopback domain sends
a latched map (before the recorder starts), scans, a path, odometry, poses, a footprint, camera info, a planned
joint trajectory, images and a point cloud; the session is read back with the mcap library, rosbags and the
display decoders, message by message against what the publisher built."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
pytest.importorskip("nav_msgs.msg", reason="needs nav_msgs and trajectory_msgs (requirements/ros.txt)")
pytest.importorskip("trajectory_msgs.msg", reason="needs nav_msgs and trajectory_msgs (requirements/ros.txt)")

from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg
from test_recorder_node import TYPESTORE, Recording, fresh_domain_env, mcap_counts, record

from apollo_blender_core.session.decode.display_decoders import decode_display
from apollo_blender_ros.testing.synthetic_displays import DISPLAY_STREAMS, display_message

LIGHT_RATE_HZ, HEAVY_RATE_HZ, DURATION_S = 20, 10, 2
LIGHT = [kind for kind, (_, heavy) in DISPLAY_STREAMS.items() if not heavy]
HEAVY = [kind for kind, (_, heavy) in DISPLAY_STREAMS.items() if heavy]
TOPIC_KIND = {topic: kind for kind, (topic, _) in DISPLAY_STREAMS.items()}
NAMED_HEAVY = ["cloud", "image"]  # heavy_topics names these; the compressed image stays unnamed


def traffic() -> list[str]:
    streams = [f"{kind}={HEAVY_RATE_HZ if kind in HEAVY else LIGHT_RATE_HZ}" for kind in DISPLAY_STREAMS]
    return ["--duration", str(DURATION_S), "--joint-rate", "0", "--marker-array-rate", "0",
            *[arg for stream in streams for arg in ("--display", stream)]]


def topics(kinds: list[str]) -> list[str]:
    return [DISPLAY_STREAMS[kind][0] for kind in kinds]


def run(tmp: Path, *params: str, recorded_heavy: list[str]) -> Recording:
    from conftest import ROS_ENV

    env = fresh_domain_env({**os.environ, **ROS_ENV})
    skipped = topics([kind for kind in HEAVY if kind not in recorded_heavy])
    unawaited = [arg for topic in skipped for arg in ("--unawaited", topic)]
    return record(tmp, env, [*traffic(), *unawaited], "robot_description_topic:=''", *params, traffic_first=True,
                  unrecorded=skipped)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Recording]:
    yield run(tmp_path_factory.mktemp("displays_default"), recorded_heavy=[])


@pytest.fixture(scope="module")
def heavy_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Recording]:
    named = ",".join(topics(NAMED_HEAVY))
    yield run(tmp_path_factory.mktemp("displays_heavy"), f"heavy_topics:=[{named}]", recorded_heavy=NAMED_HEAVY)


def test_default_parameters_record_every_light_display_and_no_cloud_or_image(default_run: Recording) -> None:
    assert default_run.returncode == 0, default_run.log_text[-3000:]
    counts, _ = mcap_counts(default_run.out)
    assert dict(counts) == {topic: default_run.sent[topic] for topic in topics(LIGHT)}
    assert counts["/map"] == 1, "the latched map, published before the recorder started"
    assert counts["/scan"] == LIGHT_RATE_HZ * DURATION_S
    assert all(default_run.sent[topic] == HEAVY_RATE_HZ * DURATION_S for topic in topics(HEAVY)), default_run.sent
    assert "/map [nav_msgs/msg/OccupancyGrid] qos reliable/transient_local" in default_run.log_text


def test_named_heavy_topics_are_recorded_too(heavy_run: Recording) -> None:
    assert heavy_run.returncode == 0, heavy_run.log_text[-3000:]
    counts, _ = mcap_counts(heavy_run.out)
    assert dict(counts) == {topic: heavy_run.sent[topic] for topic in topics(LIGHT + NAMED_HEAVY)}
    assert counts["/camera/depth/points"] == HEAVY_RATE_HZ * DURATION_S
    assert "/camera/image_raw/compressed" not in counts
    assert "lost: 0 messages" in heavy_run.log_text


def test_the_session_holds_each_types_definition(heavy_run: Recording) -> None:
    with heavy_run.out.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    assert summary is not None
    schemas = {summary.channels[c].topic: summary.schemas[summary.channels[c].schema_id] for c in summary.channels}
    for topic, schema in schemas.items():
        assert schema.encoding == "ros2msg" and schema.name == DISPLAY_TYPE[TOPIC_KIND[topic]]
        assert schema.name in get_types_from_msg(schema.data.decode(), schema.name), topic
    with AnyReader([heavy_run.out], default_typestore=TYPESTORE) as reader:
        for conn in reader.connections:  # rosbags decodes the first message of each topic from the session alone
            _, _, raw = next(iter(reader.messages(connections=[conn])))
            assert reader.deserialize(raw, conn.msgtype) is not None


@pytest.mark.parametrize("recording", ["default_run", "heavy_run"])
def test_every_recorded_message_decodes_back_to_what_was_sent(recording: str, request: pytest.FixtureRequest) -> None:
    rec: Recording = request.getfixturevalue(recording)
    index: dict[str, int] = {}
    with rec.out.open("rb") as handle:
        for schema, channel, message in make_reader(handle).iter_messages(log_time_order=False):
            kind = TOPIC_KIND[channel.topic]
            i = index[channel.topic] = index.get(channel.topic, -1) + 1
            decoded = decode_display(schema.name, message.data)
            sent = display_message(kind, i)
            assert decoded.frame_id == sent.header.frame_id, channel.topic  # type: ignore[attr-defined]
            stamp = sent.header.stamp
            assert decoded.stamp_ns == stamp.sec * 1_000_000_000 + stamp.nanosec  # type: ignore[attr-defined]
            SAME[kind](decoded, sent)
    assert index == {topic: n - 1 for topic, n in mcap_counts(rec.out)[0].items()}


DISPLAY_TYPE = {"map": "nav_msgs/msg/OccupancyGrid", "scan": "sensor_msgs/msg/LaserScan", "path": "nav_msgs/msg/Path",
                "odom": "nav_msgs/msg/Odometry", "pose": "geometry_msgs/msg/PoseStamped",
                "poses": "geometry_msgs/msg/PoseArray", "polygon": "geometry_msgs/msg/PolygonStamped",
                "camera_info": "sensor_msgs/msg/CameraInfo", "trajectory": "trajectory_msgs/msg/JointTrajectory",
                "image": "sensor_msgs/msg/Image", "compressed_image": "sensor_msgs/msg/CompressedImage",
                "cloud": "sensor_msgs/msg/PointCloud2"}


def xyz(p: Any) -> list[float]:
    return [p.x, p.y, p.z]


def xyzw(q: Any) -> list[float]:
    return [q.x, q.y, q.z, q.w]


def same_map(d: Any, m: Any) -> None:
    assert (d.width, d.height, d.resolution) == (m.info.width, m.info.height, pytest.approx(m.info.resolution))
    np.testing.assert_array_equal(d.data, np.array(m.data, np.int8).reshape(m.info.height, m.info.width))
    np.testing.assert_allclose(d.T_frame_origin[:3, 3], xyz(m.info.origin.position))


def same_scan(d: Any, m: Any) -> None:
    assert len(d) == len(m.ranges)  # every ray is within range_min..range_max
    np.testing.assert_array_equal(d.ranges, np.array(m.ranges, np.float32))
    np.testing.assert_array_equal(d.intensity, np.array(m.intensities, np.float32))
    assert d.angle_increment == pytest.approx(m.angle_increment)


def same_poses(d: Any, m: Any) -> None:
    poses = [getattr(p, "pose", p) for p in m.poses]
    np.testing.assert_allclose(d.positions, [xyz(p.position) for p in poses])
    np.testing.assert_allclose(d.orientations, [xyzw(p.orientation) for p in poses])


def same_odometry(d: Any, m: Any) -> None:
    assert d.child_frame_id == m.child_frame_id
    np.testing.assert_allclose(d.position, xyz(m.pose.pose.position))
    np.testing.assert_allclose(d.pose_covariance.ravel(), m.pose.covariance)
    np.testing.assert_allclose(d.linear_velocity, xyz(m.twist.twist.linear))
    np.testing.assert_allclose(d.angular_velocity, xyz(m.twist.twist.angular))


def same_pose(d: Any, m: Any) -> None:
    np.testing.assert_allclose(d.position, xyz(m.pose.position))
    np.testing.assert_allclose(d.orientation, xyzw(m.pose.orientation))


def same_polygon(d: Any, m: Any) -> None:
    np.testing.assert_allclose(d.points, [xyz(p) for p in m.polygon.points], rtol=1e-6)


def same_camera_info(d: Any, m: Any) -> None:
    assert (d.width, d.height, d.distortion_model) == (m.width, m.height, m.distortion_model)
    np.testing.assert_allclose(d.K.ravel(), m.k)
    np.testing.assert_allclose(d.D, m.d)
    np.testing.assert_allclose(d.P.ravel(), m.p)


def same_trajectory(d: Any, m: Any) -> None:
    assert d.joint_names == tuple(m.joint_names)
    np.testing.assert_allclose(d.positions, [list(p.positions) for p in m.points])
    np.testing.assert_allclose(d.velocities, [list(p.velocities) for p in m.points])
    assert list(d.times_from_start_ns) == [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec
                                           for p in m.points]


def same_image(d: Any, m: Any) -> None:
    assert d.encoding == m.encoding
    np.testing.assert_array_equal(d.pixels, np.frombuffer(bytes(m.data), np.uint8).reshape(m.height, m.width, 3))


def same_compressed_image(d: Any, m: Any) -> None:
    assert d.format == m.format and bytes(d.data) == bytes(m.data)


def same_cloud(d: Any, m: Any) -> None:
    sent = np.frombuffer(bytes(m.data), np.float32).reshape(-1, 4)
    np.testing.assert_array_equal(d.points, sent[:, :3].astype(np.float64))
    np.testing.assert_array_equal(d.intensity, sent[:, 3])


SAME: dict[str, Callable[[Any, Any], None]] = {
    "map": same_map, "scan": same_scan, "path": same_poses, "poses": same_poses, "odom": same_odometry,
    "pose": same_pose, "polygon": same_polygon, "camera_info": same_camera_info, "trajectory": same_trajectory,
    "image": same_image, "compressed_image": same_compressed_image, "cloud": same_cloud,
}
