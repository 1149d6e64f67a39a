"""mesh_resource_file: the MESH_RESOURCE resolver replay and the live view share."""

from __future__ import annotations

from pathlib import Path

import pytest

from apollo_blender_core.planning.markers.model import mesh_resource_file


def test_package_uris_use_the_package_paths_then_the_ament_index(tmp_path: Path,
                                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    mesh = tmp_path / "prefix" / "share" / "indexed" / "meshes" / "m.stl"
    mesh.parent.mkdir(parents=True)
    mesh.write_bytes(b"solid m\nendsolid m\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    assert mesh_resource_file("package://indexed/meshes/m.stl", {}) == mesh.resolve()
    assert mesh_resource_file("package:///indexed/meshes/m.stl", {}) == mesh.resolve()
    mine = {"indexed": Path("/mine")}  # the package paths come first
    assert mesh_resource_file("package://indexed/meshes/m.stl", mine) == Path("/mine/meshes/m.stl")
    assert mesh_resource_file("package://indexed/meshes/other.stl", {}) is None  # in no package folder
    assert mesh_resource_file("package://unknown/m.stl", {}) is None
    assert mesh_resource_file("file:///abs/m.stl", {}) == Path("/abs/m.stl")
    assert mesh_resource_file("rel/m.stl", {}) == Path("rel/m.stl")
    assert mesh_resource_file("https://example.com/m.stl", {}) is None
