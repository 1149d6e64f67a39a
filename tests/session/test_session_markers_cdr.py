"""The fast Marker/MarkerArray CDR decoder agrees with rosbags' deserialize_cdr, on both Marker layouts."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.session.decode.marker_events import Marker, marker_from_message
from apollo_blender_core.session.decode.markers_cdr import decode_marker_messages

HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
FOXY = get_typestore(Stores.ROS2_FOXY)


def make_marker(store: Any, i: int, *, n_points: int, n_colors: int = 0, text: str = "", ns: str = "paths") -> Any:
    T = store.types
    fields: dict[str, Any] = {
        "header": T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=3, nanosec=i), frame_id="/world"),
        "ns": ns,
        "id": i,
        "type": 4 if n_points else 9,
        "action": 2 if i % 7 == 3 else 0,
        "pose": T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=1.0 + i, y=2.0, z=3.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(i / 10), w=np.cos(i / 10)),
        ),
        "scale": T["geometry_msgs/msg/Vector3"](x=0.01 * i, y=0.2, z=0.3),
        "color": T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.5, b=i / 100, a=0.75),
        "lifetime": T["builtin_interfaces/msg/Duration"](sec=1, nanosec=500),
        "frame_locked": bool(i % 2),
        "points": [T["geometry_msgs/msg/Point"](x=float(k), y=float(i), z=0.5 * k) for k in range(n_points)],
        "colors": [T["std_msgs/msg/ColorRGBA"](r=0.1 * k, g=0.2, b=0.3, a=1.0) for k in range(n_colors)],
        "text": text,
        "mesh_resource": "package://x/m.dae" if i == 5 else "",
        "mesh_use_embedded_materials": i == 5,
    }
    if "texture_resource" in dict(store.fielddefs["visualization_msgs/msg/Marker"][1]):
        fields["texture_resource"] = ""
        fields["texture"] = T["sensor_msgs/msg/CompressedImage"](
            header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""),
            format="",
            data=np.zeros(0, np.uint8),
        )
        fields["uv_coordinates"] = []
        fields["mesh_file"] = T["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8))
    return T["visualization_msgs/msg/Marker"](**fields)


def assert_same(got: Marker, want: Marker) -> None:
    for name in Marker.__slots__:
        a, b = getattr(got, name), getattr(want, name)
        if isinstance(b, np.ndarray):
            np.testing.assert_allclose(np.asarray(a, dtype=np.float64), b, err_msg=name)
        else:
            assert a == b, name


@pytest.mark.parametrize("store", [HUMBLE, FOXY], ids=["humble-layout", "foxy-layout"])
@pytest.mark.parametrize(
    ("n_points", "n_colors", "varying_text"),
    [(50, 0, False), (3, 3, False), (0, 0, True), (1, 0, False)],  # (1, 0): 8-byte-odd size, decoded in pairs
)
def test_marker_array_matches_rosbags(store: Any, n_points: int, n_colors: int, varying_text: bool) -> None:
    markers = [
        make_marker(store, i, n_points=n_points, n_colors=n_colors, text=f"t{i:03d}" if varying_text else "label")
        for i in range(40)
    ]
    array = store.types["visualization_msgs/msg/MarkerArray"](markers=markers)
    raw = bytes(store.serialize_cdr(array, "visualization_msgs/msg/MarkerArray"))
    textured = store is HUMBLE
    events = decode_marker_messages("/m", [raw], [123], is_array=True, textured=textured)
    assert len(events) == 40
    assert all(e.log_time_ns == 123 and e.topic == "/m" for e in events)
    want = [marker_from_message(m) for m in store.deserialize_cdr(raw, "visualization_msgs/msg/MarkerArray").markers]
    for event, expected in zip(events, want, strict=True):
        assert_same(event.marker, expected)
    assert events[0].marker.frame_id == "world"  # leading slash dropped, as for TF frames


def test_wrong_layout_hint_is_corrected() -> None:
    raw = bytes(HUMBLE.serialize_cdr(make_marker(HUMBLE, 5, n_points=2), "visualization_msgs/msg/Marker"))
    (event,) = decode_marker_messages("/m", [raw], [1], is_array=False, textured=False)
    assert event.marker.mesh_resource == "package://x/m.dae" and event.marker.mesh_use_embedded_materials
    raw = bytes(FOXY.serialize_cdr(make_marker(FOXY, 5, n_points=2), "visualization_msgs/msg/Marker"))
    (event,) = decode_marker_messages("/m", [raw], [1], is_array=False, textured=True)
    assert event.marker.mesh_resource == "package://x/m.dae"
    np.testing.assert_allclose(event.marker.points, [[0, 5, 0], [1, 5, 0.5]])


def test_mixed_marker_shapes_in_one_array() -> None:
    shapes = [50] * 10 + [2] * 5 + [0] + [50] * 10
    markers = [make_marker(HUMBLE, i, n_points=n) for i, n in enumerate(shapes)]
    raw = bytes(HUMBLE.serialize_cdr(HUMBLE.types["visualization_msgs/msg/MarkerArray"](markers=markers),
                                     "visualization_msgs/msg/MarkerArray"))
    events = decode_marker_messages("/m", [raw], [0], is_array=True, textured=True)
    assert [e.marker.points.shape[0] for e in events] == shapes
    assert [e.marker.id for e in events] == list(range(len(shapes)))


def test_garbage_is_counted_not_raised() -> None:
    problems: list[str] = []
    events = decode_marker_messages("/m", [b"\x00\x01\x00\x00\xff\xff"], [0], is_array=True, problems=problems)
    assert events == []
    assert problems == ["1 marker message(s) on /m could not be decoded: skipped"]


def test_pairwise_runs_keep_array_order() -> None:
    """The run decoder's two-marker unit (for layouts whose alignment alternates) interleaves back in order."""
    from apollo_blender_core.session.decode import markers_cdr

    markers = [make_marker(HUMBLE, i, n_points=i % 2 + 1) for i in range(10, 31)]  # alternating shapes
    raw = bytes(HUMBLE.serialize_cdr(HUMBLE.types["visualization_msgs/msg/MarkerArray"](markers=markers),
                                     "visualization_msgs/msg/MarkerArray"))
    _, a = markers_cdr._parse_marker(raw, 8, True)
    _, b = markers_cdr._parse_marker(raw, a.next_start, True)
    assert (b.next_start - a.start) % 8 == 0
    run, _, _ = markers_cdr._parse_run(raw, [a, b], 19, b.next_start, b.embedded + 1)
    assert run is not None and len(run) >= 18  # the unit and at least 8 more pairs, ragged point counts
    assert isinstance(run.points, list)
    out = run.markers()
    want = [marker_from_message(m) for m in markers[: len(out)]]
    for got, expected in zip(out, want, strict=True):
        assert_same(got, expected)
    events = decode_marker_messages("/m", [raw], [0], is_array=True, textured=True)
    assert [e.marker.id for e in events] == list(range(10, 31))
