"""Live paths, polygons, poses, pose arrays, odometry and maps, from real serialised messages: a newer message of a
topic is shown on the objects, meshes and images the view already shows (no data-block created), to the same
geometry and texture as a view built afresh from that message, also when the path, the pose array or the map
changes size."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from support.textures import assert_saved_with_its_pixels, image_of
from test_live_engine import world_points

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from apollo_blender_core.live.mirror import Mirror, RobotBuilder  # noqa: E402

TYPES = {"path": "nav_msgs/msg/Path", "polygon": "geometry_msgs/msg/PolygonStamped",
         "pose": "geometry_msgs/msg/PoseStamped", "poses": "geometry_msgs/msg/PoseArray",
         "odom": "nav_msgs/msg/Odometry", "map": "nav_msgs/msg/OccupancyGrid"}


def message(kind: str, variant: int, size: int | None = None) -> bytes:
    """The ``variant``-th synthetic message of ``kind`` in the frame ``map``; ``size``: that many poses of a path
    or pose array, or a ``size`` x ``size - 3`` cell map."""
    from rclpy.serialization import serialize_message

    from apollo_blender_ros.testing.synthetic_displays import DisplaySizes, display_message

    sizes = DisplaySizes() if size is None or kind != "map" else DisplaySizes(map=(size, size - 3))
    built = display_message(kind, variant, sizes)
    built.header.frame_id = "map"
    if size is not None and kind in ("path", "poses"):
        built.poses = built.poses[:size]
    return bytes(serialize_message(built))


def shown(kind: str, *messages: bytes, name: str) -> tuple[Any, Mirror]:
    """A live view ``name`` that showed ``messages`` of ``kind`` one after the other, and its mirror."""
    from apollo_blender_core.blender.live import LiveView

    mirror = Mirror(RobotBuilder(log=lambda line: None), fixed_frame="map")
    view = LiveView(name)
    for data in messages:
        show(view, mirror, kind, data)
    return view, mirror


def show(view: Any, mirror: Mirror, kind: str, data: bytes) -> list[Any]:
    mirror.feed("displays", f"/{kind}", [data], now_ns=0, msgtype=TYPES[kind])
    view.apply(mirror.frame(0))
    return view.display_objects(f"/{kind}")


def built_afresh(kind: str, *messages: bytes, name: str) -> list[Any]:
    """The objects of a new view that shows only the frame after ``messages`` (an odometry trail keeps several)."""
    from apollo_blender_core.blender.live import LiveView

    mirror = Mirror(RobotBuilder(log=lambda line: None), fixed_frame="map")
    for data in messages:
        mirror.feed("displays", f"/{kind}", [data], now_ns=0, msgtype=TYPES[kind])
        frame = mirror.frame(0)
    view = LiveView(name)
    view.apply(frame)
    return view.display_objects(f"/{kind}")


def assert_looks_alike(objects: list[Any], built: list[Any]) -> None:
    """The same evaluated world geometry (and texture, for a textured plane) as objects built afresh."""
    assert len(objects) == len(built)
    for obj, fresh in zip(objects, built, strict=True):
        assert np.allclose(world_points(obj), world_points(fresh), atol=1e-6), obj.name
        if obj.data.materials and obj.data.materials[0].node_tree is not None and any(
                node.type == "TEX_IMAGE" for node in obj.data.materials[0].node_tree.nodes):
            image, fresh_image = image_of(obj), image_of(fresh)
            assert tuple(image.size) == tuple(fresh_image.size)
            assert np.array_equal(np.array(image.pixels[:]), np.array(fresh_image.pixels[:])), obj.name


@pytest.mark.parametrize("kind", list(TYPES))
def test_a_newer_message_is_shown_on_the_same_objects_and_data(kind: str) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    messages = [message(kind, variant) for variant in range(4)]
    view, mirror = shown(kind, messages[0], name="updated")
    before = view.display_objects(f"/{kind}")
    data_before = [obj.data for obj in before]
    images_before = [image_of(obj) for obj in before] if kind == "map" else []
    blocks = (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.images), len(bpy.data.materials))
    for data in messages[1:]:
        assert show(view, mirror, kind, data) == before
    assert [obj.data for obj in before] == data_before
    assert (len(bpy.data.objects), len(bpy.data.meshes), len(bpy.data.images), len(bpy.data.materials)) == blocks
    if kind == "map":
        assert [image_of(obj) for obj in before] == images_before
    assert_looks_alike(before, built_afresh(kind, *messages, name="fresh"))
    first = built_afresh(kind, messages[0], name="first")  # what an update that changed nothing would show
    assert any(len(world_points(a)) != len(world_points(b)) or not np.allclose(world_points(a), world_points(b))
               for a, b in zip(before, first, strict=True)) or kind == "map"
    if kind == "map":
        assert not np.array_equal(np.array(image_of(before[0]).pixels[:]), np.array(image_of(first[0]).pixels[:]))


@pytest.mark.parametrize(("kind", "sizes"), [("path", (20, 7, 12)), ("poses", (10, 3, 6)), ("map", (40, 12, 25))])
def test_a_path_pose_array_or_map_of_another_size_is_rewritten_in_place(kind: str, sizes: tuple[int, ...]) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    view, mirror = shown(kind, message(kind, 0, sizes[0]), name="resized")
    before = view.display_objects(f"/{kind}")
    data_before = [obj.data for obj in before]
    for variant, size in enumerate(sizes[1:], start=1):
        objects = show(view, mirror, kind, message(kind, variant, size))
        assert objects == before and [obj.data for obj in objects] == data_before
        assert_looks_alike(objects, built_afresh(kind, message(kind, variant, size), name=f"fresh {size}"))
        if kind == "map":
            assert tuple(image_of(objects[0]).size) == (size, size - 3)
        else:
            assert len(objects[0].data.vertices) == size


def test_a_rewritten_map_is_saved_with_its_new_cells(tmp_path: Any) -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    view, _ = shown("map", message("map", 0), message("map", 5, 12), name="saved")
    (plane,) = view.display_objects("/map")
    assert_saved_with_its_pixels(plane, tmp_path / "live.blend", (12, 9))
