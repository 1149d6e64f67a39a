"""Live and replay follow the same marker rules: one sequence of MarkerArrays (ADDs, MODIFYs, DELETEs, DELETEALLs
by namespace and for a whole topic, lifetimes, markers re-sent unchanged, unknown types and actions) fed to the
live MarkerMirror message by message and planned by replay's MarkerTimelineBuilder shows the same markers, with
the same geometry and pose, at every frame."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from support.ros_messages import S, T, marker, marker_array, tf_message

from apollo_blender_core.live.marker_mirror import MarkerMirror
from apollo_blender_core.planning.frame_time import arrival_stamps
from apollo_blender_core.planning.markers import CUBE, LINE_STRIP, SPHERE_LIST, MarkerTimelineBuilder
from apollo_blender_core.session.decode.markers_cdr import MarkerDecoder
from apollo_blender_core.session.decode.tf import NewestTF, TFBuffer, decode_tf_messages

MS = S // 1000
TOPICS = ("/a", "/b")


def random_marker(rng: np.random.Generator, t_ns: int) -> Any:
    kind = int(rng.choice([CUBE, LINE_STRIP, SPHERE_LIST, 42]))  # 42: an unknown type
    points = rng.normal(size=(int(rng.integers(2, 5)), 3)) if kind in (LINE_STRIP, SPHERE_LIST) else None
    m = marker(t_ns, str(rng.choice(["map", "base", "/base"])), marker_type=kind,
               marker_id=int(rng.integers(0, 4)), points=points, scale=float(rng.choice([0.1, 0.2])))
    action = int(rng.choice([0, 0, 0, 0, 1, 2, 3, 7], p=[0.3, 0.15, 0.15, 0.1, 0.1, 0.1, 0.06, 0.04]))
    lifetime = int(rng.choice([0, 0, 150 * MS, 400 * MS]))
    return dataclasses.replace(
        m, ns=str(rng.choice(["n1", "n2", ""] if action == 3 else ["n1", "n2"])), action=action,
        pose=dataclasses.replace(m.pose, position=dataclasses.replace(m.pose.position, x=float(rng.normal()))),
        lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=lifetime))


def random_messages(seed: int) -> list[tuple[int, str, bytes]]:
    """(log time, topic, MarkerArray CDR), in time order; some arrive together, some are re-sent as they were."""
    rng = np.random.default_rng(seed)
    messages: list[tuple[int, str, bytes]] = []
    t = 0
    for _ in range(120):
        t += int(rng.choice([0, 10 * MS, 40 * MS, 120 * MS]))
        topic = str(rng.choice(TOPICS))
        if messages and rng.random() < 0.15:
            messages.append((t, topic, messages[-1][2]))  # the same array again
            continue
        messages.append((t, topic, marker_array([random_marker(rng, t) for _ in range(int(rng.integers(1, 5)))])))
    return messages


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_one_sequence_of_marker_arrays_shows_the_same_markers_live_and_in_replay(seed: int) -> None:
    messages = random_messages(seed)
    tf = [tf_message(0, "map", "base", (0.5, -1.0, 2.0))]
    buffer, newest = TFBuffer(static=decode_tf_messages(tf, np.zeros(1, np.int64))), NewestTF()
    newest.feed(tf)
    stamps = np.arange(0, messages[-1][0] + 600 * MS, 33 * MS, dtype=np.int64)

    builder = MarkerTimelineBuilder()
    decoders = {topic: MarkerDecoder(topic, is_array=True, problems=[]) for topic in TOPICS}
    for t, topic, data in messages:
        for _, block in decoders[topic].decode([data], [t]):
            builder.add_block(topic, t, block)
    timeline = builder.finish(stamps, fixed_frame="map", lookup_many=buffer.lookup_many)
    assert timeline.tracks, "the sequence shows something"

    mirror, fed, shown_somewhere = MarkerMirror(), 0, 0
    for f, now in enumerate(arrival_stamps(stamps).tolist()):  # the latest log time frame f shows
        while fed < len(messages) and messages[fed][0] <= now:
            t, topic, data = messages[fed]
            mirror.feed(topic, [data], is_array=True, now_ns=t, lookup=newest.lookup, fixed_frame="map")
            fed += 1
        mirror.update(now, newest.lookup, "map")
        replayed = {(tr.topic, tr.ns, tr.marker_id): tr for tr in timeline.tracks if tr.geometry_index[f] >= 0}
        assert sorted(mirror.markers) == sorted(replayed), f"frame {f} at {now} ns"
        shown_somewhere += len(replayed)
        for key, track in replayed.items():
            live = mirror.markers[key]
            assert live.placed and live.kind == track.kind, key
            np.testing.assert_allclose(live.matrix, track.look_pose[track.look_index[f]], atol=1e-9)
            np.testing.assert_allclose(live.scale, track.look_scale[track.look_index[f]])
            np.testing.assert_allclose(live.geometry.points, track.geometries[int(track.geometry_index[f])].points,
                                       rtol=1e-6, atol=1e-6)
    assert shown_somewhere > 50
    # both skip the same bad rows with the same words
    assert {p for p in mirror.report.messages if "unknown" in p} == {p for p in timeline.problems if "unknown" in p}


def test_a_deleteall_with_a_namespace_ends_only_that_namespace_in_both() -> None:
    def array(t: int, *rows: tuple[str, int, int]) -> bytes:
        return marker_array([dataclasses.replace(marker(t, "map", marker_id=ident), ns=ns, action=action)
                             for ns, ident, action in rows])

    messages = [(0, array(0, ("n1", 0, 0), ("n1", 1, 0), ("n2", 0, 0))), (100 * MS, array(100 * MS, ("n1", 0, 3))),
                (200 * MS, array(200 * MS, ("", 0, 3)))]
    stamps = np.array([0, 50 * MS, 150 * MS, 250 * MS], np.int64)  # the first frame also shows up to the second
    builder = MarkerTimelineBuilder()
    decoder = MarkerDecoder("/m", is_array=True, problems=[])
    mirror = MarkerMirror()
    live: list[list[tuple[str, str, int]]] = []
    for t, data in messages:
        for _, block in decoder.decode([data], [t]):
            builder.add_block("/m", t, block)
        mirror.feed("/m", [data], is_array=True, now_ns=t, lookup=lambda a, b: np.eye(4), fixed_frame="map")
        live.append(sorted(mirror.markers))
    timeline = builder.finish(stamps, fixed_frame="map")
    replayed = [sorted((tr.topic, tr.ns, tr.marker_id) for tr in timeline.tracks if tr.geometry_index[f] >= 0)
                for f in range(1, 4)]
    assert live == replayed == [[("/m", "n1", 0), ("/m", "n1", 1), ("/m", "n2", 0)], [("/m", "n2", 0)], []]
