"""Marker timelines: RViz semantics (ADD/replace, DELETE, DELETEALL by namespace, lifetime, frame_locked) on frames."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.ros_messages import sliding_base

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning import markers as mk
from apollo_blender_core.session import Marker, MarkerEvent

S = 1_000_000_000  # ns per second


DEFAULTS: dict[str, Any] = dict(
    frame_id="map", stamp_ns=0, ns="", id=0, type=mk.CUBE, action=mk.ADD, lifetime_ns=0, frame_locked=False,
    text="", mesh_resource="", mesh_use_embedded_materials=False)


def marker(**kw: Any) -> Any:
    fields = dict(DEFAULTS)
    fields.update(position=np.zeros(3), orientation=np.array([0.0, 0.0, 0.0, 1.0]), scale=np.ones(3),
                  color=np.array([1.0, 0.0, 0.0, 1.0]), points=np.zeros((0, 3)), colors=np.zeros((0, 4)))
    fields.update({k: (np.asarray(v, dtype=np.float64) if k in {"position", "orientation", "scale", "color",
                                                                  "points", "colors"} else v) for k, v in kw.items()})
    return Marker(**fields)


def ev(t_s: float, topic: str = "/markers", **kw: Any) -> MarkerEvent:
    return MarkerEvent(round(t_s * S), topic, marker(**kw))


FRAMES = np.arange(0, 11) * S  # frames at 0, 1, ..., 10 s


def alive(timeline: mk.MarkerTimeline, ns: str, marker_id: int, **kw: Any) -> list[int]:
    return np.flatnonzero(timeline.track(ns, marker_id, **kw).alive).tolist()


def test_add_then_replace_restarts_and_changes_geometry() -> None:
    events = [ev(1, ns="a", id=1, scale=[1, 1, 1]), ev(4, ns="a", id=1, scale=[2, 2, 2], color=[0, 0, 1, 1])]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    track = tl.track("a", 1)
    assert track.collection_name == "markers/a/1"
    assert alive(tl, "a", 1) == list(range(1, 11))
    np.testing.assert_allclose(track.scale[3], [1, 1, 1])
    np.testing.assert_allclose(track.scale[4], [2, 2, 2])
    np.testing.assert_allclose(track.color[4], [0, 0, 1, 1])
    assert len(track.geometries) == 1  # a cube is a cube: one geometry, scale keyed per frame
    assert track.visible_spans().tolist() == [[1, 10]]


def test_delete_removes_only_that_identity() -> None:
    events = [ev(1, ns="a", id=1), ev(1, ns="a", id=2), ev(3, ns="a", id=1, action=mk.DELETE)]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert alive(tl, "a", 1) == [1, 2]
    assert alive(tl, "a", 2) == list(range(1, 11))


def test_deleteall_is_namespace_scoped_and_topic_scoped() -> None:
    events = [
        ev(1, ns="a", id=1), ev(1, ns="b", id=1), ev(1, topic="/other", ns="a", id=7),
        ev(3, ns="a", id=0, action=mk.DELETEALL),       # only ns "a" on /markers
        ev(5, ns="", id=0, action=mk.DELETEALL),        # everything left on /markers
    ]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert alive(tl, "a", 1, topic="/markers") == [1, 2]
    assert alive(tl, "b", 1) == [1, 2, 3, 4]
    assert alive(tl, "a", 7, topic="/other") == list(range(1, 11))


def test_lifetime_counts_from_log_time_and_is_restarted_by_add() -> None:
    events = [ev(1, ns="l", id=1, lifetime_ns=2 * S, stamp_ns=123),  # stamp ignored: lifetime is log-time based
              ev(6, ns="l", id=1, lifetime_ns=int(1.5 * S)), ev(7, ns="l", id=1, lifetime_ns=int(1.5 * S))]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert alive(tl, "l", 1) == [1, 2, 6, 7, 8]




def test_frame_locked_follows_the_frame_others_stay_where_placed() -> None:
    events = [ev(2, ns="f", id=1, frame_id="base", frame_locked=True, position=[0, 1, 0]),
              ev(2, ns="s", id=1, frame_id="base", frame_locked=False, stamp_ns=3 * S, position=[0, 1, 0])]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map", lookup_many=sliding_base)
    locked, placed = tl.track("f", 1), tl.track("s", 1)
    np.testing.assert_allclose(locked.T_fixed_marker[5][:3, 3], [5, 1, 0])
    np.testing.assert_allclose(locked.T_fixed_marker[9][:3, 3], [9, 1, 0])
    # placed once with the transform at its stamp (3 s), whatever the frame does afterwards
    np.testing.assert_allclose(placed.T_fixed_marker[2][:3, 3], [3, 1, 0])
    np.testing.assert_allclose(placed.T_fixed_marker[9][:3, 3], [3, 1, 0])


def test_unknown_frame_is_reported_once_and_hidden() -> None:
    events = [ev(t, ns="u", id=i, frame_id="nowhere") for t in (1, 2, 3) for i in range(3)]
    events.append(ev(1, ns="k", id=0))
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map", lookup_many=sliding_base)
    frame_problems = [p for p in tl.problems if "nowhere" in p]
    assert len(frame_problems) == 1 and "/markers" in frame_problems[0]
    assert [t.ns for t in tl.tracks] == ["k"]


def test_unknown_type_and_action_are_reported_once() -> None:
    events = [ev(1, ns="x", id=i, type=42) for i in range(5)] + [ev(2, ns="y", id=1, action=7)]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert tl.tracks == []
    assert sum("unknown marker type 42" in p for p in tl.problems) == 1
    assert sum("unknown action 7" in p for p in tl.problems) == 1
    with pytest.raises(ReplayError, match="no marker track"):
        tl.track("x", 0)


def test_every_type_expands_to_its_primitive_kind_with_rviz_scale_rules() -> None:
    pts = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    events = [
        ev(1, ns="t", id=mk.ARROW, type=mk.ARROW, scale=[2, 0.2, 0.2]),
        ev(1, ns="t", id=mk.CUBE, type=mk.CUBE, scale=[1, 2, 3]),
        ev(1, ns="t", id=mk.SPHERE, type=mk.SPHERE), ev(1, ns="t", id=mk.CYLINDER, type=mk.CYLINDER),
        ev(1, ns="t", id=mk.LINE_STRIP, type=mk.LINE_STRIP, points=pts, scale=[0.05, 0, 0]),
        ev(1, ns="t", id=mk.LINE_LIST, type=mk.LINE_LIST, points=pts),
        ev(1, ns="t", id=mk.CUBE_LIST, type=mk.CUBE_LIST, points=pts),
        ev(1, ns="t", id=mk.SPHERE_LIST, type=mk.SPHERE_LIST, points=pts),
        ev(1, ns="t", id=mk.POINTS, type=mk.POINTS, points=pts),
        ev(1, ns="t", id=mk.TEXT_VIEW_FACING, type=mk.TEXT_VIEW_FACING, text="hello", scale=[0, 0, 0.3]),
        ev(1, ns="t", id=mk.MESH_RESOURCE, type=mk.MESH_RESOURCE, mesh_resource="package://p/m.stl"),
        ev(1, ns="t", id=mk.TRIANGLE_LIST, type=mk.TRIANGLE_LIST, points=pts[:3], scale=[2, 2, 2]),
    ]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    kinds = {t.marker_id: t.kind for t in tl.tracks}
    assert kinds == {i: mk.KIND_OF_TYPE[i] for i in range(12)}
    g = {t.marker_id: t.geometries[0] for t in tl.tracks}
    assert g[mk.LINE_STRIP].edges.tolist() == [[0, 1], [1, 2], [2, 3]]
    assert g[mk.LINE_LIST].edges.tolist() == [[0, 1], [2, 3]]
    np.testing.assert_allclose(tl.track("t", mk.LINE_STRIP).scale[1], [0.05, 0, 0])
    assert g[mk.CUBE_LIST].points.shape == (4, 3)
    assert g[mk.TRIANGLE_LIST].faces.tolist() == [[0, 1, 2]]
    np.testing.assert_allclose(g[mk.TRIANGLE_LIST].points[1], [2, 0, 0])  # scale applies to triangle points
    arrow = g[mk.ARROW].points
    np.testing.assert_allclose([arrow[:, 0].min(), arrow[:, 0].max()], [0, 2])  # pose arrow: scale.x = length
    np.testing.assert_allclose(np.abs(arrow[:, 1]).max(), 0.1)  # head diameter = scale.y
    assert g[mk.TEXT_VIEW_FACING].text == "hello"
    assert g[mk.MESH_RESOURCE].mesh_resource == "package://p/m.stl"


def test_arrow_from_two_points_uses_shaft_head_scale() -> None:
    tl = mk.build_marker_timeline(
        [ev(1, ns="a", id=0, type=mk.ARROW, points=[[1, 0, 0], [1, 0, 3]], scale=[0.1, 0.4, 0.5])],
        FRAMES, fixed_frame="map")
    v = tl.tracks[0].geometries[0].points.astype(np.float64)  # float32, as Blender stores vertices
    np.testing.assert_allclose([v[:, 2].min(), v[:, 2].max()], [0, 3], atol=1e-6)
    radius = np.hypot(v[:, 0] - 1, v[:, 1])
    np.testing.assert_allclose(radius.max(), 0.2, rtol=1e-6)                  # head diameter 0.4
    np.testing.assert_allclose(radius[v[:, 2] < 2.4].max(), 0.05, rtol=1e-6)  # shaft diameter 0.1 below the head


def test_colours_are_linearised_and_per_point_alpha_multiplies() -> None:
    tl = mk.build_marker_timeline(
        [ev(1, ns="c", id=0, color=[0.5, 0.5, 0.5, 0.5]),
         ev(1, ns="c", id=1, type=mk.POINTS, points=[[0, 0, 0], [1, 0, 0]], color=[1, 1, 1, 0.5],
            colors=[[1, 0, 0, 1], [0.5, 0, 0, 0.5]])],
        FRAMES, fixed_frame="map")
    np.testing.assert_allclose(tl.track("c", 0).color[1], [0.21404114, 0.21404114, 0.21404114, 0.5], rtol=1e-5)
    per_point = tl.track("c", 1).geometries[0].colors
    np.testing.assert_allclose(per_point[:, 0], [1.0, 0.21404114], rtol=1e-5)
    np.testing.assert_allclose(per_point[:, 3], [0.5, 0.25])
    np.testing.assert_allclose(tl.track("c", 1).color[1], [1, 1, 1, 1])


def test_identical_republished_geometry_is_stored_once_changed_geometry_per_version() -> None:
    same = [ev(t, ns="s", id=0, type=mk.LINE_STRIP, points=[[0, 0, 0], [1, 0, 0]]) for t in np.arange(0, 10, 0.1)]
    moving = [ev(t, ns="m", id=0, type=mk.LINE_STRIP, points=[[0, 0, 0], [1, t, 0]]) for t in range(10)]
    tl = mk.build_marker_timeline(same + moving, FRAMES, fixed_frame="map")
    assert len(tl.track("s", 0).geometries) == 1
    moving_track = tl.track("m", 0)
    assert len(moving_track.geometries) == 10
    assert moving_track.geometry_index.tolist() == [*range(10), 9]
    np.testing.assert_allclose(moving_track.geometries[moving_track.geometry_index[4]].points[1], [1, 4, 0])


def test_versions_never_shown_at_a_frame_cost_nothing() -> None:
    events = [ev(1.005 + k * 0.01, ns="b", id=0, type=mk.POINTS, points=[[k, 0, 0]]) for k in range(50)]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert len(tl.track("b", 0).geometries) == 1  # only the last one is alive at a frame


def test_huge_marker_is_thinned_with_one_warning() -> None:
    points = np.random.default_rng(0).random((1_000_000, 3))
    tl = mk.build_marker_timeline([ev(1, ns="h", id=0, type=mk.POINTS, points=points),
                                   ev(2, ns="h", id=0, type=mk.POINTS, points=points[::-1])],
                                  FRAMES, fixed_frame="map", max_points=100_000)
    assert sum("1000000 points" in p for p in tl.problems) == 1
    assert all(g.points.shape[0] <= 100_000 for g in tl.track("h", 0).geometries)


def test_name_clash_between_topics_gets_one_collection_per_topic() -> None:
    tl = mk.build_marker_timeline([ev(1, topic="/a", ns="n", id=1), ev(1, topic="/b", ns="n", id=1),
                                   ev(1, topic="/a", ns="n", id=2)], FRAMES, fixed_frame="map")
    assert sorted(tl.identities()) == ["markers/n/1@/a", "markers/n/1@/b", "markers/n/2"]


def test_runs_of_true() -> None:
    assert mk.runs_of_true(np.array([0, 1, 1, 0, 1], bool)).tolist() == [[1, 2], [4, 4]]
    assert mk.runs_of_true(np.zeros(3, bool)).shape == (0, 2)


def test_frame_stamps_must_be_sorted() -> None:
    with pytest.raises(ReplayError, match="non-decreasing"):
        mk.build_marker_timeline([], np.array([2, 1]), fixed_frame="map")


def test_non_finite_points_are_dropped_with_the_segments_that_use_them() -> None:
    nan = float("nan")
    tl = mk.build_marker_timeline(
        [ev(1, ns="n", id=0, type=mk.LINE_STRIP, points=[[0, 0, 0], [nan, 0, 0], [2, 0, 0], [3, 0, 0]]),
         ev(2, ns="n", id=0, type=mk.LINE_STRIP, points=[[0, 0, 0], [nan, 0, 0], [2, 0, 0], [3, 0, 0]])],
        FRAMES, fixed_frame="map")
    (geometry,) = tl.track("n", 0).geometries
    np.testing.assert_allclose(geometry.points[:, 0], [0, 2, 3])
    assert geometry.edges.tolist() == [[1, 2]]
    assert sum("non-finite points dropped" in p for p in tl.problems) == 1


def test_order_inside_one_message_counts() -> None:
    """A MarkerArray is applied in order: DELETEALL then ADD keeps the new marker, ADD then DELETEALL does not, and
    an identity given twice ends up as its last entry says."""
    tl = mk.build_marker_timeline(
        [ev(1, ns="a", id=1), ev(2, ns="", id=0, action=mk.DELETEALL), ev(2, ns="a", id=1, scale=[3, 3, 3]),
         ev(1, topic="/b", ns="b", id=1), ev(2, topic="/b", ns="b", id=1), ev(2, topic="/b", action=mk.DELETEALL),
         ev(3, topic="/c", ns="c", id=1), ev(3, topic="/c", ns="c", id=1, action=mk.DELETE),
         ev(3, topic="/d", ns="d", id=1, scale=[1, 1, 1]), ev(3, topic="/d", ns="d", id=1, scale=[2, 2, 2])],
        FRAMES, fixed_frame="map")
    assert alive(tl, "a", 1) == list(range(1, 11))
    np.testing.assert_allclose(tl.track("a", 1).scale[2], [3, 3, 3])
    assert alive(tl, "b", 1) == [1]
    with pytest.raises(ReplayError):
        tl.track("c", 1)  # added and deleted at the same instant: never shown
    np.testing.assert_allclose(tl.track("d", 1).scale[3], [2, 2, 2])


def _reference_alive(events: list[tuple[int, str, str, int, int, int]], stamps: np.ndarray
                     ) -> dict[tuple[str, str, int], list[bool]]:
    """RViz's semantics frame by frame: replay every event up to the frame, then apply lifetimes."""
    out: dict[tuple[str, str, int], list[bool]] = {}
    for f, stamp in enumerate(stamps.tolist()):
        alive_now: dict[tuple[str, str, int], tuple[int, int]] = {}
        for t, topic, ns, marker_id, action, life in events:
            if t > stamp:
                break
            key = (topic, ns, marker_id)
            if action == mk.ADD:
                alive_now[key] = (t, life)
            elif action == mk.DELETE:
                alive_now.pop(key, None)
            else:
                for k in [k for k in alive_now if k[0] == topic and (not ns or k[1] == ns)]:
                    del alive_now[k]
        for key, (t, life) in alive_now.items():
            if life == 0 or t + life > stamp:
                out.setdefault(key, [False] * stamps.size)[f] = True
    return out


@pytest.mark.parametrize("seed", range(12))
def test_random_add_delete_deleteall_lifetime_sequences_match_a_frame_by_frame_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    times = np.sort(rng.integers(0, 25, 60))
    events = []
    for t in times.tolist():
        action = int(rng.choice([mk.ADD, mk.ADD, mk.ADD, mk.DELETE, mk.DELETEALL]))
        ns = str(rng.choice(["a", "b", ""] if action == mk.DELETEALL else ["a", "b"]))
        life = int(rng.choice([0, 0, 1, 3, 7]))
        events.append((t, str(rng.choice(["/m", "/n"])), ns, int(rng.integers(0, 3)), action, life))
    stamps = np.arange(0, 30, 1)
    tl = mk.build_marker_timeline(
        [MarkerEvent(t, topic, marker(ns=ns, id=i, action=a, lifetime_ns=life))
         for t, topic, ns, i, a, life in events], stamps, fixed_frame="map")
    want = _reference_alive(events, stamps)
    got = {(t.topic, t.ns, t.marker_id): t.alive.tolist() for t in tl.tracks}
    assert {k: v for k, v in got.items() if any(v)} == {k: v for k, v in want.items() if any(v)}
    # fed out of time order (as a bag with unordered chunks would), the builder puts each topic back in order;
    # events of one time stay together (among equal times, arrival order is the order)
    chunks: list[list[tuple[int, str, str, int, int, int]]] = []
    for event in events:
        if chunks and (len(chunks[-1]) < 7 or chunks[-1][-1][0] == event[0]):
            chunks[-1].append(event)
        else:
            chunks.append([event])
    builder = mk.MarkerTimelineBuilder()
    for chunk in [chunks[i] for i in rng.permutation(len(chunks))]:
        builder.add(MarkerEvent(t, topic, marker(ns=ns, id=i, action=a, lifetime_ns=life))
                    for t, topic, ns, i, a, life in chunk)
    shuffled = builder.finish(stamps, fixed_frame="map")
    assert builder.out_of_order
    got = {(t.topic, t.ns, t.marker_id): t.alive.tolist() for t in shuffled.tracks}
    assert {k: v for k, v in got.items() if any(v)} == {k: v for k, v in want.items() if any(v)}


def test_a_geometry_shown_again_later_is_drawn_again_and_toggling_shapes_stay_distinct() -> None:
    a, b = [[0, 0, 0], [1, 0, 0]], [[0, 0, 0], [0, 1, 0]]
    tl = mk.build_marker_timeline([ev(t, ns="t", id=0, type=mk.LINE_STRIP, points=p)
                                   for t, p in zip(range(1, 7), [a, b, a, b, a, b], strict=True)],
                                  FRAMES, fixed_frame="map")
    track = tl.track("t", 0)
    shown = [track.geometries[i].points[1].tolist() for i in track.geometry_index[1:7]]
    assert shown == [p[1] for p in [a, b, a, b, a, b]]


def test_markers_with_ever_new_ids_each_get_their_track() -> None:
    """Object trackers publish markers with ever-increasing ids: every identity is its own track, the points right."""
    events = [ev(1 + k * 0.001, ns="obj", id=k, type=mk.LINE_STRIP, points=[[0, 0, 0], [k, 0, 0]], lifetime_ns=S)
              for k in range(3000)]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert len(tl.tracks) == 3000  # each lives 1 s from 1 s + k ms, so each is alive at one whole second
    for k, frame in ((0, 1), (500, 2), (2999, 4)):
        track = tl.track("obj", k)
        assert alive(tl, "obj", k) == [frame] and track.geometries[0].points[1].tolist() == [k, 0, 0]


def test_a_growing_trail_shows_its_length_at_every_frame() -> None:
    """A path drawn as a LINE_STRIP that gains a point per message: every length is its own geometry."""
    events = [ev(0.5 + 0.05 * k, ns="trail", id=0, type=mk.LINE_STRIP, points=[[i, 0, 0] for i in range(k + 1)])
              for k in range(200)]
    track = mk.build_marker_timeline(events, FRAMES, fixed_frame="map").track("trail", 0)
    for f in range(1, 11):
        k = (f * S - S // 2) // (S // 20)  # the last message at or before frame f
        geometry = track.geometries[track.geometry_index[f]]
        assert geometry.points.shape == (k + 1, 3) and geometry.points[-1, 0] == k
        assert geometry.edges.tolist() == [[i, i + 1] for i in range(k)]
    # the first frame (0 s) shows what arrived before the second (1 s): the strip of the message at 0.95 s
    assert track.geometries[track.geometry_index[0]].points.shape == (10, 3)


def test_markers_arriving_within_the_first_frame_show_on_it() -> None:
    events = [ev(0.000002, ns="map", id=0), ev(0.4, ns="goal", id=0), ev(0.6, ns="goal", id=0, action=mk.DELETE),
              ev(1.0, ns="late", id=0)]
    tl = mk.build_marker_timeline(events, FRAMES, fixed_frame="map")
    assert alive(tl, "map", 0) == list(range(11)) and alive(tl, "late", 0) == list(range(1, 11))
    assert "goal" not in {t.ns for t in tl.tracks}  # added and deleted before the second frame: never shown


def test_rows_of_several_messages_plan_like_one_block_per_message() -> None:
    from apollo_blender_core.session.decode.marker_events import MarkerBlock

    times = [0.5, 1.5, 2.5, 2.0, 4.5, 6.5]  # the fourth goes back in time
    messages = [[marker(ns="a", id=i, position=[k, i, 0], lifetime_ns=2 * S if i else 0) for i in range(3)]
                for k in range(len(times))]
    by_message = mk.MarkerTimelineBuilder()
    for t, markers in zip(times, messages, strict=True):
        by_message.add_block("/m", round(t * S), MarkerBlock.from_markers(markers))
    by_rows = mk.MarkerTimelineBuilder()
    for part in (slice(0, 2), slice(2, 6)):  # the step back lies inside the second part
        log_ns = np.repeat(np.round(np.array(times[part]) * S).astype(np.int64), 3)
        by_rows.add_rows("/m", log_ns, MarkerBlock.from_markers([m for ms in messages[part] for m in ms]))
    assert by_message.out_of_order and by_rows.out_of_order
    assert by_rows.num_events == by_message.num_events == 18
    want, got = (b.finish(FRAMES, fixed_frame="map") for b in (by_message, by_rows))
    assert [t.marker_id for t in got.tracks] == [t.marker_id for t in want.tracks] == [0, 1, 2]
    for g, w in zip(got.tracks, want.tracks, strict=True):
        np.testing.assert_array_equal(g.alive, w.alive)
        np.testing.assert_array_equal(g.T_fixed_marker, w.T_fixed_marker)
    assert alive(got, "a", 1) == [0, 1, 2, 3, 4, 5, 6, 7, 8]  # from the first frame: it arrived before the second
