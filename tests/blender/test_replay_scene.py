"""Replayed scenes on the bpy wheel: markers keyed visible exactly while alive, at the right pose; robots follow FK."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from support.ros_messages import sliding_base  # noqa: E402

from apollo_blender_core.blender.markers import build_marker_objects  # noqa: E402
from apollo_blender_core.planning import markers as mk  # noqa: E402
from apollo_blender_core.session import Marker, MarkerEvent  # noqa: E402

S = 1_000_000_000
FRAMES = np.arange(0, 11) * S  # frame k (Blender frame k + 1) shows k seconds


def ev(t_s: float, topic: str = "/markers", **kw: Any) -> MarkerEvent:
    kw.setdefault("frame_id", "map")
    for key in ("position", "scale", "color", "points", "colors"):
        if key in kw:
            kw[key] = np.asarray(kw[key], dtype=np.float64)
    return MarkerEvent(round(t_s * S), topic, Marker(**kw))




@pytest.fixture
def empty_scene() -> Any:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    return bpy.context.scene


def build(events: list[MarkerEvent], scene: Any) -> dict[str, Any]:
    timeline = mk.build_marker_timeline(events, FRAMES, fixed_frame="map", lookup_many=sliding_base)
    return build_marker_objects(timeline, np.arange(1, 12), scene.collection)


def state(scene: Any, obj: Any, frame: int) -> tuple[bool, np.ndarray, int]:
    """(visible, world translation, evaluated vertex count) of ``obj`` at ``frame``."""
    scene.frame_set(frame)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    visible = not obj.hide_render and not obj.hide_viewport
    count = len(obj.evaluated_get(depsgraph).data.vertices) if visible and obj.type == "MESH" else 0
    return visible, np.array(obj.matrix_world.translation), count


def visible_frames(scene: Any, obj: Any) -> list[int]:
    return [f for f in range(1, 12) if state(scene, obj, f)[0]]


def test_add_replace_delete_and_lifetime_by_visibility(empty_scene: Any) -> None:
    collections = build([
        ev(1, ns="a", id=1, position=[1, 0, 0]), ev(4, ns="a", id=1, position=[2, 0, 0]),   # ADD then replace
        ev(6, ns="a", id=1, action=mk.DELETE),
        ev(2, ns="l", id=1, lifetime_ns=2 * S),                                              # lifetime 2 s
    ], empty_scene)
    assert sorted(collections) == ["markers/a/1", "markers/l/1"]
    cube = collections["markers/a/1"].objects[0]
    assert visible_frames(empty_scene, cube) == [2, 3, 4, 5, 6]  # shown from 1 s, deleted at 6 s
    np.testing.assert_allclose(state(empty_scene, cube, 3)[1], [1, 0, 0])
    np.testing.assert_allclose(state(empty_scene, cube, 5)[1], [2, 0, 0])
    assert len(collections["markers/a/1"].objects) == 1  # the replace reused the object
    assert visible_frames(empty_scene, collections["markers/l/1"].objects[0]) == [3, 4]


def test_deleteall_by_namespace(empty_scene: Any) -> None:
    collections = build([ev(1, ns="a", id=1), ev(1, ns="b", id=1), ev(3, ns="a", action=mk.DELETEALL),
                         ev(5, ns="", action=mk.DELETEALL)], empty_scene)
    assert visible_frames(empty_scene, collections["markers/a/1"].objects[0]) == [2, 3]
    assert visible_frames(empty_scene, collections["markers/b/1"].objects[0]) == [2, 3, 4, 5]


def test_frame_locked_follows_and_unlocked_stays(empty_scene: Any) -> None:
    collections = build([ev(2, ns="f", id=1, frame_id="base", frame_locked=True, position=[0, 1, 0]),
                         ev(2, ns="s", id=1, frame_id="base", position=[0, 1, 0])], empty_scene)
    locked, placed = collections["markers/f/1"].objects[0], collections["markers/s/1"].objects[0]
    for frame in (3, 6, 11):
        np.testing.assert_allclose(state(empty_scene, locked, frame)[1], [frame - 1, 1, 0], atol=1e-6)
        np.testing.assert_allclose(state(empty_scene, placed, frame)[1], [2, 1, 0], atol=1e-6)


def test_changing_line_strip_is_one_object_whose_geometry_follows_the_frame(empty_scene: Any) -> None:
    events = [ev(t, ns="path", id=0, type=mk.LINE_STRIP, scale=[0.02, 0, 0],
                 points=[[0, 0, 0], [1, 0, 0], [1, float(t), 0]][: 2 + (t % 2)]) for t in range(1, 11)]
    collections = build(events, empty_scene)
    objects = list(collections["markers/path/0"].objects)
    assert len(objects) == 1
    line = objects[0]
    counts = [state(empty_scene, line, f)[2] for f in range(2, 12)]
    # three points (two segments) on odd seconds, two points on even ones; tubes of 8 sections per point
    assert counts == [3 * 8 if t % 2 else 2 * 8 for t in range(1, 11)]
    empty_scene.frame_set(6)
    mesh = line.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    co = np.array([v.co[:] for v in mesh.vertices])
    np.testing.assert_allclose(co[:, 1].max(), 5, atol=1e-4)  # the 5 s version: its tip at y = 5
    np.testing.assert_allclose(co[:, 0].max(), 1 + 0.01, atol=1e-4)  # a tube of diameter scale.x = 0.02


def test_cube_list_points_and_per_point_colours(empty_scene: Any) -> None:
    collections = build([ev(1, ns="c", id=0, type=mk.CUBE_LIST, points=[[0, 0, 0], [1, 0, 0]],
                            colors=[[1, 0, 0, 1], [0, 1, 0, 1]], scale=[0.1, 0.1, 0.1])], empty_scene)
    obj = collections["markers/c/0"].objects[0]
    assert state(empty_scene, obj, 3)[2] == 16  # two cubes of 8 vertices
    mesh = obj.evaluated_get(bpy.context.evaluated_depsgraph_get()).data
    co = np.array([v.co[:] for v in mesh.vertices])
    np.testing.assert_allclose([co[:, 0].min(), co[:, 0].max()], [-0.05, 1.05], atol=1e-6)
    assert "apollo_color" in mesh.attributes
    assert obj["apollo_mesh_colors"] == 1.0


def test_text_marker_gets_one_object_per_distinct_text(empty_scene: Any) -> None:
    collections = build([ev(1, ns="t", id=0, type=mk.TEXT_VIEW_FACING, text="one", scale=[0, 0, 0.2]),
                         ev(3, ns="t", id=0, type=mk.TEXT_VIEW_FACING, text="two", scale=[0, 0, 0.2]),
                         ev(5, ns="t", id=0, type=mk.TEXT_VIEW_FACING, text="one", scale=[0, 0, 0.2])], empty_scene)
    texts = sorted(collections["markers/t/0"].objects, key=lambda o: o.data.body)
    assert [o.data.body for o in texts] == ["one", "two"]
    assert visible_frames(empty_scene, texts[0]) == [2, 3, 6, 7, 8, 9, 10, 11]
    assert visible_frames(empty_scene, texts[1]) == [4, 5]
    np.testing.assert_allclose(texts[0].scale, [0.2, 0.2, 0.2])


# ----------------------------------------------------------------------------------------------------------------
# proofs on real bags


PR2_PACKAGES = ("urdf", "pr2", "moveit_resources_pr2_description", "urdf")


def _expected_q(session: Any, robot: Any, stamps_ns: np.ndarray) -> np.ndarray:
    """The bag's joint state at each stamp: per joint, linear between the messages around it (held outside).

    Several messages logged at the same time (a third of this bag) count as the last of them: the state the
    robot had reached at that time."""
    traj = session.joint_states
    last_of_equal = np.concatenate([traj.stamps_ns[1:] != traj.stamps_ns[:-1], [True]])
    t = traj.stamps_ns[last_of_equal].astype(np.float64)
    q = np.tile(robot.zero_configuration(), (len(stamps_ns), 1))
    for j, name in enumerate(traj.names):
        if name in robot.dof_names:
            column = traj.positions[last_of_equal, j]
            ok = np.isfinite(column)
            q[:, robot.dof_names.index(name)] = np.interp(stamps_ns.astype(np.float64), t[ok], column[ok])
    return q


@pytest.mark.parametrize("bag", [("ros1", "pr2_joint_states", "joint_states_indexed.bag"),
                                 ("derived", "pr2_joint_states_mcap"), ("derived", "pr2_joint_states_sqlite3")],
                         ids=["ros1", "ros2-mcap", "ros2-sqlite3"])
def test_pr2_bag_links_follow_fk_of_the_bag_joint_states(bag: tuple[str, ...], tmp_path: Any) -> None:
    from conftest import shared_data

    from apollo_blender_core.blender.replay_scene import apply_scene_plan, frame_stamp_ns
    from apollo_blender_core.planning.replay_plan import ReplayOptions
    from apollo_blender_core.planning.scene_plan import plan_scene
    from apollo_blender_core.session import read_session

    path = shared_data("bags", *bag)
    options = ReplayOptions(fps=10, start_s=2.0, end_s=6.0)
    if bag[0] == "ros1":  # no description in the bag: the URDF and its meshes are given
        urdf = shared_data("bags", "ros1", "pr2_joint_states", "pr2.urdf")
        packages = {"pr2_description": shared_data(*PR2_PACKAGES)}
        plan = plan_scene(path, options, urdf=urdf, package_paths=packages, cache_dir=tmp_path, camera="none",
                          look="none")
    else:  # the re-encodings carry the URDF on /robot_description (meshes absent: links are bare frames)
        plan = plan_scene(path, options, cache_dir=tmp_path, camera="none", look="none")
        assert any("of 37 meshes not found" in p for p in plan.problems)
    result = apply_scene_plan(plan)
    scene, robot = result.scene, result.plan.robots[0].robot
    chain_blender = result.built.robots[0]
    assert scene.frame_start == 1 and scene.frame_end == 41 and scene.render.fps == 10
    session = read_session(path)
    frames = [1, 7, 18, 33, 41]
    stamps = np.array([frame_stamp_ns(scene, f) for f in frames])
    np.testing.assert_array_equal(stamps, session.start_ns + np.array([2.0, 2.6, 3.7, 5.2, 6.0]) * S)
    expected = robot.fk(_expected_q(session, robot, stamps))  # (frames, links, 4, 4)
    for k, frame in enumerate(frames):
        scene.frame_set(frame)
        for i, link in enumerate(robot.link_names):
            actual = np.array(chain_blender.link_object(link).matrix_world)
            np.testing.assert_allclose(actual, expected[k, i], atol=1e-5, err_msg=f"{link} at frame {frame}")


TURTLE_URDF = """<robot name="turtle"><link name="turtle1"/><link name="shell"/>
  <joint name="shell_joint" type="fixed"><parent link="turtle1"/><child link="shell"/></joint></robot>"""


def test_turtlesim_tf_drives_the_base(tmp_path: Any) -> None:
    from conftest import shared_data

    from apollo_blender_core.blender.replay_scene import apply_scene_plan, frame_stamp_ns
    from apollo_blender_core.planning.replay_plan import ReplayOptions
    from apollo_blender_core.planning.scene_plan import plan_scene
    from apollo_blender_core.session import read_session

    path = shared_data("bags", "ros1", "turtlesim_tf", "example.bag")
    urdf = tmp_path / "turtle.urdf"
    urdf.write_text(TURTLE_URDF)
    result = apply_scene_plan(plan_scene(path, ReplayOptions(fps=5), urdf=urdf, cache_dir=tmp_path, camera="none",
                                         look="none"))
    assert result.plan.fixed_frame == "world" and result.plan.robots[0].base_from_tf
    scene, turtle = result.scene, result.built.robots[0]
    tf = read_session(path).tf
    positions = []
    for frame in (1, 20, 60, scene.frame_end):
        scene.frame_set(frame)
        expected = tf.lookup("world", "turtle1", frame_stamp_ns(scene, frame))
        actual = np.array(turtle.link_object("turtle1").matrix_world)
        np.testing.assert_allclose(actual, expected, atol=1e-5)
        positions.append(actual[:3, 3])
    assert np.ptp(np.array(positions), axis=0).max() > 0.5  # it really moved


def test_marker_cube_bag_shows_the_cube_in_its_frame(tmp_path: Any) -> None:
    from conftest import shared_data

    from apollo_blender_core.blender.replay_scene import apply_scene_plan
    from apollo_blender_core.planning.scene_plan import plan_scene
    from apollo_blender_core.session import read_session

    path = shared_data("bags", "ros1", "markers", "only-a-cube.bag")
    result = apply_scene_plan(plan_scene(path, cache_dir=tmp_path, camera="none", look="none"))
    session = read_session(path)
    collection = result.built.marker_collections["markers//0"]
    cube = collection.objects[0]
    scene = result.scene
    scene.frame_set(scene.frame_end)
    assert not cube.hide_render
    fixed = result.plan.fixed_frame
    expected = session.tf.lookup(fixed, "parent_frame", session.markers[0].marker.stamp_ns)
    np.testing.assert_allclose(np.array(cube.matrix_world), expected, atol=1e-6)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    co = np.array([v.co[:] for v in cube.evaluated_get(depsgraph).data.vertices])
    np.testing.assert_allclose(co.max(axis=0) - co.min(axis=0), [1, 1, 1], atol=1e-6)  # scale 1 m cube
    np.testing.assert_allclose(cube.color, [0, 0, 1, 0.5], atol=1e-6)  # sRGB blue stays blue, alpha 0.5


def test_mesh_resource_marker_loads_its_mesh_and_scales_it(empty_scene: Any, tmp_path: Any) -> None:
    import trimesh

    stl = tmp_path / "part.stl"
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(stl)
    collections = build([ev(1, ns="m", id=0, type=mk.MESH_RESOURCE, mesh_resource=f"file://{stl}",
                            scale=[2, 1, 0.5], position=[0, 0, 1]),
                         ev(1, ns="m", id=1, type=mk.MESH_RESOURCE, mesh_resource="package://nowhere/x.stl")],
                        empty_scene)
    (part,) = collections["markers/m/0"].objects
    assert visible_frames(empty_scene, part) == list(range(2, 12))
    empty_scene.frame_set(3)
    np.testing.assert_allclose(part.scale, [2, 1, 0.5])
    np.testing.assert_allclose(np.array(part.matrix_world.translation), [0, 0, 1])
    assert len(part.data.vertices) >= 8
    assert len(collections["markers/m/1"].objects) == 0  # unresolvable: reported, not crashed on
