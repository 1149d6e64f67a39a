"""Planning a whole scene (pure): framing points on sampled frames, mesh bounds from file headers, the files of
marker meshes, plan_scene on a recorded session; the Blender layer imports none of the session-reading planners."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from support.import_graph import ImportGraph
from support.ros_messages import S, T, cdr, header, joint_state, point, sliding_base

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.planning import markers as mk
from apollo_blender_core.planning.framing import (
    link_bounds,
    marker_points,
    robot_points,
    sample_frame_indices,
)
from apollo_blender_core.planning.replay_plan import RobotMotion
from apollo_blender_core.planning.scene_plan import marker_resource_files, plan_scene
from apollo_blender_core.session import Marker, MarkerEvent, SessionWriter
from apollo_blender_core.urdd.robots import load_robot

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000 * S
ARM_URDF = """<robot name="arm">
  <link name="base"><visual><origin xyz="0 0 0.05"/><geometry><box size="0.2 0.2 0.1"/></geometry></visual></link>
  <link name="upper"><visual><origin xyz="0 0 0.25"/><geometry><cylinder radius="0.05" length="0.5"/></geometry>
    </visual></link>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""


@pytest.fixture(scope="module")
def arm() -> Any:
    return load_robot(ARM_URDF)


def test_frames_are_sampled_evenly_with_both_ends() -> None:
    indices = sample_frame_indices(18_001, 60)
    assert len(indices) == 60 and indices[0] == 0 and indices[-1] == 18_000
    assert np.all(np.diff(indices) > 0) and np.ptp(np.diff(indices)) <= 1
    np.testing.assert_array_equal(sample_frame_indices(5, 60), np.arange(5))
    assert sample_frame_indices(0).size == 0


def test_link_boxes_come_from_primitives_and_their_origins(arm: Any) -> None:
    base, upper = link_bounds(arm)
    np.testing.assert_allclose(base, [[-0.1, -0.1, 0.0], [0.1, 0.1, 0.1]])
    np.testing.assert_allclose(upper, [[-0.05, -0.05, 0.0], [0.05, 0.05, 0.5]])


def test_robot_points_follow_the_joints_and_the_base(arm: Any) -> None:
    frames = 11
    T_fixed_root = np.tile(np.eye(4), (frames, 1, 1))
    T_fixed_root[:, 0, 3] = np.arange(frames)  # the base slides 1 m per frame along x
    motion = RobotMotion(arm, np.full((frames, 1), np.pi / 2), T_fixed_root, True)
    points = robot_points(motion, link_bounds(arm), sample_frame_indices(frames, 3))  # frames 0, 5 and 10
    # the arm turned +90 degrees about y lies along +x, 0.1 m up: x in [k, k + 0.5], z in [0.05, 0.15]
    np.testing.assert_allclose(points.min(axis=0), [-0.1, -0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(points.max(axis=0), [10.5, 0.1, 0.15], atol=1e-12)
    per_frame = points.reshape(3, 2 * 8, 3)  # three frames, two links, eight corners
    np.testing.assert_allclose(per_frame[:, :, 0].min(axis=1), [-0.1, 4.9, 9.9], atol=1e-12)
    np.testing.assert_allclose(per_frame[:, :, 0].max(axis=1), [0.5, 5.5, 10.5], atol=1e-12)


def _event(t_s: float, **kw: Any) -> MarkerEvent:
    kw.setdefault("frame_id", "map")
    for key in ("position", "scale", "points"):
        if key in kw:
            kw[key] = np.asarray(kw[key], dtype=np.float64)
    return MarkerEvent(round(t_s * S), "/markers", Marker(**kw))


def test_marker_points_enclose_each_kind_where_it_is_alive() -> None:
    frames = np.arange(0, 5) * S
    events = [
        _event(0, ns="cube", id=0, type=mk.CUBE, position=[1, 0, 0], scale=[0.2, 0.4, 0.6]),
        _event(0, ns="line", id=0, type=mk.LINE_STRIP, scale=[0.1, 0, 0], points=[[0, 0, 0], [2, 0, 0]]),
        _event(0, ns="text", id=0, type=mk.TEXT_VIEW_FACING, text="abcd", scale=[0, 0, 0.2], position=[0, 5, 0]),
        _event(0, ns="slide", id=0, type=mk.SPHERE, frame_id="base", frame_locked=True, scale=[1, 1, 1]),
        _event(1.2, ns="brief", id=0, type=mk.CUBE, position=[50, 0, 0]),  # alive between frames only
        _event(1.6, ns="brief", id=0, action=mk.DELETE),
    ]
    timeline = mk.build_marker_timeline(events, frames, fixed_frame="map", lookup_many=sliding_base)
    points = marker_points(timeline, np.arange(5))
    cube = points[np.all(np.abs(points - [1, 0, 0]) < [0.11, 0.21, 0.31], axis=1)]
    np.testing.assert_allclose([cube.min(axis=0), cube.max(axis=0)], [[0.9, -0.2, -0.3], [1.1, 0.2, 0.3]])
    # across: half the text width (0.5 * 0.6 * 4 characters, times its height) either way; up: its height either way
    text = points[points[:, 1] > 4]
    np.testing.assert_allclose(text.max(axis=0) - text.min(axis=0), [0.48, 0.48, 0.4])
    assert points[:, 0].min() == pytest.approx(-0.5) and points[:, 0].max() == pytest.approx(4.5)  # sphere at 4 s
    assert points[:, 0].max() < 50  # the brief cube is on no sampled frame
    only_first = marker_points(timeline, np.array([0]))
    assert only_first[:, 0].max() == pytest.approx(2.05)  # the line's end, half its width out


def test_marker_mesh_files_from_attachments_packages_and_paths(tmp_path: Path) -> None:
    uris = ["package://att/meshes/m.stl", "package://pkg/x.stl", "file:///abs/y.stl", "rel/z.stl",
            "package://unknown/w.stl", "http://example.com/v.stl"]
    events = [_event(0, ns="m", id=i, type=mk.MESH_RESOURCE, mesh_resource=uri) for i, uri in enumerate(uris)]
    timeline = mk.build_marker_timeline(events, np.array([0, S]), fixed_frame="map")
    files = marker_resource_files(timeline, {uris[0]: b"solid m\nendsolid m\n"}, {"pkg": Path("/pkgs/pkg")},
                                  tmp_path)
    assert sorted(files) == sorted(uris[:4])
    assert files[uris[0]].read_bytes() == b"solid m\nendsolid m\n" and tmp_path in files[uris[0]].parents
    assert files[uris[1]] == Path("/pkgs/pkg/x.stl")
    assert files[uris[2]] == Path("/abs/y.stl") and files[uris[3]] == Path("rel/z.stl")
    assert marker_resource_files(mk.build_marker_timeline([], np.array([0]), fixed_frame="map"), {}, {},
                                 tmp_path) == {}


def _marker_array(t: int, *, mesh: str) -> bytes:
    def marker(marker_id: int, marker_type: int, x: float, resource: str = "") -> Any:
        return T["visualization_msgs/msg/Marker"](
            header=header(t, "base"), ns="m", id=marker_id, type=marker_type, action=0,
            pose=T["geometry_msgs/msg/Pose"](position=point(x, 0, 0),
                                             orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0,
                                                                                           w=1.0)),
            scale=T["geometry_msgs/msg/Vector3"](x=1.0, y=1.0, z=1.0),
            color=T["std_msgs/msg/ColorRGBA"](r=1.0, g=0.5, b=0.0, a=1.0),
            lifetime=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False, points=[],
            colors=[], texture_resource="", texture=T["sensor_msgs/msg/CompressedImage"](
                header=header(0), format="", data=np.zeros(0, np.uint8)), uv_coordinates=[], text="",
            mesh_resource=resource, mesh_file=T["visualization_msgs/msg/MeshFile"](filename="",
                                                                                   data=np.zeros(0, np.uint8)),
            mesh_use_embedded_materials=False)

    array = T["visualization_msgs/msg/MarkerArray"](markers=[marker(0, 1, 3.0), marker(1, 10, -3.0, mesh)])
    return cdr(array, "visualization_msgs/msg/MarkerArray")


def write_session(path: Path, *, robot: bool = True, markers: bool = True) -> Path:
    """1 s of joint states; the arm's description; a cube at x = 3 and an attached STL marker mesh at x = -3."""
    import trimesh

    mesh_uri = "package://parts/meshes/part.stl"
    with SessionWriter(path) as writer:
        if robot:
            rd = writer.add_topic("/robot_description", "std_msgs/msg/String", qos={"durability": "transient_local"})
            writer.write(rd, cdr(T["std_msgs/msg/String"](data=ARM_URDF), "std_msgs/msg/String"), T0)
        js = writer.add_topic("/joint_states", "sensor_msgs/msg/JointState")
        for k in range(11):
            writer.write(js, joint_state(T0 + k * S // 10, ["shoulder"], [0.1 * k]), T0 + k * S // 10)
        if markers:
            writer.add_asset(mesh_uri, bytes(trimesh.creation.box(extents=(0.5, 0.5, 0.5)).export(file_type="stl")))
            mk_topic = writer.add_topic("/markers", "visualization_msgs/msg/MarkerArray")
            writer.write(mk_topic, _marker_array(T0, mesh=mesh_uri), T0)
    return path


def test_plan_scene_prepares_everything_without_blender(tmp_path: Path) -> None:
    started: list[str] = []
    plan = plan_scene(write_session(tmp_path / "run.mcap"), cache_dir=tmp_path / "cache", stage=started.append)
    assert started == ["read", "robot", "plan"] and list(plan.timings_s) == started
    assert [s.robot.name for s in plan.robot_sources] == ["arm"] and plan.chains[0] is not None
    assert plan.replay.num_frames == 31 and (plan.camera, plan.look) == ("auto", "studio")
    (mesh_file,) = plan.resources.values()
    assert mesh_file.is_file() and (tmp_path / "cache") in mesh_file.parents
    framing = plan.framing
    assert framing is not None and framing.frame_numbers[0] == 1 and framing.frame_numbers[-1] == 31
    lo, hi = framing.points.min(axis=0), framing.points.max(axis=0)
    np.testing.assert_allclose([lo[0], hi[0]], [-3.25, 3.5], atol=1e-6)  # the marker mesh and the cube
    # the arm's box corner tilting up with it is highest at 0.1 rad (frame 4): 0.1 + 0.5 cos q + 0.05 sin q
    assert hi[2] == pytest.approx(0.1 + 0.5 * np.cos(0.1) + 0.05 * np.sin(0.1), abs=1e-9)
    assert framing.start_points[:, 2].max() == pytest.approx(0.6, abs=1e-9)  # upright on the first frame
    assert plan_scene(tmp_path / "run.mcap", cache_dir=tmp_path / "cache", camera="none", look="none").framing is None


def test_plan_scene_refuses_what_it_cannot_replay(tmp_path: Path) -> None:
    with pytest.raises(ReplayError, match="nothing to replay"):
        plan_scene(write_session(tmp_path / "empty.mcap", robot=False, markers=False), cache_dir=tmp_path)
    with pytest.raises(ReplayError, match="unknown look 'neon'"):
        plan_scene(tmp_path / "empty.mcap", look="neon")


def test_the_blender_layer_imports_no_session_reading_planner() -> None:
    graph = ImportGraph(ROOT, ["apollo_blender_core"])
    readers = ("apollo_blender_core.planning.scene_plan", "apollo_blender_core.planning.marker_stream",
               "apollo_blender_core.planning.replay_robots", "apollo_blender_core.session")
    bad = [str(imp) for imp in graph.imports if imp.importer.startswith("apollo_blender_core.blender")
           and any(imp.target == r or imp.target.startswith(r + ".") for r in readers)]
    assert bad == []
    assert any(imp.importer == "apollo_blender_core.blender.replay_scene" for imp in graph.imports)  # it was read
