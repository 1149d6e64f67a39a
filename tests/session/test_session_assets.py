"""Collecting a robot's files (meshes + what they reference) and extracting them safely."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from conftest import shared_data

from apollo_blender_core.session.assets import (
    asset_relative_path,
    collect_assets,
    extract_assets,
    localize_description,
    resolve_reference,
)

DAE = b"""<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <library_images><image id="i"><init_from>textures/skin.png</init_from></image>
  <image id="j"><init_from>../../escape.png</init_from></image></library_images>
</COLLADA>"""


def make_package(tmp_path: Path) -> tuple[Path, str]:
    pkg = tmp_path / "src" / "toy_description"
    (pkg / "meshes" / "textures").mkdir(parents=True)
    (pkg / "meshes" / "body.dae").write_bytes(DAE)
    (pkg / "meshes" / "textures" / "skin.png").write_bytes(b"\x89PNG fake")
    (pkg / "meshes" / "arm.obj").write_text("mtllib arm.mtl\nv 0 0 0\n")
    (pkg / "meshes" / "arm.mtl").write_text("newmtl m\nmap_Kd -bm 1 textures/arm.jpg\n")
    (pkg / "meshes" / "textures" / "arm.jpg").write_bytes(b"jpeg")
    urdf = """<robot name="toy">
      <link name="a"><visual><geometry><mesh filename="package://toy_description/meshes/body.dae"/></geometry>
        <material name="m"><texture filename="package://toy_description/meshes/textures/skin.png"/></material>
      </visual></link>
      <link name="b"><visual><geometry><mesh filename="package://toy_description/meshes/arm.obj"/></geometry></visual>
        <collision><geometry><mesh filename="package://toy_description/meshes/gone.stl"/></geometry></collision></link>
    </robot>"""
    return pkg, urdf


def test_collect_follows_references_and_lists_missing(tmp_path: Path) -> None:
    pkg, urdf = make_package(tmp_path)
    got = collect_assets(urdf, package_paths={"toy_description": pkg})
    assert sorted(got.files) == [
        "package://toy_description/meshes/arm.mtl",
        "package://toy_description/meshes/arm.obj",
        "package://toy_description/meshes/body.dae",
        "package://toy_description/meshes/textures/arm.jpg",
        "package://toy_description/meshes/textures/skin.png",
    ]
    assert got.files["package://toy_description/meshes/textures/skin.png"] == b"\x89PNG fake"
    assert got.missing == ["package://toy_description/meshes/gone.stl"]  # the ../../ reference is dropped


def test_collect_real_fanuc() -> None:
    root = shared_data("urdf", "fanuc", "moveit_resources_fanuc_description")
    urdf = (root / "urdf" / "fanuc.urdf").read_text()
    got = collect_assets(urdf, package_paths={"moveit_resources_fanuc_description": root})
    assert got.missing == []
    assert len(got.files) >= 6 and all(uri.endswith((".stl", ".STL")) for uri in got.files)


def test_resolve_reference() -> None:
    assert resolve_reference("package://p/meshes/a.dae", "tex/b.png") == "package://p/meshes/tex/b.png"
    assert resolve_reference("package://p/meshes/a.dae", "../tex/b.png") == "package://p/tex/b.png"
    assert resolve_reference("package://p/a.dae", "../../b.png") is None
    assert resolve_reference("file:///x/a.dae", "b%20c.png") == "file:///x/b c.png"
    assert resolve_reference("package://p/a.dae", "data:image/png;base64,AAA") is None


@pytest.mark.parametrize(
    "uri",
    ["package://p/../../etc/passwd", "package://p/..", "file:///../x", "../x.stl", "package://", "a\x00b.stl",
     "package://p/a\\..\\b"],
)
def test_unsafe_uris_have_no_path(uri: str) -> None:
    assert asset_relative_path(uri) is None


def test_extract_never_escapes(tmp_path: Path) -> None:
    outside = tmp_path / "outside"
    outside.mkdir()
    cache = tmp_path / "cache"
    cache.mkdir()
    os.symlink(outside, cache / "package")  # a link planted inside the cache folder
    assets = {
        "package://evil/x.stl": b"through a link",
        "package://p/../../../outside/y.stl": b"climb",
        "file:///abs/mesh.stl": b"abs",
        "meshes/m.stl": b"rel",
    }
    extracted = extract_assets(assets, cache)
    assert list(outside.iterdir()) == []
    assert {uri for uri, _ in extracted.skipped} == {"package://evil/x.stl", "package://p/../../../outside/y.stl"}
    assert extracted.paths["file:///abs/mesh.stl"] == (cache / "file" / "abs" / "mesh.stl").resolve()
    assert (cache / "relative" / "meshes" / "m.stl").read_bytes() == b"rel"


def test_extract_layout_keeps_relative_references_and_package_paths(tmp_path: Path) -> None:
    pkg, urdf = make_package(tmp_path)
    got = collect_assets(urdf, package_paths={"toy_description": pkg})
    extracted = extract_assets(got.files, tmp_path / "cache")
    dae = extracted.paths["package://toy_description/meshes/body.dae"]
    assert (dae.parent / "textures" / "skin.png").read_bytes() == b"\x89PNG fake"
    expected = (tmp_path / "cache" / "package" / "toy_description").resolve()
    assert extracted.package_paths == {"toy_description": expected}
    again = extract_assets(got.files, tmp_path / "cache")  # idempotent over an existing cache
    assert again.paths == extracted.paths and again.skipped == []
    local = localize_description('<mesh filename="file:///abs/mesh.stl"/>', extract_assets(
        {"file:///abs/mesh.stl": b"x"}, tmp_path / "c2"))
    assert str((tmp_path / "c2" / "file" / "abs" / "mesh.stl").resolve()) in local
