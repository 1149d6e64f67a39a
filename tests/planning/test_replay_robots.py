"""The robots of a replay and their cached URDDs: the cache follows where the meshes come from and what they hold."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
import trimesh

from apollo_blender_core.planning.replay_robots import RobotSource, robots_for_replay
from apollo_blender_core.urdd import ResourcesRootDirectory

MESH_URI = "package://tiny_description/meshes/box.stl"
TINY_URDF = f"""<robot name="tiny">
  <link name="base_link"><visual><geometry><mesh filename="{MESH_URI}"/></geometry></visual></link>
  <link name="upper"><visual><geometry><box size="0.05 0.05 0.5"/></geometry></visual></link>
  <joint name="shoulder" type="revolute"><parent link="base_link"/><child link="upper"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>"""
MISSING_LINE = (f"robot 'tiny': 1 of 1 meshes not found (first: {MESH_URI}); pass --package-path PKG=DIR")


@pytest.fixture(autouse=True)
def _no_ros_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    """Meshes come only from the package paths each test gives."""
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)


def _package(folder: Path, extents: tuple[float, float, float] = (0.2, 0.2, 0.1)) -> Path:
    """A ``tiny_description`` package holding ``meshes/box.stl``; returns the package folder."""
    mesh = folder / "tiny_description" / "meshes" / "box.stl"
    mesh.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=extents).export(mesh)
    return mesh.parents[1]


def _urdf(folder: Path) -> Path:
    path = folder / "robot" / "tiny.urdf"
    path.parent.mkdir(parents=True)
    path.write_text(TINY_URDF)
    return path


def _base_link_meshes(source: RobotSource) -> list[Path]:
    """The plain mesh files of the built URDD's first link (the one with the package mesh)."""
    assert source.urdd_path is not None and source.chain is not None
    sub = ResourcesRootDirectory(source.urdd_path.parent).get_subdirectory(source.urdd_path.name)
    return sub.mesh_paths("plain", 0)


def test_a_package_path_given_later_builds_the_full_robot(tmp_path: Path) -> None:
    urdf, package, cache = _urdf(tmp_path), _package(tmp_path / "src"), tmp_path / "cache"
    problems: list[str] = []
    (without,) = robots_for_replay(None, urdf=urdf, cache_root=cache, problems=problems)
    assert problems == [MISSING_LINE]
    assert without.robot.missing_meshes == (MESH_URI,) and _base_link_meshes(without) == []

    problems = []
    (found,) = robots_for_replay(None, urdf=urdf, package_paths={"tiny_description": package}, cache_root=cache,
                                 problems=problems)
    assert problems == []
    assert found.urdd_path is not None and without.urdd_path is not None
    assert found.urdd_path.parent != without.urdd_path.parent  # another cache folder, not the incomplete URDD
    (mesh_file,) = _base_link_meshes(found)
    assert trimesh.load(mesh_file, force="mesh").extents == pytest.approx((0.2, 0.2, 0.1))

    (again,) = robots_for_replay(None, urdf=urdf, package_paths={"tiny_description": package}, cache_root=cache)
    assert again.urdd_path == found.urdd_path  # same inputs: the cached URDD is reused


def test_a_changed_mesh_file_gets_its_own_urdd(tmp_path: Path) -> None:
    urdf, package, cache = _urdf(tmp_path), _package(tmp_path / "src"), tmp_path / "cache"
    (first,) = robots_for_replay(None, urdf=urdf, package_paths={"tiny_description": package}, cache_root=cache)
    _package(tmp_path / "src", extents=(0.4, 0.1, 0.1))  # same path, new content
    (second,) = robots_for_replay(None, urdf=urdf, package_paths={"tiny_description": package}, cache_root=cache)
    assert second.urdd_path != first.urdd_path
    (mesh_file,) = _base_link_meshes(second)
    assert trimesh.load(mesh_file, force="mesh").extents == pytest.approx((0.4, 0.1, 0.1))


def test_a_session_description_without_its_meshes_is_completed_by_a_package_path(tmp_path: Path) -> None:
    session = SimpleNamespace(robot_descriptions=[(0, TINY_URDF)], assets={})
    package, cache = _package(tmp_path / "src"), tmp_path / "cache"
    problems: list[str] = []
    (without,) = robots_for_replay(session, cache_root=cache, problems=problems)
    assert problems == [MISSING_LINE] and _base_link_meshes(without) == []
    problems = []
    (found,) = robots_for_replay(session, package_paths={"tiny_description": package}, cache_root=cache,
                                 problems=problems)
    assert problems == [] and found.urdd_path != without.urdd_path
    assert len(_base_link_meshes(found)) == 1


def test_an_attached_mesh_counts_as_found(tmp_path: Path) -> None:
    stl = bytes(trimesh.creation.box(extents=(0.2, 0.2, 0.1)).export(file_type="stl"))
    session = SimpleNamespace(robot_descriptions=[(0, TINY_URDF)], assets={MESH_URI: stl})
    problems: list[str] = []
    (source,) = robots_for_replay(session, cache_root=tmp_path / "cache", problems=problems)
    assert problems == [] and len(_base_link_meshes(source)) == 1
