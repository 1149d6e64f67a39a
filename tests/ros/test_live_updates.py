"""Live updates of changing markers and displays, from real serialised messages: of one step's MarkerArrays only
the newest version of each marker counts (when all are ADDs), a marker re-sent unchanged is not redrawn, and the
view updates a changing text, a per-point-coloured list and a point cloud on the objects and data it already
shows, to the same result as a view built afresh."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_live_engine import world_points

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from apollo_blender_core.live.marker_mirror import MarkerMirror  # noqa: E402
from apollo_blender_core.live.mirror import Mirror, RobotBuilder  # noqa: E402


def line(ident: int, x: float, action: int = 0) -> Any:
    from geometry_msgs.msg import Point
    from visualization_msgs.msg import Marker

    m = Marker(ns="n", id=ident, type=Marker.LINE_STRIP, action=action)
    m.header.frame_id = "map"
    m.pose.orientation.w = 1.0
    m.scale.x = 0.1
    m.color.a = 1.0
    m.points = [Point(x=x, y=float(k), z=0.0) for k in range(4)]
    return m


def array(*markers: Any) -> bytes:
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import MarkerArray

    return bytes(serialize_message(MarkerArray(markers=list(markers))))


def test_one_steps_arrays_apply_as_if_fed_one_by_one() -> None:
    def fed(*steps: list[bytes]) -> tuple[MarkerMirror, list[Any]]:
        mirror, changes = MarkerMirror(), []
        for datas in steps:
            mirror.feed("/m", datas, is_array=True, now_ns=0, lookup=lambda t, s: np.eye(4), fixed_frame="map")
            changes.append(mirror.take_changes())
        return mirror, changes

    messages = [array(line(1, 0.0), line(2, 0.0)), array(line(1, 1.0)), array(line(2, 2.0), line(3, 0.0))]
    together, _ = fed(messages)
    apart, _ = fed(*[[m] for m in messages])
    assert sorted(together.markers) == sorted(apart.markers) == [("/m", "n", 1), ("/m", "n", 2), ("/m", "n", 3)]
    for key, marker in apart.markers.items():
        assert np.array_equal(together.markers[key].geometry.points, marker.geometry.points), key
    assert together.markers[("/m", "n", 1)].geometry.points[0, 0] == 1.0
    # a DELETE among them: applied in order
    deleted, _ = fed([*messages, array(line(1, 0.0, action=2))])
    assert sorted(deleted.markers) == [("/m", "n", 2), ("/m", "n", 3)]
    # re-sent unchanged: nothing to redraw; one point moved: that marker only
    _, changes = fed([messages[0]], [messages[0]], [array(line(1, 0.0), line(2, 5.0))])
    assert changes[1] == ([], []) and changes[2] == ([("/m", "n", 2)], [])


def test_the_view_updates_changing_markers_and_displays_in_place() -> None:
    from rclpy.serialization import serialize_message

    from apollo_blender_core.blender.live import LiveView
    from apollo_blender_core.planning.markers import CUBE_LIST, TEXT_VIEW_FACING
    from apollo_blender_ros.testing.live_traffic import (
        SHOWCASE_MARKERS,
        SHOWCASE_POINTS,
        showcase_display,
        showcase_markers,
    )
    from apollo_blender_ros.testing.synthetic_displays import DisplaySizes, display_message

    def mirror_at(variant: int) -> tuple[Mirror, Any]:
        mirror = Mirror(RobotBuilder(log=lambda line: None), fixed_frame="map")
        return mirror, feed(mirror, variant)

    def feed(mirror: Mirror, variant: int) -> Any:
        mirror.feed("marker_arrays", SHOWCASE_MARKERS, [bytes(serialize_message(showcase_markers(variant, "")))],
                    now_ns=0)
        mirror.feed("displays", SHOWCASE_POINTS, [bytes(serialize_message(showcase_display("cloud", variant)))],
                    now_ns=0, msgtype="sensor_msgs/msg/PointCloud2")
        return mirror.frame(0)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    text, cubes = (SHOWCASE_MARKERS, "showcase", TEXT_VIEW_FACING), (SHOWCASE_MARKERS, "showcase", CUBE_LIST)
    mirror, frame = mirror_at(0)
    view = LiveView("updated")
    view.apply(frame)
    before = {"text": view.marker_object(text), "cubes": view.marker_object(cubes),
              "cloud": view.display_objects(SHOWCASE_POINTS)[0]}
    data_before = {name: obj.data.name for name, obj in before.items()}
    for variant in (1, 2, 3):
        view.apply(feed(mirror, variant))
    after = {"text": view.marker_object(text), "cubes": view.marker_object(cubes),
             "cloud": view.display_objects(SHOWCASE_POINTS)[0]}
    assert after == before and {name: obj.data.name for name, obj in after.items()} == data_before
    assert after["text"].data.body == "live 3"

    fresh = LiveView("fresh")
    fresh.apply(mirror_at(3)[1])
    pairs = [(view.marker_object(key), fresh.marker_object(key)) for key in frame.markers]
    pairs.append((after["cloud"], fresh.display_objects(SHOWCASE_POINTS)[0]))
    for shown, built in pairs:
        assert np.allclose(world_points(shown), world_points(built), atol=1e-6), shown.name
        assert np.allclose(np.array(shown.color), np.array(built.color)), shown.name
    colors = [np.array([c.color[:] for c in obj.data.color_attributes[0].data]) for obj in (after["cubes"],
              fresh.marker_object(cubes))]
    assert np.allclose(colors[0], colors[1]) and len(colors[0]) == 6

    # a cloud of another size: the same mesh, rewritten
    smaller = display_message("cloud", 7, DisplaySizes(scan_rays=90, cloud_points=120))
    smaller.header.frame_id = "map"
    mirror.feed("displays", SHOWCASE_POINTS, [bytes(serialize_message(smaller))], now_ns=0,
                msgtype="sensor_msgs/msg/PointCloud2")
    view.apply(mirror.frame(0))
    cloud = view.display_objects(SHOWCASE_POINTS)[0]
    assert cloud == after["cloud"] and cloud.data.name == data_before["cloud"]
    assert len(world_points(cloud)) == 120 and len(cloud.data.attributes["apollo_start"].data) == 120
