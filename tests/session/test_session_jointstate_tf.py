"""Vectorised JointState decoding (layout groups + fallback) and TFBuffer interpolation, on crafted CDR."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.session.decode.jointstate import decode_joint_states, forward_fill, merge_joint_states
from apollo_blender_core.session.decode.tf import TFBuffer, TFSamples, decode_tf_messages

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


def js(sec: int, nsec: int, names: list[str], pos: list[float], *, frame: str = "", vel: list[float] | None = None,
       big_endian: bool = False) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame),
        name=names,
        position=np.array(pos, dtype=np.float64),
        velocity=np.array(vel or [], dtype=np.float64),
        effort=np.zeros(0),
    )
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState", little_endian=not big_endian))


def reference(datas: list[bytes]) -> list[tuple[list[str], np.ndarray]]:
    out = []
    for d in datas:
        m = STORE.deserialize_cdr(d, "sensor_msgs/msg/JointState")
        out.append((list(m.name), np.asarray(m.position)))
    return out


def test_mixed_layouts_and_fallbacks_decode_like_rosbags() -> None:
    rng = np.random.default_rng(0)
    datas = []
    for i in range(300):
        kind = i % 5
        if kind == 0:
            datas.append(js(i, 7, ["a", "b", "c"], list(rng.normal(size=3))))
        elif kind == 1:  # same byte length as kind 0 but other names: must not be mixed up
            datas.append(js(i, 7, ["x", "y", "z"], list(rng.normal(size=3))))
        elif kind == 2:  # other frame id and velocities too
            datas.append(js(i, 7, ["a", "b", "c"], list(rng.normal(size=3)), frame="base", vel=[1.0, 2.0, 3.0]))
        elif kind == 3:  # big endian: the per-message fallback
            datas.append(js(i, 7, ["a", "q"], list(rng.normal(size=2)), big_endian=True))
        else:  # one name of odd length shifts the float64 alignment
            datas.append(js(i, 7, ["abcde"], [float(i)]))
    logs = np.arange(300, dtype=np.int64) * 1000
    batches = decode_joint_states(datas, logs)
    assert sum(b.log_ns.size for b in batches) == 300
    got = {}
    for b in batches:
        for k, log in enumerate(b.log_ns):
            got[int(log)] = (list(b.names), b.positions[k], int(b.header_ns[k]))
    for i, (names, position) in enumerate(reference(datas)):
        g_names, g_pos, g_header = got[i * 1000]
        assert g_names == names
        np.testing.assert_array_equal(g_pos, position)
        assert g_header == i * 10**9 + 7


def test_velocity_only_messages_are_dropped_and_bad_counts_reported() -> None:
    problems: list[str] = []
    datas = [js(0, 0, ["a"], [], vel=[1.0]), js(1, 0, ["a", "b"], [0.5]), b"\x00\x01\x00\x00garbage"]
    batches = decode_joint_states(datas, np.array([0, 1, 2]), problems=problems, topic="/js")
    assert batches == []
    assert problems and "2 JointState message(s) on /js" in problems[0]


def test_merge_forward_fills_by_name_across_sources() -> None:
    a = decode_joint_states([js(0, 0, ["a", "b"], [1, 2]), js(0, 0, ["a", "b"], [3, 4])], np.array([10, 30]))
    g = decode_joint_states([js(0, 0, ["g"], [9])], np.array([20]))
    traj = merge_joint_states([("/arm", a), ("/grip", g)])
    assert traj.names == ["a", "b", "g"]
    np.testing.assert_array_equal(traj.stamps_ns, [10, 20, 30])
    np.testing.assert_array_equal(traj.positions, [[1, 2, np.nan], [1, 2, 9], [3, 4, 9]])
    np.testing.assert_array_equal(traj.topics, [0, 1, 0])


def test_forward_fill() -> None:
    v = np.array([[np.nan, 1.0], [2.0, np.nan], [np.nan, np.nan], [3.0, 4.0]])
    np.testing.assert_array_equal(forward_fill(v), [[np.nan, 1], [2, 1], [2, 1], [3, 4]])


def tf_msg(items: list[tuple[str, str, tuple[float, float, float], tuple[float, float, float, float]]]) -> bytes:
    transforms = [
        T["geometry_msgs/msg/TransformStamped"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id=p),
            child_frame_id=c,
            transform=T["geometry_msgs/msg/Transform"](
                translation=T["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]),
                rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
            ),
        )
        for p, c, t, q in items
    ]
    return bytes(STORE.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=transforms), "tf2_msgs/msg/TFMessage"))


def yaw_q(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2)))


def test_tf_decode_and_interpolate() -> None:
    dynamic = decode_tf_messages(
        [
            tf_msg([("/world", "base", (0, 0, 0), yaw_q(0.0)), ("base", "arm", (1, 0, 0), yaw_q(0.0))]),
            tf_msg([("world", "base", (2, 0, 0), yaw_q(np.pi / 2))]),
        ],
        [0, 100],
    )
    assert dynamic.parent == ["world", "base", "world"] and dynamic.child == ["base", "arm", "base"]
    assert dynamic.header_ns.tolist() == [1_000_000_002] * 3
    static = decode_tf_messages([tf_msg([("arm", "tool", (0, 0, 0.5), yaw_q(0.0))])], [50])
    buf = TFBuffer(dynamic, static)
    assert buf.frames == ["arm", "base", "tool", "world"] and buf.roots() == ["world"]
    T_mid = buf.lookup("world", "base", 50)
    assert T_mid is not None
    np.testing.assert_allclose(T_mid[:3, 3], [1, 0, 0])  # lerp
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    np.testing.assert_allclose(T_mid[:3, :3], [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-12)  # slerp half way
    T_tool = buf.lookup_many("world", "tool", [0, 100, 1000])
    assert T_tool is not None and T_tool.shape == (3, 4, 4)
    np.testing.assert_allclose(T_tool[0, :3, 3], [1, 0, 0.5])
    np.testing.assert_allclose(T_tool[1, :3, 3], [2, 1, 0.5], atol=1e-12)  # arm rotated 90 degrees with base
    np.testing.assert_allclose(T_tool[2], T_tool[1])  # held after the last sample
    back = buf.lookup("tool", "world", 100)
    assert back is not None
    np.testing.assert_allclose(back @ T_tool[1], np.eye(4), atol=1e-12)
    assert buf.lookup("world", "nowhere", 0) is None
    np.testing.assert_array_equal(buf.lookup("x", "x", 0), np.eye(4))


def test_tf_two_parents_and_disconnected_trees() -> None:
    samples = TFSamples(
        np.array([0, 1, 2]), np.zeros(3, np.int64), ["a", "a", "b"], ["c", "c", "c"], np.zeros((3, 3)),
        np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)),
    )
    other = TFSamples(np.array([0]), np.zeros(1, np.int64), ["m"], ["n"], np.zeros((1, 3)), np.array([[0, 0, 0, 2.0]]))
    buf = TFBuffer(samples, other)
    assert buf.parent("c") == "a"
    assert any("two parents" in p for p in buf.problems)
    assert buf.lookup("a", "n", 0) is None
    np.testing.assert_allclose(buf.lookup("m", "n", 0), np.eye(4))  # quaternion normalised


@pytest.mark.parametrize("bad", [b"", b"\x00\x01\x00\x00\x05\x00\x00\x00"])
def test_tf_garbage_reported(bad: bytes) -> None:
    problems: list[str] = []
    samples = decode_tf_messages([bad], [0], problems=problems, topic="/tf")
    assert len(samples) == 0 and problems == ["1 TF message(s) on /tf could not be decoded: skipped"]


def test_tf_vectorised_groups_match_rosbags_in_message_order() -> None:
    rng = np.random.default_rng(3)
    datas = []
    for i in range(200):
        kind = i % 4
        q = tuple(float(v) for v in rng.normal(size=4))
        t = tuple(float(v) for v in rng.normal(size=3))
        if kind == 0:  # a robot_state_publisher-like message: several frames
            datas.append(tf_msg([("base", "l1", t, q), ("l1", "l2", t, q), ("l2", "tool", t, q)]))
        elif kind == 1:  # same byte length as another layout would be fine; different frames
            datas.append(tf_msg([("odom", "base", t, q)]))
        elif kind == 2:  # frame names shift the float64 alignment
            datas.append(tf_msg([("map", "odom_x", t, q)]))
        else:  # big endian: decoded by the per-message path
            transforms = [T["geometry_msgs/msg/TransformStamped"](
                header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=5),
                                                frame_id="map"),
                child_frame_id="beacon",
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=t[0], y=t[1], z=t[2]),
                    rotation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))]
            datas.append(bytes(STORE.serialize_cdr(T["tf2_msgs/msg/TFMessage"](transforms=transforms),
                                                   "tf2_msgs/msg/TFMessage", little_endian=False)))
    logs = np.arange(200, dtype=np.int64) * 10
    got = decode_tf_messages(datas, logs)
    want_log, want_parent, want_child, want_pose = [], [], [], []
    for log, d in zip(logs, datas, strict=True):
        for tr in STORE.deserialize_cdr(d, "tf2_msgs/msg/TFMessage").transforms:
            want_log.append(log)
            want_parent.append(tr.header.frame_id)
            want_child.append(tr.child_frame_id)
            a, b = tr.transform.translation, tr.transform.rotation
            want_pose.append([a.x, a.y, a.z, b.x, b.y, b.z, b.w])
    assert got.log_ns.tolist() == want_log
    assert got.parent == want_parent and got.child == want_child
    np.testing.assert_array_equal(np.hstack([got.translation, got.rotation]), want_pose)


def test_tf_past_the_layout_limit_is_parsed_one_by_one_like_rosbags() -> None:
    """80 layouts of one byte length: 64 are read as columns, the rest message by message; same result."""
    from apollo_blender_core.session.decode.cdr_groups import MAX_LAYOUTS_PER_LENGTH

    n = MAX_LAYOUTS_PER_LENGTH + 16
    datas = [tf_msg([(f"/p{i:02d}", f"c{i:02d}", (i, 0.5, -1.0), (0.0, 0.0, 0.6, 0.8))]) for i in range(n)]
    datas.append(tf_msg([]))  # no transforms: parsed one by one, contributes nothing
    assert len({len(d) for d in datas[:n]}) == 1
    got = decode_tf_messages(datas, np.arange(n + 1, dtype=np.int64))
    assert got.parent == [f"p{i:02d}" for i in range(n)] and got.child == [f"c{i:02d}" for i in range(n)]
    assert got.log_ns.tolist() == list(range(n)) and set(got.header_ns.tolist()) == {1_000_000_002}
    np.testing.assert_array_equal(got.translation[:, 0], np.arange(n))
    np.testing.assert_array_equal(got.rotation, np.tile([0.0, 0.0, 0.6, 0.8], (n, 1)))


def test_remembered_layouts_read_single_messages_like_rosbags() -> None:
    from apollo_blender_core.session.decode.jointstate import JointStateLayouts

    layouts = JointStateLayouts(keep=2)
    first = layouts.of(js(1, 2, ["a", "b", "c"], [0.5, 1.5, 2.5]))
    again = js(3, 4, ["a", "b", "c"], [7.0, 8.0, 9.0])
    assert first is not None and layouts.of(again) is first  # one layout, remembered
    stamp, positions = layouts.read(first, again)
    assert stamp == 3_000_000_004 and positions.tolist() == [7.0, 8.0, 9.0]
    other = js(5, 0, ["x", "y", "z"], [1.0, 2.0, 3.0])  # same byte length, other names
    found = layouts.of(other)
    assert found is not None and found is not first and found.names == ("x", "y", "z")
    assert layouts.read(found, other)[1].tolist() == reference([other])[0][1].tolist()
    # read another way: big endian, no positions, positions that do not match the names
    assert layouts.of(js(1, 0, ["a"], [1.0], big_endian=True)) is None
    assert layouts.of(js(1, 0, ["a"], [], vel=[1.0])) is None
    assert layouts.of(js(1, 0, ["a", "b"], [1.0])) is None
