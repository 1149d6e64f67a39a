"""Building URDDs: kinematic round trips for every shared robot, mesh modules, hulls, decompositions, bad meshes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import shared_data

from apollo_blender_core.cli import main as cli_main
from apollo_blender_core.errors import URDFError
from apollo_blender_core.model.mesh_files import load_mesh
from apollo_blender_core.urdd import MODULE_VERSIONS, ResourcesRootDirectory, build_urdd
from apollo_blender_core.urdd import decompose as dec
from apollo_blender_core.urdd.robots import load_robot

ROBOTS = {
    "fanuc": "fanuc/moveit_resources_fanuc_description/urdf/fanuc.urdf",
    "ur5": "ur5/ur_description/urdf/ur5.urdf",
    "panda": "panda/moveit_resources_panda_description/urdf/panda.urdf",
    "robotiq_2f_85": "robotiq_2f_85/robotiq_2f_85_gripper_visualization/urdf/robotiq_arg2f_85_model.urdf",
    "robotiq_2f_140": "robotiq_2f_140/robotiq_2f_140_gripper_visualization/urdf/robotiq_arg2f_140_model.urdf",
    "turtlebot3_burger": "turtlebot3_burger/turtlebot3_description/urdf/turtlebot3_burger.urdf",
    "pr2": "pr2/moveit_resources_pr2_description/urdf/robot.xml",
}


def _urdf(robot: str) -> Path:
    return shared_data("urdf", ROBOTS[robot])


def _random_q(robot_num_dofs: int, seed: int = 3) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (5, robot_num_dofs))


@pytest.mark.parametrize("robot_name", sorted(ROBOTS))
def test_kinematic_round_trip(robot_name: str, tmp_path: Path) -> None:
    source = load_robot(_urdf(robot_name))
    report = build_urdd(source, tmp_path, meshes=False, progress=False)
    sub = ResourcesRootDirectory(tmp_path).get_subdirectory(report.name)
    chain = sub.to_chain_numpy()
    assert chain.link_names == source.link_names
    assert chain.joint_names == source.joint_names
    assert chain.robot.dof_names == source.dof_names
    q = _random_q(source.num_dofs)
    np.testing.assert_allclose(chain.fk(chain.urdd_q(q)), source.fk(q), atol=1e-10)
    np.testing.assert_allclose(chain.robot.fk(q), source.fk(q), atol=1e-10)
    mimics = [j for j in source.joints if j.mimic is not None]
    for joint in mimics:  # mimic joints own no DoF in the generation we write
        assert sub.to_dof_module()["joint_idx_to_dof_idxs_mapping"][source.joint_index(joint.name)] == []
    for module, version in MODULE_VERSIONS.items():
        assert (sub.directory / module / "VERSION").read_text() == version


def test_fanuc_full_build_meshes_and_hulls(tmp_path: Path) -> None:
    urdf = _urdf("fanuc")
    report = build_urdd(urdf, tmp_path, decomposition=False, progress=False)
    assert report.plain_links == report.hull_links > 0 and not report.skipped
    sub = ResourcesRootDirectory(tmp_path).get_subdirectory(report.name)
    robot = sub.to_chain_numpy().robot
    assert (sub.directory / f"{report.name}.urdf").is_file()
    for index, link in enumerate(robot.links):
        plain = sub.mesh_paths("plain", index)
        if not link.visuals:
            assert plain == []
            continue
        assert plain and plain[0].suffix == ".glb"
        mesh = load_mesh(plain[0])
        assert mesh.normals is not None and mesh.colors is not None  # the URDF colour is baked in
        for fmt in ("obj", "stl"):
            other = load_mesh(sub.mesh_paths("plain", index, file_format=fmt)[0])
            np.testing.assert_allclose(other.bounds(), mesh.bounds(), atol=1e-6)
        hull = load_mesh(sub.mesh_paths("convex_hull", index)[0])
        tm = trimesh.Trimesh(hull.vertices, hull.faces, process=True)
        assert tm.is_watertight and tm.is_winding_consistent and tm.volume > 0
        # the hull contains every vertex of its mesh: no vertex is outside any face plane
        tri = hull.vertices[hull.faces]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        distance = np.einsum("vfk,fk->vf", mesh.vertices[:, None, :] - tri[None, :, 0, :], normals)
        assert distance.max() < 1e-5
        originals = sub.mesh_paths("original", index)
        assert [p.name for p in originals] == [Path(v.geometry.path).name for v in link.visuals]


def test_hull_and_plain_mesh_colours_follow_the_urdf(tmp_path: Path) -> None:
    report = build_urdd(_urdf("robotiq_2f_140"), tmp_path, decomposition=False, progress=False)
    sub = ResourcesRootDirectory(tmp_path).get_subdirectory(report.name)
    source = load_robot(_urdf("robotiq_2f_140"))
    index = source.link_index("robotiq_arg2f_base_link")
    rgba = source.links[index].visuals[0].rgba
    assert rgba is not None
    from apollo_blender_core.model.colors import srgb_to_linear

    plain = load_mesh(sub.mesh_paths("plain", index)[0])
    hull = load_mesh(sub.mesh_paths("convex_hull", index)[0])
    assert plain.rgba is not None and hull.rgba is not None
    np.testing.assert_allclose(plain.rgba, srgb_to_linear(rgba), atol=2 / 255)
    np.testing.assert_allclose(hull.rgba, plain.rgba, atol=2 / 255)


def _write_test_robot(folder: Path) -> Path:
    """A 4-link robot: an L-shaped (non-convex) STL, a flat STL, a broken STL and a box primitive."""
    meshes = folder / "meshes"
    meshes.mkdir(parents=True)
    a = trimesh.creation.box(extents=(0.3, 0.1, 0.1))
    a.apply_translation((0.15, 0.0, 0.0))
    b = trimesh.creation.box(extents=(0.1, 0.1, 0.3))
    b.apply_translation((0.0, 0.0, 0.15))
    trimesh.util.concatenate([a, b]).export(meshes / "ell.stl")
    trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], [[0, 1, 2]]).export(meshes / "flat.stl")
    (meshes / "broken.stl").write_bytes(b"solid nonsense\nthis is not an stl file at all\n")
    urdf = folder / "test_bot.urdf"
    urdf.write_text("""<?xml version="1.0"?>
<robot name="test_bot">
  <material name="teal"><color rgba="0 0.5 0.5 1"/></material>
  <link name="base"><visual><geometry><mesh filename="meshes/ell.stl"/></geometry>
    <material name="teal"/></visual></link>
  <link name="flat"><visual><geometry><mesh filename="meshes/flat.stl"/></geometry></visual></link>
  <link name="broken"><visual><geometry><mesh filename="meshes/broken.stl"/></geometry></visual></link>
  <link name="cube"><visual><origin xyz="0 0 0.1"/><geometry><box size="0.1 0.1 0.1"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="flat"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="base"/><child link="broken"/><axis xyz="1 0 0"/></joint>
  <joint name="j3" type="prismatic"><parent link="base"/><child link="cube"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
</robot>
""")
    return urdf


def test_degenerate_meshes_do_not_abort_the_build(tmp_path: Path) -> None:
    urdf = _write_test_robot(tmp_path / "src")
    report = build_urdd(urdf, tmp_path / "robots", decomposition=False, progress=False)
    skipped = {(s.link, s.what): s.reason for s in report.skipped}
    assert "flat" in skipped[("flat", "convex_hull")]
    assert ("broken", "plain") in skipped
    assert report.plain_links == 3 and report.hull_links == 2
    sub = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("test_bot")
    assert sub.mesh_paths("plain", 2) == [] and sub.mesh_paths("convex_hull", 1) == []
    bounds = sub.to_bounds_module()
    assert bounds is not None
    np.testing.assert_allclose(bounds["bounds"], [[-1, 1], [-2 * np.pi, 2 * np.pi], [0, 0.2]])
    assert "skipped convex_hull of link 'flat'" in report.summary()


def test_decomposition_pieces_are_convex_and_cached(tmp_path: Path) -> None:
    pytest.importorskip("vhacdx", reason="convex decomposition needs the vhacdx package")
    urdf = _write_test_robot(tmp_path / "src")
    cache = tmp_path / "cache"
    report = build_urdd(urdf, tmp_path / "robots", progress=False, cache_dir=cache, jobs=1)
    assert report.decomposition is not None and report.decomposition["library"] == "vhacdx"
    assert report.decomposition_links == 2 and report.cache_misses == 2 and report.cache_hits == 0
    assert "flat" in {s.link for s in report.skipped if s.what == "convex_decomposition"}
    sub = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("test_bot")
    module = json.loads((sub.directory / "mesh_modules/convex_decomposition_meshes_module/module.json").read_text())
    assert module["decomposition"]["parameters"] == dec.VHACD_PARAMETERS
    pieces = sub.mesh_paths("convex_decomposition", 0)
    assert len(pieces) >= 2  # an L is not convex
    source = load_mesh(sub.mesh_paths("plain", 0)[0])
    for path in pieces:
        piece = load_mesh(path)
        assert piece.colors is not None
        tri = piece.vertices[piece.faces]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        normals /= np.linalg.norm(normals, axis=1, keepdims=True) + 1e-300
        distance = np.einsum("vfk,fk->vf", piece.vertices[:, None, :] - tri[None, :, 0, :], normals)
        assert distance.max() < 1e-6  # convex: every vertex behind every face plane
        assert np.all(piece.bounds()[0] > source.bounds()[0] - 0.02)
    # unchanged inputs: the folder is reused as it is
    again = build_urdd(urdf, tmp_path / "robots", progress=False, cache_dir=cache, jobs=1)
    assert again.reused and again.decomposition_links == 2
    # forced rebuild in worker processes: every decomposition comes from the cache
    forced = build_urdd(urdf, tmp_path / "robots", progress=False, cache_dir=cache, jobs=2, force=True)
    assert not forced.reused and forced.cache_hits == 2 and forced.cache_misses == 0
    assert len(sub.mesh_paths("convex_decomposition", 0)) == len(pieces)


def test_decomposition_in_worker_processes_once_per_distinct_mesh(tmp_path: Path) -> None:
    pytest.importorskip("vhacdx", reason="convex decomposition needs the vhacdx package")
    urdf = _write_test_robot(tmp_path / "src")
    text = urdf.read_text().replace("</robot>", """
  <link name="base_twin"><visual><geometry><mesh filename="meshes/ell.stl"/></geometry></visual></link>
  <joint name="j4" type="fixed"><parent link="base"/><child link="base_twin"/></joint>
</robot>""")
    urdf.write_text(text)
    report = build_urdd(urdf, tmp_path / "robots", progress=False, cache_dir=None, jobs=2)
    assert report.decomposition_links == 3 and report.cache_misses == 2 and report.cache_hits == 1
    sub = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("test_bot")
    twin = sub.to_chain_numpy().link_names.index("base_twin")
    assert len(sub.mesh_paths("convex_decomposition", twin)) == len(sub.mesh_paths("convex_decomposition", 0))


def test_missing_decomposition_library_is_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(dec, "DECOMPOSITION_LIBRARY", "a_package_that_is_not_installed")
    urdf = _write_test_robot(tmp_path / "src")
    report = build_urdd(urdf, tmp_path / "robots", progress=False, cache_dir=None)
    assert report.decomposition is None and report.decomposition_links == 0
    assert any("not installed" in w for w in report.warnings)
    sub = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("test_bot")
    assert sub.mesh_paths("convex_decomposition", 0) == []
    assert sub.mesh_paths("convex_hull", 0)  # hulls are still made


def test_cli_build_and_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    urdf = _write_test_robot(tmp_path / "src")
    root = tmp_path / "robots"
    code = cli_main(["urdd", "build", str(urdf), "-o", str(root), "--name", "bot", "--no-decomposition",
                     "--quiet"])
    assert code == 0
    assert "URDD 'bot' written to" in capsys.readouterr().out
    assert cli_main(["urdd", "info", str(root / "bot")]) == 0
    out = capsys.readouterr().out
    assert "bot" in out and "3 DoFs" in out and "apollo-rust" in out
    assert cli_main(["urdd", "build", str(tmp_path / "missing.urdf"), "-o", str(root)]) == 1
    assert "error:" in capsys.readouterr().err
    assert cli_main(["urdd", "info", str(tmp_path)]) == 1
    assert "not a URDD robot folder" in capsys.readouterr().err


def test_original_dae_copies_keep_their_textures(tmp_path: Path) -> None:
    wheel = next(shared_data("urdf", "pr2").rglob("wheel.dae"))
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text(f'<robot name="wheel"><link name="w"><visual><geometry><mesh filename="file://{wheel}"/>'
                    "</geometry></visual></link></robot>")
    report = build_urdd(urdf, tmp_path / "robots", decomposition=False, progress=False)
    sub = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory(report.name)
    copy = sub.mesh_paths("original", 0)[0]
    assert copy.name == "wheel.dae" and (copy.parent / "wheel_color.tif").is_file()
    assert not (copy.parent / "wheel_normals.tif").exists()  # absent upstream: nothing to copy, no failure
    textured = load_mesh(copy)
    np.testing.assert_allclose(textured.colors, load_mesh(wheel).colors)


def test_odd_robot_names_get_a_clean_folder_that_reads_back(tmp_path: Path) -> None:
    text = _write_test_robot(tmp_path / "src").read_text().replace('name="test_bot"', 'name="test bot/v2"')
    odd = tmp_path / "src" / "odd.urdf"
    odd.write_text(text)
    report = build_urdd(odd, tmp_path / "robots", meshes=False, progress=False)
    assert report.directory.name == "test_bot_v2"
    sub = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("test bot/v2")
    assert sub.to_chain_numpy().robot.name == "test bot/v2"


def test_bad_source_is_a_urdf_error(tmp_path: Path) -> None:
    with pytest.raises(URDFError):
        build_urdd("<robot name='x'><link name='a'/><joint name='j' type='fixed'><parent link='a'/>"
                   "<child link='nope'/></joint></robot>", tmp_path, progress=False)
