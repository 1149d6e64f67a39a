"""The up-to-date stamp of `build_urdd`: an unchanged rebuild is skipped, any change of what it reads rebuilds."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import trimesh
from conftest import shared_data

from apollo_blender_core.urdd import ResourcesRootDirectory, build_urdd
from apollo_blender_core.urdd.robots import load_robot
from apollo_blender_core.urdd.stamp import collada_images, input_key

URDF = """<robot name="tiny">
  <link name="base_link"><visual><geometry><mesh filename="package://tiny_description/meshes/box.stl"/></geometry>
    </visual></link>
</robot>"""


@pytest.fixture(autouse=True)
def _no_ros_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)


def _write_box(package: Path, extents: tuple[float, float, float]) -> None:
    mesh = package / "meshes" / "box.stl"
    mesh.parent.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=extents).export(mesh)


def _build(urdf: Path, root: Path, package: Path | None) -> tuple[bool, list[Path]]:
    """(whether the build was skipped as up to date, the plain mesh files of the link)."""
    report = build_urdd(urdf, root, package_paths={"tiny_description": package} if package else None,
                        decomposition=False, progress=False, cache_dir=None)
    return report.reused, ResourcesRootDirectory(root).get_subdirectory("tiny").mesh_paths("plain", 0)


def test_rebuilds_when_a_missing_mesh_appears_or_a_mesh_changes(tmp_path: Path) -> None:
    urdf, root, package = tmp_path / "tiny.urdf", tmp_path / "robots", tmp_path / "src" / "tiny_description"
    urdf.write_text(URDF)
    assert _build(urdf, root, None) == (False, [])
    assert _build(urdf, root, None) == (True, [])  # nothing changed
    _write_box(package, (0.2, 0.2, 0.1))
    reused, meshes = _build(urdf, root, package)  # the missing mesh is found now
    assert not reused and len(meshes) == 1
    assert trimesh.load(meshes[0], force="mesh").extents == pytest.approx((0.2, 0.2, 0.1))
    assert _build(urdf, root, package)[0]
    _write_box(package, (0.5, 0.1, 0.1))  # same file, new content
    reused, meshes = _build(urdf, root, package)
    assert not reused and trimesh.load(meshes[0], force="mesh").extents == pytest.approx((0.5, 0.1, 0.1))


def test_the_key_follows_the_images_a_collada_mesh_names(tmp_path: Path) -> None:
    wheel = next(shared_data("urdf", "pr2").rglob("wheel.dae"))
    assert "wheel_color.tif" in collada_images(wheel.read_bytes())
    for name in ("wheel.dae", "wheel_color.tif"):
        shutil.copyfile(wheel.parent / name, tmp_path / name)
    urdf = tmp_path / "wheel.urdf"
    urdf.write_text('<robot name="wheel"><link name="w"><visual><geometry><mesh filename="wheel.dae"/>'
                    "</geometry></visual></link></robot>")
    before = input_key(load_robot(urdf), "wheel", False, True)
    assert input_key(load_robot(urdf), "wheel", False, True) == before
    (tmp_path / "wheel_color.tif").write_bytes(b"another image")
    assert input_key(load_robot(urdf), "wheel", False, True) != before


def test_collada_image_names_of_both_versions_and_unsafe_ones_left_out() -> None:
    data = (b"<image><init_from>a.png</init_from></image><image><init_from>\n <ref>tex/b%20c.png</ref>\n"
            b"</init_from></image><init_from>../up.png</init_from><init_from>http://x/y.png</init_from>"
            b"<init_from>/abs.png</init_from><init_from>a&amp;b.png</init_from><init_from>a.png</init_from>")
    assert collada_images(data) == ["a.png", "tex/b%20c.png", "a&b.png"]
