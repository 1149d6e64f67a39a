"""Reading the URDDs the original APOLLO tools wrote (both generations) and checking them against their URDFs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_data

from apollo_blender_core.errors import KinematicsError, URDDError, URDFError
from apollo_blender_core.model.link_meshes import link_visual_mesh
from apollo_blender_core.urdd import ResourcesRootDirectory, robot_from_urdd
from apollo_blender_core.urdd.robots import load_robot

FIXTURES = [
    ("apollo-rust", "ur5", "ur5.urdf", "apollo-rust"),
    ("apollo-resources", "ur5", "ur5.urdf", "apollo-resources"),
    ("apollo-resources", "robotiq_140", "robotiq_140.urdf", "apollo-resources"),
]


def _root(generation: str) -> Path:
    return shared_data("urdd", generation, "robots")


@pytest.mark.parametrize(("generation", "name", "urdf", "expected_generation"), FIXTURES)
def test_fixture_fk_equals_bundled_urdf(generation: str, name: str, urdf: str, expected_generation: str) -> None:
    sub = ResourcesRootDirectory(_root(generation)).get_subdirectory(name)
    assert sub.generation == expected_generation
    chain = sub.to_chain_numpy()
    reference = load_robot(_root(generation) / name / urdf)
    assert chain.link_names == reference.link_names
    assert chain.dof_module.num_dofs == reference.num_dofs
    q = np.random.default_rng(7).uniform(-1.0, 1.0, (4, 3, chain.num_dofs))
    poses = chain.fk(q)
    assert poses.shape == (4, 3, len(reference.link_names), 4, 4)
    np.testing.assert_allclose(poses, reference.fk(chain.robot_q(q)), atol=1e-12)
    # the Robot read from the URDD agrees too, and load_robot takes the folder
    np.testing.assert_allclose(load_robot(sub.directory).fk(chain.robot_q(q)), poses, atol=1e-12)


def test_mesh_paths_per_kind() -> None:
    sub = ResourcesRootDirectory(_root("apollo-rust")).get_subdirectory("ur5")
    plain = sub.mesh_paths("plain", 0)
    assert [p.name for p in plain] == ["base.stl"] and plain[0].is_file()
    assert [p.suffix for p in sub.mesh_paths("original", 2)] == [".dae"]
    pieces = sub.mesh_paths("convex_decomposition", 1)
    assert len(pieces) == 6 and all(p.is_file() for p in pieces)
    assert sub.mesh_paths("convex_hull", 7) == []  # ee_link has no visual
    assert sub.mesh_paths("plain", 0, file_format="glb") == []  # the fixture keeps only STL copies
    with pytest.raises(URDDError, match="unknown mesh kind 'hulls'"):
        sub.mesh_paths("hulls", 0)
    with pytest.raises(URDDError, match="link index 11 out of range"):
        sub.mesh_paths("plain", 11)
    old = ResourcesRootDirectory(_root("apollo-resources")).get_subdirectory("robotiq_140")
    assert old.mesh_paths("original", 4) == []  # a null entry in the older generation
    assert old.mesh_paths("original", 0)[0].suffix == ".stl"


def test_urdd_robot_uses_the_urdd_original_meshes() -> None:
    folder = _root("apollo-rust") / "ur5"
    robot = robot_from_urdd(folder)
    geometry = robot.links[1].visuals[0].geometry
    assert geometry.path is not None and geometry.path.is_relative_to(folder.resolve())
    mesh = link_visual_mesh(robot, "shoulder_link")
    assert mesh is not None and mesh.n_faces > 1000 and mesh.colors is not None
    # a URDD holds no collision meshes: one note says so, and they are not counted as missing
    assert not any(uri.endswith("collision/base.stl") for uri in robot.missing_meshes)
    assert any("7 collision meshes of the URDF are not in the URDD" in w for w in robot.warnings)
    package = shared_data("urdf", "ur5", "ur_description")
    with_collisions = robot_from_urdd(folder, package_paths={"ur_description": package})
    assert not with_collisions.missing_meshes


def test_mimic_joint_owning_a_dof_follows_its_leader(tmp_path: Path) -> None:
    """apollo-resources URDDs may give mimic joints a DoF of their own; it is ignored, as by the original tools."""
    source = _root("apollo-resources") / "robotiq_140"
    root = tmp_path / "robots"
    shutil.copytree(source, root / "robotiq_140", ignore=shutil.ignore_patterns("link_shapes_modules"))
    urdf = json.loads((source / "urdf_module" / "module.json").read_text())
    mapping: list[list[int]] = []
    dof_to_joint: list[int] = []
    for index, joint in enumerate(urdf["joints"]):
        if joint["joint_type"] == "Fixed":
            mapping.append([])
        else:
            mapping.append([len(dof_to_joint)])
            dof_to_joint.append(index)
    dof = {"num_dofs": len(dof_to_joint), "dof_idx_to_joint_idx_mapping": dof_to_joint,
           "joint_idx_to_dof_idxs_mapping": mapping}
    (root / "robotiq_140" / "dof_module" / "module.json").write_text(json.dumps(dof))
    chain = ResourcesRootDirectory(root).get_subdirectory("robotiq_140").to_chain_numpy()
    assert chain.num_dofs == 6 and chain.robot.num_dofs == 1
    q = np.zeros(6)
    q[0] = 0.4
    q[1:] = 9.0  # the mimic joints' own DoFs: ignored
    np.testing.assert_allclose(chain.fk(q), chain.robot.fk([0.4]), atol=1e-12)
    q_urdd = chain.urdd_q([0.4])
    np.testing.assert_allclose(q_urdd[0], 0.4)
    np.testing.assert_allclose(chain.robot_q(q_urdd), [0.4])


def _minimal_copy(tmp_path: Path) -> Path:
    source = _root("apollo-rust") / "ur5"
    root = tmp_path / "robots"
    for module in ("urdf_module", "dof_module", "chain_module"):
        shutil.copytree(source / module, root / "ur5" / module)
    return root


def test_only_required_modules_are_needed(tmp_path: Path) -> None:
    root = _minimal_copy(tmp_path)
    sub = ResourcesRootDirectory(root).get_subdirectory("ur5")
    chain = sub.to_chain_numpy()
    assert chain.num_dofs == 6
    assert sub.mesh_paths("plain", 0) == [] and sub.to_bounds_module() is None
    assert ResourcesRootDirectory(root).robot_names() == ["ur5"]


def test_versions_newer_minor_refused_newer_patch_warned(tmp_path: Path) -> None:
    root = _minimal_copy(tmp_path)
    version = root / "ur5" / "urdf_module" / "VERSION"
    version.write_text("0.0.9")
    sub = ResourcesRootDirectory(root).get_subdirectory("ur5")
    sub.to_chain_numpy()
    assert any("0.0.9" in w for w in sub.warnings)
    version.write_text("0.1.0")
    with pytest.raises(URDDError, match=r"urdf_module of URDD 'ur5' has version 0\.1\.0, newer than"):
        ResourcesRootDirectory(root).get_subdirectory("ur5").to_chain_numpy()


def test_bad_urdds_give_clear_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    root = _minimal_copy(tmp_path)
    with pytest.raises(URDDError, match=r"no robot 'panda' in URDD root .*robots there: ur5"):
        ResourcesRootDirectory(root).get_subdirectory("panda")
    with pytest.raises(URDDError, match="does not exist"):
        ResourcesRootDirectory(tmp_path / "nowhere").get_subdirectory("ur5")
    (root / "ur5" / "chain_module" / "module.json").write_text("{not json")
    with pytest.raises(URDDError, match="not valid JSON"):
        ResourcesRootDirectory(root).get_subdirectory("ur5").to_chain_numpy()
    (root / "ur5" / "chain_module" / "module.json").unlink()
    with pytest.raises(URDDError, match=r"chain_module/module\.json is missing"):
        ResourcesRootDirectory(root).get_subdirectory("ur5")
    monkeypatch.setenv("APOLLO_ROBOTS_DIR", str(root))
    assert ResourcesRootDirectory.new_from_default().directory == root
    monkeypatch.delenv("APOLLO_ROBOTS_DIR")
    default = Path("~/Documents/apollo-resources/robots").expanduser()
    assert ResourcesRootDirectory.new_from_default().directory == default


def test_load_robot_takes_urdd_folders_urdf_text_and_refuses_other_folders(tmp_path: Path) -> None:
    import apollo_blender_core

    assert apollo_blender_core.load_robot is load_robot
    root = _minimal_copy(tmp_path)
    from_folder = load_robot(root / "ur5")
    assert from_folder.num_dofs == 6 and len(from_folder.links) == 11
    assert from_folder.dof_names == ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                     "wrist_2_joint", "wrist_3_joint")
    from_text = load_robot(from_folder.urdf_xml)
    assert from_text.link_names == from_folder.link_names
    q = np.random.default_rng(3).uniform(-1.0, 1.0, (5, from_folder.num_dofs))
    np.testing.assert_allclose(from_text.fk(q), from_folder.fk(q), atol=1e-12)
    with pytest.raises(URDFError, match=r"not a URDD robot folder.*\.urdf"):
        load_robot(root)
    with pytest.raises(URDFError, match="empty string"):
        load_robot("  ")


def test_fk_rejects_wrong_state_shape() -> None:
    chain = ResourcesRootDirectory(_root("apollo-rust")).get_subdirectory("ur5").to_chain_numpy()
    with pytest.raises(KinematicsError, match=r"q must have shape \(\.\.\., 6\)"):
        chain.fk(np.zeros(5))


def test_paper_listing_with_the_prelude() -> None:
    from apollo_blender_core import prelude

    root = prelude.ResourcesRootDirectory(prelude.PathBuf(_root("apollo-rust")))
    chain = root.get_subdirectory("ur5").to_chain_numpy()
    state = prelude.V([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    poses = chain.fk(state)
    assert chain.dof_module.num_dofs == 6 and poses.shape == (11, 4, 4)
    assert prelude.PathBuf("/a").append("b/c").to_string() == "/a/b/c"
    with pytest.raises(KinematicsError, match="V takes a flat list"):
        prelude.V([[1.0]])
    assert set(prelude.__all__) <= set(dir(prelude))


def test_a_urdd_robot_counts_collision_meshes_it_does_not_carry_as_one_note_not_as_missing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import trimesh

    from apollo_blender_core.cli import main
    from apollo_blender_core.urdd import ResourcesRootDirectory, build_urdd

    package = tmp_path / "arm_description"
    (package / "meshes").mkdir(parents=True)
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(package / "meshes" / "c.stl")
    urdf = tmp_path / "arm.urdf"
    urdf.write_text('<robot name="arm"><link name="a"><visual><geometry><box size="0.1 0.1 0.1"/></geometry></visual>'
                    '<collision><geometry><mesh filename="package://arm_description/meshes/c.stl"/></geometry>'
                    '</collision></link></robot>', encoding="utf-8")
    report = build_urdd(urdf, tmp_path / "robots", package_paths={"arm_description": package}, decomposition=False,
                        progress=False)
    assert report.missing_meshes == []  # the build found every mesh and said nothing about them
    robot = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("arm").to_robot()
    assert robot.missing_meshes == ()
    assert [w for w in robot.warnings if "collision" in w] == [
        "URDD 'arm': 1 collision meshes of the URDF are not in the URDD (it keeps convex hulls and decompositions "
        "instead); pass package_paths (CLI: --package-path PKG=DIR) to load them"]
    found = ResourcesRootDirectory(tmp_path / "robots").get_subdirectory("arm").to_robot(
        package_paths={"arm_description": package})
    assert found.missing_meshes == () and not [w for w in found.warnings if "collision" in w]
    # robot info agrees with the build: no missing mesh
    assert main(["robot", "info", str(tmp_path / "robots" / "arm")]) == 0
    assert "missing meshes: 0" in capsys.readouterr().out
