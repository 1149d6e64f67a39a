"""Live MESH_RESOURCE markers resolve their URIs as replay does: ``package://`` through the package paths, then the
ament index, ``file://`` and plain paths as written; a URI that names no file is warned about once and the marker
is not drawn (as in RViz), never an exception. With real rclpy messages, a real publisher process on the isolated
loopback domain and a real Blender scene."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_live_engine import Traffic, make_live_robot, matched, step_until, traffic_env

pytest.importorskip("rclpy", reason="needs rclpy (the ROS 2 Kilted wheels in .venv)")
bpy = pytest.importorskip("bpy", reason="needs Blender as a Python module")

from apollo_blender_core.live.marker_mirror import MarkerMirror  # noqa: E402
from apollo_blender_core.planning.markers import MESH_RESOURCE  # noqa: E402
from apollo_blender_ros.live.engine import LiveEngine, LiveSettings  # noqa: E402

STL = (b"solid m\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\n"
       b"endsolid m\n")


def mesh_marker(ident: int, uri: str) -> Any:
    from visualization_msgs.msg import Marker

    m = Marker(ns="mesh", id=ident, type=Marker.MESH_RESOURCE, action=Marker.ADD, mesh_resource=uri)
    m.header.frame_id = "map"
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.color.a = 1.0
    return m


def test_mesh_resource_uris_resolve_as_in_replay(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import MarkerArray

    mine = tmp_path / "mine" / "meshes"
    indexed = tmp_path / "prefix" / "share" / "indexed_pkg" / "meshes"
    for folder in (mine, indexed):
        folder.mkdir(parents=True)
        (folder / "m.stl").write_bytes(STL)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    uris = ["package://my_pkg/meshes/m.stl", "package://indexed_pkg/meshes/m.stl", f"file://{mine / 'm.stl'}",
            str(mine / "m.stl"), "package://nowhere/m.stl", f"file://{tmp_path / 'gone.stl'}"]
    warnings: list[str] = []
    mirror = MarkerMirror(package_paths={"my_pkg": tmp_path / "mine"}, log=warnings.append)
    data = bytes(serialize_message(MarkerArray(markers=[mesh_marker(i, uri) for i, uri in enumerate(uris)])))
    for now_ns in (0, 1):  # sent twice: still one warning per URI
        mirror.feed("/m", [data], is_array=True, now_ns=now_ns, lookup=lambda t, s: np.eye(4), fixed_frame="map")
    files = {ident: Path(marker.geometry.mesh_resource) for (_, _, ident), marker in mirror.markers.items()}
    assert files == {0: mine / "m.stl", 1: (indexed / "m.stl").resolve(), 2: mine / "m.stl", 3: mine / "m.stl"}
    assert all(path.is_file() for path in files.values())
    assert len(warnings) == 2 and all(w.startswith("warning: MESH_RESOURCE") for w in warnings)
    assert "'package://nowhere/m.stl'" in warnings[0] and "gone.stl" in warnings[1]
    assert len(mirror.report.messages) == 2


def test_a_live_package_uri_mesh_is_drawn_from_the_package_paths(
        tmp_path: Path, ros_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> None:
    from apollo_blender_core.blender.live import LiveView
    from apollo_blender_ros.testing.live_traffic import SHOWCASE_MARKERS, SHOWCASE_POINTS, SHOWCASE_SCAN

    live_robot = make_live_robot(tmp_path_factory)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    package, package_dir = live_robot["package"], live_robot["package_dir"]
    topics = (SHOWCASE_MARKERS, SHOWCASE_POINTS, SHOWCASE_SCAN)  # the publisher starts once all three match
    engine = LiveEngine(LiveSettings(topics=topics, fixed_frame="map",
                                     package_paths={package: package_dir}), log=lambda line: None)
    traffic = Traffic(tmp_path, traffic_env(ros_env, live_robot), "--duration", "0.5", "--joint-rate", "0",
                      "--showcase-rate", "10", "--showcase-mesh", f"package://{package}/meshes/tool.stl")
    engine.connect()
    view = LiveView()
    key = (SHOWCASE_MARKERS, "showcase", MESH_RESOURCE)
    try:
        step_until(engine, lambda f: matched(engine, set(topics)), "the showcase publishers")
        traffic.go.touch()
        step_until(engine, lambda f: key in f.markers and view.marker_object(key) is not None, "the mesh marker",
                   view=view)
    finally:
        traffic.close()
        engine.close()
    obj = view.marker_object(key)
    assert obj.type == "MESH" and not obj.hide_viewport
    vertices = np.array([v.co[:] for v in obj.data.vertices])
    assert np.allclose(np.ptp(vertices, axis=0), (0.05, 0.05, 0.02))  # the tool's box (write_robot)
    assert not [p for p in view.problems if "MESH_RESOURCE" in p]
