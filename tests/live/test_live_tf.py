"""Live places things with the newest transforms by the same tree walk and quaternion reading as a session's
TFBuffer: fed the same TF messages, both give the same transform between every pair of frames after the last one."""

from __future__ import annotations

import itertools

import numpy as np
from support.ros_messages import S, T, cdr, header

from apollo_blender_core.session.decode.tf import NewestTF, TFBuffer, decode_tf_messages

FRAMES = ["map", "odom", "base", "arm", "tool", "camera", "other_root", "other_child"]


def tf_message(ns: int, edges: list[tuple[str, str, np.ndarray, np.ndarray]]) -> bytes:
    transforms = [T["geometry_msgs/msg/TransformStamped"](
        header=header(ns, parent), child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3]))))
        for parent, child, xyz, q in edges]
    return cdr(T["tf2_msgs/msg/TFMessage"](transforms=transforms), "tf2_msgs/msg/TFMessage")


def test_newest_tf_and_the_session_buffer_look_up_the_same_transforms() -> None:
    rng = np.random.default_rng(7)
    # a tree of two roots; rotations not normalised (both read them the same way), one a zero quaternion
    parents = {"odom": "map", "base": "odom", "arm": "base", "tool": "arm", "camera": "base",
               "other_child": "other_root"}
    datas, log_ns = [], []
    for k in range(6):
        edges = []
        for child, parent in parents.items():
            q = rng.normal(size=4) * 3
            if child == "camera" and k == 5:
                q = np.zeros(4)
            edges.append((parent, child, rng.normal(size=3), q))
        datas.append(tf_message(k * S, edges))
        log_ns.append(k * S)
    newest = NewestTF()
    for data in datas:  # one message a step, as a live view takes them
        newest.feed([data])
    buffer = TFBuffer(decode_tf_messages(datas, np.array(log_ns, np.int64)))
    after = 10 * S  # past the last sample: the buffer holds the newest values
    for target, source in itertools.product([*FRAMES, "unknown"], repeat=2):
        found, expected = newest.lookup(target, source), buffer.lookup(target, source, after)
        if expected is None:
            assert found is None or (target == source), (target, source)
            continue
        assert found is not None, (target, source)
        np.testing.assert_allclose(found, expected, atol=1e-12, err_msg=f"{target} <- {source}")
    assert newest.root("tool") == "map" and newest.root("/tool") == "map"
    assert newest.root("other_child") == "other_root" and newest.root("nowhere") == "nowhere"
    assert newest.lookup("map", "other_child") is None


def test_a_loop_in_bad_data_stops_the_walk() -> None:
    newest = NewestTF()
    eye = np.array([0.0, 0.0, 0.0, 1.0])
    newest.feed([tf_message(0, [("b", "a", np.zeros(3), eye), ("a", "b", np.ones(3), eye)])])
    assert newest.root("a") in ("a", "b")
    assert newest.lookup("a", "b") is not None
