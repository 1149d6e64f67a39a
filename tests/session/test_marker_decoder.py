"""A topic's MarkerDecoder reuses a message layout across messages (and refuses it where it does not fit) with the
same result as decoding each message afresh; Session.markers keeps blocks until the events are used."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from test_session_markers_cdr import assert_same, make_marker

from apollo_blender_core.session import SessionWriter, read_session
from apollo_blender_core.session.decode.marker_events import MarkerEvent, MarkerEvents
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder, decode_marker_messages

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)


def _array(markers: list[Any]) -> bytes:
    msg = HUMBLE.types["visualization_msgs/msg/MarkerArray"](markers=markers)
    return bytes(HUMBLE.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray"))


def _messages() -> list[bytes]:
    """Messages that share a layout (new numbers), then ones that do not: other strings of the same length,
    another point count, an odd size decoded in pairs, and a cut message."""
    same = [_array([make_marker(HUMBLE, 6 + i + k, n_points=6) for i in range(12)]) for k in range(3)]
    other_ns = _array([make_marker(HUMBLE, 6 + i, n_points=6, ns="pathz") for i in range(12)])
    assert len(other_ns) == len(same[0])
    more_points = _array([make_marker(HUMBLE, 6 + i, n_points=7) for i in range(12)])
    pairs = [_array([make_marker(HUMBLE, 6 + i + k, n_points=1) for i in range(12)]) for k in range(2)]
    return [*same, other_ns, same[0], more_points, *pairs, same[1][:-40], same[2]]


@pytest.mark.parametrize("single", [False, True], ids=["MarkerArray", "Marker"])
def test_a_reused_layout_decodes_like_a_fresh_decoder(single: bool) -> None:
    if single:
        datas = [bytes(HUMBLE.serialize_cdr(make_marker(HUMBLE, 6 + i % 4, n_points=3 + i // 4),
                                            "visualization_msgs/msg/Marker")) for i in range(9)]
    else:
        datas = _messages()
    problems: list[str] = []
    decoder = MarkerDecoder("/m", is_array=not single, problems=problems)
    got = [block for data in datas for _, block in decoder.decode([data], [0])]
    want = [[e.marker for e in decode_marker_messages("/m", [d], [0], is_array=not single)] for d in datas]
    assert len(got) == sum(1 for w in want if w)  # the cut message is skipped, and said so
    assert problems == ([] if single else ["1 marker message(s) on /m could not be decoded: skipped"])
    for block, markers in zip(got, [w for w in want if w], strict=True):
        assert len(block) == len(markers)
        for marker, expected in zip(block.markers(), markers, strict=True):
            assert_same(marker, expected)
    assert not single or got[0].markers()[0].points.shape == (3, 3)


def test_reused_layout_reads_the_numbers_of_each_message() -> None:
    datas = _messages()[:3]
    blocks = [b for data in datas for _, b in MarkerDecoder("/m", is_array=True).decode([data], [0])]
    decoder = MarkerDecoder("/m", is_array=True)
    reused = [block for _, block in decoder.decode(datas, [0, 1, 2])]
    for fresh, again in zip(blocks, reused, strict=True):
        np.testing.assert_array_equal(fresh.ids, again.ids)
        np.testing.assert_array_equal(fresh.pose, again.pose)
        np.testing.assert_array_equal(np.asarray(fresh.points), np.asarray(again.points))
    assert not np.array_equal(reused[0].ids, reused[1].ids)


def test_session_markers_are_made_on_first_use(tmp_path: Path) -> None:
    path = tmp_path / "m.mcap"
    datas = _messages()[:3]
    with SessionWriter(path) as writer:
        topic = writer.add_topic("/m", "visualization_msgs/msg/MarkerArray")
        for k, data in enumerate(reversed(datas)):  # written backwards: read back in log-time order
            writer.write(topic, data, 10 - k)
    markers = read_session(path).markers
    assert isinstance(markers, MarkerEvents) and len(markers) == 36
    events = list(markers)
    assert markers[0] is events[0] and markers[-1] is events[-1]  # made once: the same objects every time
    assert [e.log_time_ns for e in events] == [8] * 12 + [9] * 12 + [10] * 12
    expected = decode_marker_messages("/m", datas, [8, 9, 10], is_array=True)
    for got, want in zip(events, expected, strict=True):
        assert_same(got.marker, want.marker)
    markers.append(MarkerEvent(11, "/x", events[0].marker))
    assert len(markers) == 37 and markers[36].topic == "/x" and markers[:2] == events[:2]
    assert MarkerEvents() == [] and len(MarkerEvents.from_blocks([])) == 0


def test_decode_rows_gives_each_messages_rows_with_its_log_time() -> None:
    same = [_array([make_marker(HUMBLE, 6 + i + k, n_points=6) for i in range(12)]) for k in range(4)]
    pairs = [_array([make_marker(HUMBLE, 6 + i + k, n_points=1) for i in range(12)]) for k in range(3)]
    datas = _messages() + pairs + same
    logs = [1000 + 7 * k for k in range(len(datas))]
    problems: list[str] = []
    items = MarkerDecoder("/m", is_array=True, problems=problems).decode_rows(datas, logs)
    want = [(log, m) for data, log in zip(datas, logs, strict=True)
            for log_m, m in ((e.log_time_ns, e.marker) for e in decode_marker_messages("/m", [data], [log],
                                                                                      is_array=True))]
    got = [(int(log), m) for row_logs, block in items for log, m in zip(row_logs, block.markers(), strict=True)]
    assert [log for log, _ in got] == [log for log, _ in want]
    for (_, marker), (_, expected) in zip(got, want, strict=True):
        assert_same(marker, expected)
    assert problems == ["1 marker message(s) on /m could not be decoded: skipped"]
    # after the first of a run of one layout and texts, the rest come as one block (of markers, or of pairs)
    runs = [sorted(set(row_logs.tolist())) for row_logs, _ in items]
    assert [logs[1], logs[2]] in runs and [logs[11], logs[12]] in runs and [logs[14], logs[15], logs[16]] in runs
