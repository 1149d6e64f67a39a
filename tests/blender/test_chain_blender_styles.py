"""ChainBlender styling: colour/alpha/visibility per link or all (keyed with frame=), convex hulls and
decomposition pieces from a URDD, collision meshes, and ghost copies that share mesh datablocks."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from conftest import shared_data  # noqa: E402

from apollo_blender_core.blender.materials import MESH_COLORS_PROPERTY, SHARED_MATERIAL_NAME  # noqa: E402
from apollo_blender_core.blender.robot_objects import PIECE_PROPERTY, ChainBlender  # noqa: E402
from apollo_blender_core.errors import ReplayError, URDDError  # noqa: E402
from apollo_blender_core.urdd.robots import load_robot  # noqa: E402

_cache: dict[str, object] = {}


def ur5() -> object:
    if "ur5" not in _cache:
        _cache["ur5"] = load_robot(shared_data("urdf", "ur5", "ur_description", "urdf", "ur5.urdf"))
    return _cache["ur5"]


def ur5_chain() -> tuple[object, object]:
    from apollo_blender_core.urdd import ResourcesRootDirectory

    root = ResourcesRootDirectory(shared_data("urdd", "apollo-rust", "robots"))
    return root.get_subdirectory("ur5").to_chain_numpy(), root


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def test_plain_colour_alpha_and_visibility_keys_evaluate() -> None:
    blender_robot = ChainBlender.spawn(ur5())
    plain = blender_robot.mesh_objects("plain")
    assert len(plain) == 7 and all(not obj.hide_render for obj in plain)
    blender_robot.set_all_links_plain_mesh_color((0.0, 0.0, 1.0), frame=1)
    blender_robot.set_all_links_plain_mesh_alpha(0.25, frame=1)
    blender_robot.set_link_plain_mesh_color("forearm_link", (1.0, 0.0, 0.0, 1.0), frame=21)
    blender_robot.set_link_plain_mesh_visibility(1, False, frame=30)
    forearm = blender_robot.mesh_objects("plain", "forearm_link")[0]
    shoulder = blender_robot.mesh_objects("plain", 1)[0]
    scene = bpy.context.scene
    scene.frame_set(1)
    np.testing.assert_allclose(tuple(forearm.color), (0, 0, 1, 0.25), atol=1e-6)
    assert forearm[MESH_COLORS_PROPERTY] == 0.0
    scene.frame_set(11)  # halfway: colour and alpha fade linearly
    np.testing.assert_allclose(tuple(forearm.color), (0.5, 0, 0.5, 0.625), atol=1e-6)
    scene.frame_set(25)
    np.testing.assert_allclose(tuple(forearm.color), (1, 0, 0, 1), atol=1e-6)
    np.testing.assert_allclose(tuple(shoulder.color), (0, 0, 1, 0.25), atol=1e-6)
    assert not shoulder.hide_render
    scene.frame_set(30)
    assert shoulder.hide_render and shoulder.hide_viewport and not forearm.hide_render
    assert len(bpy.data.materials) == 1 and bpy.data.materials[0].name == SHARED_MATERIAL_NAME


def test_default_look_uses_mesh_colours() -> None:
    blender_robot = ChainBlender.spawn(ur5())
    for obj in blender_robot.mesh_objects("plain"):
        assert obj[MESH_COLORS_PROPERTY] == 1.0  # UR5 DAEs carry material colours
        assert "apollo_color" in obj.data.color_attributes


def test_ghosts_share_mesh_datablocks() -> None:
    first = ChainBlender.spawn(ur5())
    n_meshes = len(bpy.data.meshes)
    ghosts = [ChainBlender.spawn(ur5()) for _ in range(3)]
    assert len(bpy.data.meshes) == n_meshes
    for ghost in ghosts:
        assert [o.data for o in ghost.mesh_objects("plain")] == [o.data for o in first.mesh_objects("plain")]
    ghosts[0].set_all_links_plain_mesh_color((0, 1, 0))  # per-copy colour without new materials or meshes
    assert tuple(first.mesh_objects("plain")[0].color) != tuple(ghosts[0].mesh_objects("plain")[0].color)
    assert len(bpy.data.materials) == 1 and len(bpy.data.meshes) == n_meshes
    names = [first.name] + [g.name for g in ghosts]
    assert len(set(names)) == 4


def test_convex_hulls_and_decomposition_pieces_from_a_urdd() -> None:
    chain, root = ur5_chain()
    blender_robot = ChainBlender.spawn(chain, root)
    blender_robot.set_convex_hull_meshes_visibility(True)
    hulls = blender_robot.mesh_objects("convex_hull")
    assert len(hulls) == 7 and all(not obj.hide_render for obj in hulls)
    blender_robot.set_all_links_convex_hull_mesh_color((0.2, 0.6, 0.2))
    blender_robot.set_link_convex_hull_mesh_alpha("wrist_1_link", 0.3, frame=5)
    wrist = blender_robot.mesh_objects("convex_hull", "wrist_1_link")[0]
    bpy.context.scene.frame_set(5)
    assert wrist.color[3] == pytest.approx(0.3)
    pieces = blender_robot.mesh_objects("convex_decomposition", "upper_arm_link")
    assert len(pieces) == 8 and all(obj.hide_render for obj in pieces)  # built hidden
    blender_robot.set_link_convex_decomposition_mesh_visibility("upper_arm_link", True, pieces=[0, 2])
    blender_robot.set_link_convex_decomposition_mesh_color("upper_arm_link", (1, 0, 0), pieces=2)
    shown = sorted(int(obj[PIECE_PROPERTY]) for obj in pieces if not obj.hide_render)
    assert shown == [0, 2]
    red = [int(obj[PIECE_PROPERTY]) for obj in pieces if tuple(obj.color)[:3] == (1.0, 0.0, 0.0)]
    assert red == [2]
    blender_robot.set_all_links_convex_decomposition_mesh_alpha(0.5, pieces=[1])
    assert {round(obj.color[3], 3) for obj in pieces if int(obj[PIECE_PROPERTY]) == 1} == {0.5}
    # hull meshes sit in the link frame: their bounds lie within the plain mesh's bounds (plus a margin)
    plain = blender_robot.mesh_objects("plain", "upper_arm_link")[0]
    hull = blender_robot.mesh_objects("convex_hull", "upper_arm_link")[0]
    assert hull.parent == plain.parent == blender_robot.link_object("upper_arm_link")
    plain_v = np.array([v.co for v in plain.data.vertices])
    hull_v = np.array([v.co for v in hull.data.vertices])
    np.testing.assert_allclose(hull_v.min(0), plain_v.min(0), atol=5e-3)
    np.testing.assert_allclose(hull_v.max(0), plain_v.max(0), atol=5e-3)


def test_hulls_for_a_robot_come_from_the_resources_root() -> None:
    _, root = ur5_chain()
    robot = load_robot(shared_data("urdd", "apollo-rust", "robots", "ur5", "ur5.urdf"))
    blender_robot = ChainBlender.spawn(robot, root)
    blender_robot.set_convex_hull_meshes_visibility(True)
    assert len(blender_robot.mesh_objects("convex_hull")) == 7
    ghost = ChainBlender.spawn(robot, root)
    ghost.set_convex_hull_meshes_visibility(True)
    assert [o.data for o in ghost.mesh_objects("convex_hull")] == [o.data for o in
                                                                  blender_robot.mesh_objects("convex_hull")]


def test_collision_meshes_from_the_robot_model() -> None:
    blender_robot = ChainBlender.spawn(ur5())
    blender_robot.set_collision_meshes_visibility(True, frame=1)
    blender_robot.set_all_links_collision_mesh_color((1, 0.5, 0), frame=1)
    collision = blender_robot.mesh_objects("collision")
    assert len(collision) == 7
    assert all(obj.data != plain.data for obj, plain in zip(collision, blender_robot.mesh_objects("plain"),
                                                            strict=True))
    blender_robot.set_link_collision_mesh_visibility("shoulder_link", False, frame=10)
    scene = bpy.context.scene
    scene.frame_set(10)
    hidden = [obj["apollo_link"] for obj in collision if obj.hide_render]
    assert hidden == ["shoulder_link"]


def test_a_urdd_without_hulls_is_reported(tmp_path: object) -> None:
    from apollo_blender_core.urdd import ResourcesRootDirectory, build_urdd

    urdf = shared_data("urdf", "fanuc", "moveit_resources_fanuc_description", "urdf", "fanuc.urdf")
    report = build_urdd(urdf, tmp_path, meshes=False, progress=False)
    chain = ResourcesRootDirectory(tmp_path).get_subdirectory(report.name).to_chain_numpy()
    blender_robot = ChainBlender.spawn(chain)
    blender_robot.set_convex_hull_meshes_visibility(False)  # hiding nothing is fine
    with pytest.raises(URDDError, match="has no convex hull meshes"):
        blender_robot.set_convex_hull_meshes_visibility(True)


def test_bad_style_input_is_reported() -> None:
    blender_robot = ChainBlender.spawn(ur5())
    with pytest.raises(ReplayError, match="unknown mesh style 'wireframe'"):
        blender_robot.set_visibility("wireframe", True)
    with pytest.raises(ReplayError, match="3 or 4 finite numbers"):
        blender_robot.set_all_links_plain_mesh_color((1, 0))
    with pytest.raises(ReplayError, match=r"within 0\.\.1"):
        blender_robot.set_link_plain_mesh_alpha(1, 2.0)


def test_hulls_for_a_robot_without_urdd_are_built_on_demand(tmp_path: object, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("scipy", reason="build_urdd computes convex hulls with scipy (trimesh)")
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path))
    urdf = """<robot name="two_boxes"><link name="a"><visual><geometry><box size="0.2 0.2 0.2"/></geometry></visual>
      </link><link name="b"><visual><origin xyz="0 0 0.3"/><geometry><sphere radius="0.1"/></geometry></visual></link>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    blender_robot = ChainBlender.spawn(load_robot(urdf))
    blender_robot.set_convex_hull_meshes_visibility(True)
    hulls = blender_robot.mesh_objects("convex_hull")
    assert [obj["apollo_link"] for obj in hulls] == ["a", "b"]
    sphere_hull = np.array([v.co for v in hulls[1].data.vertices])
    np.testing.assert_allclose(sphere_hull.mean(0), [0, 0, 0.3], atol=0.02)  # in the link frame
    assert any((tmp_path / "urdd").iterdir())
    if importlib.util.find_spec("coacd") is not None:  # decompositions later rebuild the URDD with them
        blender_robot.set_convex_decomposition_meshes_visibility(True)
        pieces = blender_robot.mesh_objects("convex_decomposition")
        assert {obj["apollo_link"] for obj in pieces} == {"a", "b"}
        assert all(not obj.hide_render for obj in pieces)


def test_a_urdd_whose_mimic_joints_own_dofs_takes_its_own_state_vector(tmp_path: object) -> None:
    import json
    import shutil

    from apollo_blender_core.urdd import ResourcesRootDirectory

    source = shared_data("urdd", "apollo-resources", "robots", "robotiq_140")
    robots = tmp_path / "robots"  # type: ignore[operator]
    shutil.copytree(source, robots / "robotiq_140", ignore=shutil.ignore_patterns("mesh_modules"))
    (robots / "robotiq_140" / "mesh_modules").symlink_to(source / "mesh_modules")  # same files: cached meshes
    urdf_module = json.loads((robots / "robotiq_140" / "urdf_module" / "module.json").read_text())
    dof_path = robots / "robotiq_140" / "dof_module" / "module.json"
    dof = json.loads(dof_path.read_text())
    for j, joint in enumerate(urdf_module["joints"]):  # the older generation: every mimic joint owns a DoF
        if joint.get("mimic") and not dof["joint_idx_to_dof_idxs_mapping"][j]:
            dof["joint_idx_to_dof_idxs_mapping"][j] = [dof["num_dofs"]]
            dof["dof_idx_to_joint_idx_mapping"].append(j)
            dof["num_dofs"] += 1
    dof_path.write_text(json.dumps(dof))
    chain = ResourcesRootDirectory(robots).get_subdirectory("robotiq_140").to_chain_numpy()
    assert chain.num_dofs > chain.robot.num_dofs == 1
    blender_robot = ChainBlender.spawn(chain)
    q_chain = chain.urdd_q(np.array([0.4]))
    blender_robot.set_state(q_chain)  # the paper's way: a state sized by chain.dof_module.num_dofs
    np.testing.assert_allclose(blender_robot.state, [0.4])
    blender_robot.keyframe_discrete_trajectory(np.stack([q_chain, chain.urdd_q(np.array([0.1]))]))
    bpy.context.scene.frame_set(2)
    fk = chain.robot.fk(np.array([0.1]))
    for i, obj in enumerate(blender_robot.link_objects):
        np.testing.assert_allclose(np.array(obj.matrix_world), fk[i], atol=1e-5)


def test_mesh_coloured_links_carry_their_mean_colour_for_workbench() -> None:
    from apollo_blender_core.blender.mesh import mean_color

    blender_robot = ChainBlender.spawn(ur5())
    for obj in blender_robot.mesh_objects("plain"):
        np.testing.assert_allclose(tuple(obj.color)[:3], mean_color(obj.data), atol=1e-6)
    assert max(blender_robot.mesh_objects("plain", "upper_arm_link")[0].color[:3]) < 0.3  # UR5's dark blue-grey


def test_clear_animation_and_remove_keep_what_others_use() -> None:
    first, second = ChainBlender.spawn(ur5()), ChainBlender.spawn(ur5())
    first.keyframe_trajectory([1, 5], np.zeros((2, 6)))
    first.set_all_links_plain_mesh_alpha(0.5, frame=1)
    first.clear_animation()
    assert all(obj.animation_data is None for obj in first.collection.objects)
    assert len(bpy.data.actions) == 0
    n_objects = len(second.collection.objects)
    first.remove()
    assert first.name not in bpy.data.collections
    assert len(bpy.data.objects) == n_objects
    assert all(obj.data is not None and len(obj.data.vertices) for obj in second.mesh_objects("plain"))
    second.remove()
    assert len(bpy.data.objects) == 0 and len(bpy.data.meshes) == 0
