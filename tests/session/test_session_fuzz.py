"""Damaged input never escapes as anything but SessionError or a listed problem (fixed-seed byte mutations)."""

from __future__ import annotations

import contextlib
import random
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.errors import SessionError
from apollo_blender_core.session import read_session
from apollo_blender_core.session.decode.jointstate import decode_joint_states
from apollo_blender_core.session.decode.markers_cdr import decode_marker_messages
from apollo_blender_core.session.decode.tf import TFBuffer, decode_tf_messages
from apollo_blender_core.session.writer import msgdef_for

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


def stamp(ns: int) -> object:
    return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def joint_state(k: int) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](header=T["std_msgs/msg/Header"](stamp=stamp(k), frame_id=""),
                                          name=["a", "bb"], position=np.array([k, -k], dtype=np.float64),
                                          velocity=np.zeros(0), effort=np.zeros(0))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def tf_message(k: int) -> bytes:
    tr = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp(k), frame_id="world"), child_frame_id="base",
        transform=T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=1.0 * k, y=0.0, z=0.0),
                                                   rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                              w=1.0)))
    return bytes(STORE.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=[tr]), "tf2_msgs/msg/TFMessage"))


def marker_array() -> bytes:
    H = T["std_msgs/msg/Header"]
    marker = T["visualization_msgs/msg/Marker"](
        header=H(stamp=stamp(1), frame_id="world"), ns="n", id=1, type=4, action=0,
        pose=T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                         orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        scale=T["geometry_msgs/msg/Vector3"](x=0.1, y=0.0, z=0.0),
        color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.0, b=0.0, a=1.0),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
        points=[T["geometry_msgs/msg/Point"](x=float(i), y=0.0, z=0.0) for i in range(3)], colors=[],
        texture_resource="", texture=T["sensor_msgs/msg/CompressedImage"](header=H(stamp=stamp(0), frame_id=""),
                                                                          format="", data=np.zeros(0, np.uint8)),
        uv_coordinates=[], text="", mesh_resource="",
        mesh_file=T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
        mesh_use_embedded_materials=False)
    array = T["visualization_msgs/msg/MarkerArray"](markers=[marker] * 5)
    return bytes(STORE.serialize_cdr(array, "visualization_msgs/msg/MarkerArray"))


def mutate(rng: random.Random, data: bytes) -> bytes:
    out = bytearray(data)
    for _ in range(rng.randint(1, 6)):
        out[rng.randrange(len(out))] = rng.randrange(256)
    if rng.random() < 0.25:
        out = out[: rng.randrange(len(out))]
    return bytes(out)


def test_mutated_messages_decode_or_are_reported() -> None:
    rng = random.Random(7)
    bases = {"js": joint_state(5), "tf": tf_message(5), "marker": marker_array()}
    outcomes = {"decoded": 0, "reported": 0}
    for _ in range(600):
        name = rng.choice(sorted(bases))
        data = mutate(rng, bases[name])
        problems: list[str] = []
        if name == "js":
            decoded = sum(b.log_ns.size for b in decode_joint_states([data, data], np.arange(2), problems=problems))
        elif name == "tf":
            samples = decode_tf_messages([data, data], [0, 1], problems=problems)
            assert isinstance(TFBuffer(samples).frames, list)
            decoded = len(samples)
        else:
            decoded = len(decode_marker_messages("/m", [data], [0], is_array=True, problems=problems))
        outcomes["decoded" if decoded else "reported"] += 1
        assert decoded or problems or name == "js"  # a JointState that lost its positions is simply skipped
    assert outcomes["decoded"] > 100 and outcomes["reported"] > 100


def test_mutated_unchunked_mcap_files_read_or_fail_with_session_error(tmp_path: Path) -> None:
    """An MCAP without chunks or CRCs (as some tools write) exposes every byte to the decoders."""
    path = tmp_path / "base.mcap"
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False, enable_crcs=False, enable_data_crcs=False)
        w.start(profile="ros2", library="fuzz")
        channels = {}
        for topic, msgtype in [("/joint_states", "sensor_msgs/msg/JointState"), ("/tf", "tf2_msgs/msg/TFMessage"),
                               ("/m", "visualization_msgs/msg/MarkerArray")]:
            channels[topic] = w.register_channel(topic, "cdr", w.register_schema(msgtype, "ros2msg",
                                                                                 msgdef_for(msgtype).encode()))
        markers = marker_array()
        for k in range(30):
            w.add_message(channels["/joint_states"], k, joint_state(k), k)
            w.add_message(channels["/tf"], k, tf_message(k), k)
            if k % 10 == 0:
                w.add_message(channels["/m"], k, markers, k)
        w.finish()
    base = path.read_bytes()
    rng = random.Random(11)
    damaged = tmp_path / "damaged.mcap"
    for _ in range(120):
        damaged.write_bytes(mutate(rng, base))
        with contextlib.suppress(SessionError):
            session = read_session(damaged)
            assert session.start_ns <= session.end_ns
    with pytest.raises(SessionError):
        damaged.write_bytes(base[:5])
        read_session(damaged)


@pytest.mark.parametrize(
    "parts", [("ros1", "turtlesim_tf", "example-lz4.bag"), ("ros1", "markers", "only-a-cube.bag"),
              ("derived", "pr2_joint_states_sqlite3", "pr2_joint_states_sqlite3.db3")],
)
def test_mutated_real_bags_read_or_fail_with_session_error(tmp_path: Path, parts: tuple[str, ...]) -> None:
    from conftest import shared_data

    base = shared_data("bags", *parts).read_bytes()
    rng = random.Random(3)
    damaged = tmp_path / f"damaged{Path(parts[-1]).suffix}"
    outcomes = {"read": 0, "refused": 0}
    for _ in range(10):
        damaged.write_bytes(mutate(rng, base))
        try:
            read_session(damaged)
            outcomes["read"] += 1
        except SessionError as exc:
            assert str(exc)  # a message, not a bare error
            outcomes["refused"] += 1
    assert sum(outcomes.values()) == 10


@pytest.mark.parametrize("compression", ["", "lz4", "zstd"])
def test_cut_and_mutated_chunked_files_keep_a_prefix(tmp_path: Path, compression: str) -> None:
    """Files cut at random offsets and their neighbours (and then mutated) inside chunked data: reading never
    fails with anything but SessionError, what a cut file yields is a prefix of the intact file's messages, and a
    longer cut never yields fewer."""
    path = tmp_path / "base.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=compression or "none", chunk_size=4000)  # type: ignore[arg-type]
        w.start(profile="ros2", library="fuzz")
        channel = w.register_channel("/joint_states", "cdr", w.register_schema(
            "sensor_msgs/msg/JointState", "ros2msg", msgdef_for("sensor_msgs/msg/JointState").encode()))
        for k in range(300):
            w.add_message(channel, k, joint_state(k), k)
        w.finish()
    base = path.read_bytes()
    full = read_session(path).joint_states.positions
    rng = random.Random(5)
    damaged = tmp_path / "damaged.mcap"
    for _ in range(12):
        middle = rng.randrange(9, len(base))
        counts = []
        for cut in range(middle - 2, middle + 3):
            damaged.write_bytes(base[:cut])
            positions = read_session(damaged).joint_states.positions
            np.testing.assert_array_equal(positions, full[: len(positions)].reshape(positions.shape))
            counts.append(len(positions))
            damaged.write_bytes(mutate(rng, base[:cut]))
            with contextlib.suppress(SessionError):
                read_session(damaged)
        assert counts == sorted(counts)
