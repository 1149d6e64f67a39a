"""Marker messages decoded together (a run of one layout in one vectorised pass) give each message the block it
gets alone; read_session decodes them in batches and keeps their arrival order across topics."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_marker_decoder import HUMBLE, _array, _messages
from test_session_markers_cdr import assert_same, make_marker

from apollo_blender_core.session import SessionWriter, read_session
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder, decode_marker_messages


def test_decode_of_many_messages_gives_each_its_own_block() -> None:
    same = [_array([make_marker(HUMBLE, 6 + i + k, n_points=6) for i in range(12)]) for k in range(5)]
    datas = same + _messages() + same
    logs = [500 + 3 * k for k in range(len(datas))]
    problems: list[str] = []
    together = MarkerDecoder("/m", is_array=True, problems=problems).decode(datas, logs)
    alone = [item for data, log in zip(datas, logs, strict=True)
             for item in MarkerDecoder("/m", is_array=True).decode([data], [log])]
    assert [log for log, _ in together] == [log for log, _ in alone]  # the cut message is the one missing
    assert len(together) == len(datas) - 1 and problems == ["1 marker message(s) on /m could not be decoded: skipped"]
    for (_, block), (_, expected) in zip(together, alone, strict=True):
        assert len(block) == len(expected)
        for marker, want in zip(block.markers(), expected.markers(), strict=True):
            assert_same(marker, want)
    run_block = together[2][1]  # within the first run: its points view the run's one buffer, read-only
    assert isinstance(run_block.points, np.ndarray) and not run_block.points.flags.writeable


def test_read_session_keeps_arrival_order_of_two_marker_topics(tmp_path: Path) -> None:
    path = tmp_path / "two.mcap"
    a = [_array([make_marker(HUMBLE, 6 + i + k, n_points=4) for i in range(3)]) for k in range(80)]
    b = [_array([make_marker(HUMBLE, 9 + k % 2, n_points=2)]) for k in range(80)]
    with SessionWriter(path) as writer:
        ta = writer.add_topic("/a", "visualization_msgs/msg/MarkerArray")
        tb = writer.add_topic("/b", "visualization_msgs/msg/MarkerArray")
        for k in range(80):  # runs of /a, with a /b message at the same log time now and then
            writer.write(ta, a[k], 1000 + 10 * k)
            if k % 20 == 19:
                writer.write(tb, b[k], 1000 + 10 * k)
    events = list(read_session(path).markers)
    expected = []
    for k in range(80):
        expected += decode_marker_messages("/a", [a[k]], [1000 + 10 * k], is_array=True)
        if k % 20 == 19:
            expected += decode_marker_messages("/b", [b[k]], [1000 + 10 * k], is_array=True)
    assert [(e.topic, e.log_time_ns) for e in events] == [(e.topic, e.log_time_ns) for e in expected]
    for got, want in zip(events, expected, strict=True):
        assert_same(got.marker, want.marker)
