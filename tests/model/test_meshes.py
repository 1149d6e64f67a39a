"""Mesh loading: every format on tiny files written here, plus the real DAEs (units, up-axis tags, textures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from conftest import shared_data

from apollo_blender_core.errors import MeshError
from apollo_blender_core.model.colors import linear_to_srgb, srgb_to_linear
from apollo_blender_core.model.elements import Geometry, frozen_array
from apollo_blender_core.model.link_meshes import primitive_mesh
from apollo_blender_core.model.mesh_files import load_mesh
from apollo_blender_core.model.meshes import (
    MeshData,
    merge_meshes,
    transform_mesh,
)


def _geometry(
    kind: str, *, size: tuple[float, float, float] | None = None, radius: float | None = None,
    length: float | None = None, uri: str | None = None,
) -> Geometry:
    return Geometry(kind, size=None if size is None else frozen_array(size, (3,)), radius=radius, length=length,
                    uri=uri)


def _outward(mesh: MeshData) -> float:
    """Fraction of faces whose winding normal points away from the centroid (1.0 for a convex, outward mesh)."""
    tri = mesh.vertices[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    c = tri.mean(axis=1) - mesh.vertices.mean(axis=0)
    return float(np.mean(np.einsum("ij,ij->i", n, c) > 0))


def _normals_agree(mesh: MeshData) -> float:
    """Fraction of faces whose winding agrees with the mean vertex normal of their corners."""
    assert mesh.normals is not None
    tri = mesh.vertices[mesh.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = mesh.normals[mesh.faces].sum(axis=1)
    return float(np.mean(np.einsum("ij,ij->i", n, vn) > 0))


def test_stl_binary_and_ascii(tmp_path: Path) -> None:
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    binary = tmp_path / "box.stl"
    ascii_ = tmp_path / "box_ascii.stl"
    box.export(binary)
    ascii_.write_text(trimesh.exchange.stl.export_stl_ascii(box))
    assert ascii_.read_text().startswith("solid")
    for path in (binary, ascii_):
        mesh = load_mesh(path)
        assert mesh.n_faces == 12
        np.testing.assert_allclose(mesh.bounds(), [[-0.05, -0.1, -0.15], [0.05, 0.1, 0.15]], atol=1e-6)
        assert mesh.normals is not None and mesh.colors is None
        assert _normals_agree(mesh) == 1.0


def test_stl_soup_gets_smooth_sides_and_hard_edges(tmp_path: Path) -> None:
    cylinder = trimesh.creation.cylinder(radius=0.1, height=0.2, sections=32)
    path = tmp_path / "cyl.stl"
    cylinder.export(path)
    mesh = load_mesh(path)
    assert mesh.normals is not None
    assert mesh.n_vertices < 3 * mesh.n_faces  # welded, not a soup
    # 64 smooth side vertices + 2 x 33 flat cap vertices: the rim is split, the sides are not
    assert mesh.n_vertices == 64 + 66
    side = np.abs(mesh.normals[:, 2]) < 1e-6
    assert side.sum() == 64
    np.testing.assert_allclose(np.abs(mesh.normals[~side, 2]), 1.0, atol=1e-6)
    radial = mesh.vertices[side, :2] / np.linalg.norm(mesh.vertices[side, :2], axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("ij,ij->i", mesh.normals[side, :2], radial), 1.0, atol=1e-2)
    assert _normals_agree(mesh) == 1.0


def test_obj_with_mtl_colour_is_linearised(tmp_path: Path) -> None:
    (tmp_path / "part.mtl").write_text("newmtl red\nKd 1.0 0.5 0.0\n")
    (tmp_path / "part.obj").write_text(
        "mtllib part.mtl\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    mesh = load_mesh(tmp_path / "part.obj")
    assert mesh.n_faces == 4 and mesh.colors is not None and mesh.rgba is not None
    np.testing.assert_allclose(mesh.rgba, srgb_to_linear([1.0, 0.5, 0.0, 1.0]), atol=0.01)
    assert _outward(mesh) == 1.0


def test_obj_with_missing_texture_still_loads(tmp_path: Path) -> None:
    (tmp_path / "t.mtl").write_text("newmtl m\nKd 0.2 0.2 0.2\nmap_Kd missing.png\n")
    (tmp_path / "t.obj").write_text(
        "mtllib t.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"
    )
    mesh = load_mesh(tmp_path / "t.obj")
    assert mesh.n_faces == 1


def test_glb_keeps_normals_and_linear_vertex_colours(tmp_path: Path) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.5)
    colors = np.tile(np.array([[10, 200, 30, 255]], dtype=np.uint8), (len(sphere.vertices), 1))
    colors[:10] = [250, 0, 0, 128]
    source = trimesh.Trimesh(sphere.vertices, sphere.faces, vertex_colors=colors, process=False)
    path = tmp_path / "s.glb"
    path.write_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(source), include_normals=True))
    mesh = load_mesh(path)
    assert mesh.n_vertices == len(sphere.vertices)
    assert mesh.normals is not None and mesh.colors is not None and mesh.rgba is None
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-6)
    # the colours come back as written (glTF is linear: no conversion)
    np.testing.assert_allclose(np.sort(mesh.colors[:, 3])[:10], 128 / 255, atol=1e-6)
    np.testing.assert_allclose(np.median(mesh.colors[:, 1]), 200 / 255, atol=1e-6)


def _dae(tmp_path: Path, unit: float, up_axis: str) -> Path:
    """A minimal COLLADA file: one triangle spanning (0,0,0), (1,0,0), (0,2,0) in file units."""
    path = tmp_path / f"tri_{up_axis}.dae"
    path.write_text(f"""<?xml version="1.0"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
 <asset><unit name="mm" meter="{unit}"/><up_axis>{up_axis}</up_axis></asset>
 <library_geometries><geometry id="g"><mesh>
  <source id="p"><float_array id="pa" count="9">0 0 0 1 0 0 0 2 0</float_array>
   <technique_common><accessor source="#pa" count="3" stride="3">
    <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
   </accessor></technique_common></source>
  <vertices id="v"><input semantic="POSITION" source="#p"/></vertices>
  <triangles count="1"><input semantic="VERTEX" source="#v" offset="0"/><p>0 1 2</p></triangles>
 </mesh></geometry></library_geometries>
 <library_visual_scenes><visual_scene id="s"><node id="n">
  <instance_geometry url="#g"/></node></visual_scene></library_visual_scenes>
 <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
""")
    return path


def test_dae_unit_is_applied_and_up_axis_only_on_request(tmp_path: Path) -> None:
    path = _dae(tmp_path, 0.001, "Y_UP")
    mesh = load_mesh(path)
    np.testing.assert_allclose(mesh.bounds(), [[0, 0, 0], [0.001, 0.002, 0]], atol=1e-12)
    rotated = load_mesh(path, collada_up_axis=True)  # Y up -> +y goes to +z
    np.testing.assert_allclose(rotated.bounds(), [[0, 0, 0], [0.001, 0, 0.002]], atol=1e-12)
    x_up = load_mesh(_dae(tmp_path, 1.0, "X_UP"), collada_up_axis=True)  # X up -> +x goes to +z
    np.testing.assert_allclose(x_up.bounds(), [[0, 0, 0], [0, 2, 1]], atol=1e-12)


def test_robotiq_85_y_up_collision_coincides_with_z_up_visual() -> None:
    meshes = shared_data("urdf", "robotiq_2f_85", "robotiq_2f_85_gripper_visualization", "meshes")
    visual = load_mesh(meshes / "visual" / "robotiq_arg2f_85_inner_knuckle.dae", scale=(0.001,) * 3)
    collision = load_mesh(meshes / "collision" / "robotiq_arg2f_85_inner_knuckle.dae", scale=(0.001,) * 3)
    assert "Y_UP" in (meshes / "collision" / "robotiq_arg2f_85_inner_knuckle.dae").read_text()[:2000]
    np.testing.assert_allclose(visual.bounds(), collision.bounds(), atol=1e-3)
    # honouring the tag would turn the collision mesh 90 degrees away from its visual
    tagged = load_mesh(meshes / "collision" / "robotiq_arg2f_85_inner_knuckle.dae", scale=(0.001,) * 3,
                       collada_up_axis=True)
    assert np.abs(tagged.bounds() - visual.bounds()).max() > 0.01


def test_ur5_dae_has_colours_and_file_normals() -> None:
    path = shared_data("urdf", "ur5", "ur_description", "meshes", "ur5", "visual", "upperarm.dae")
    mesh = load_mesh(path)
    assert mesh.n_faces > 20000 and mesh.colors is not None and mesh.normals is not None
    assert 0.45 < mesh.bounds()[1, 2] < 0.5  # the upper arm is ~0.48 m long along z
    assert mesh.colors.dtype == np.float32 and mesh.colors.shape == (mesh.n_vertices, 4)
    assert _normals_agree(mesh) > 0.95


def test_pr2_dae_with_missing_bump_maps_loads() -> None:
    folder = shared_data("urdf", "pr2")
    path = next(folder.rglob("wheel.dae"))
    mesh = load_mesh(path)
    assert mesh.n_faces > 0 and mesh.colors is not None


def test_negative_scale_keeps_normals_outward(tmp_path: Path) -> None:
    cone = trimesh.creation.cone(radius=0.1, height=0.3, sections=16)
    path = tmp_path / "cone.stl"
    cone.export(path)
    mirrored = load_mesh(path, scale=(-1.0, 2.0, 1.0))
    assert mirrored.bounds()[1, 1] == pytest.approx(0.2)
    assert _outward(mirrored) == 1.0
    assert _normals_agree(mirrored) == 1.0
    double_mirror = load_mesh(path, scale=(-1.0, -1.0, 1.0))
    assert _outward(double_mirror) == 1.0


def test_transform_mesh_applies_scale_then_pose() -> None:
    mesh = primitive_mesh(_geometry("box", size=(1.0, 1.0, 1.0)))
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 deg about z
    T[:3, 3] = [1.0, 0.0, 0.0]
    moved = transform_mesh(mesh, T, (2.0, 1.0, 1.0))
    np.testing.assert_allclose(moved.bounds(), [[0.5, -1.0, -0.5], [1.5, 1.0, 0.5]], atol=1e-12)


@pytest.mark.parametrize(
    ("geometry", "bounds"),
    [
        (_geometry("box", size=(0.1, 0.2, 0.4)), [[-0.05, -0.1, -0.2], [0.05, 0.1, 0.2]]),
        (_geometry("cylinder", radius=0.1, length=0.5), [[-0.1, -0.1, -0.25], [0.1, 0.1, 0.25]]),
        (_geometry("sphere", radius=0.3), [[-0.3, -0.3, -0.3], [0.3, 0.3, 0.3]]),
        (_geometry("capsule", radius=0.1, length=0.4), [[-0.1, -0.1, -0.3], [0.1, 0.1, 0.3]]),
    ],
)
def test_primitives(geometry: Geometry, bounds: list[list[float]]) -> None:
    mesh = primitive_mesh(geometry)
    np.testing.assert_allclose(mesh.bounds(), bounds, atol=2e-3)
    assert _outward(mesh) == 1.0 and _normals_agree(mesh) == 1.0
    assert trimesh.Trimesh(mesh.vertices, mesh.faces).is_watertight or geometry.kind != "sphere"


def test_box_normals_are_flat_per_face() -> None:
    mesh = primitive_mesh(_geometry("box", size=(1.0, 1.0, 1.0)))
    assert mesh.normals is not None
    # every normal is an axis direction: edges are hard, not smoothed into diagonals
    np.testing.assert_allclose(np.abs(mesh.normals).max(axis=1), 1.0, atol=1e-9)


def test_merge_fills_missing_colours() -> None:
    a = primitive_mesh(_geometry("box", size=(1, 1, 1))).with_uniform_color((1, 0, 0, 1))
    b = primitive_mesh(_geometry("sphere", radius=1.0))
    merged = merge_meshes([a, b], fill_rgba=(0, 0, 1, 1))
    assert merged.n_vertices == a.n_vertices + b.n_vertices
    assert merged.colors is not None and merged.rgba is None
    np.testing.assert_allclose(merged.colors[-1], (0, 0, 1, 1))
    assert merged.faces.max() == merged.n_vertices - 1


def test_srgb_round_trip() -> None:
    c = np.array([[0.0, 0.02, 0.5, 0.3], [1.0, 0.8, 0.04, 1.0]])
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(c)), c, atol=1e-5)
    assert srgb_to_linear([0.5, 0.5, 0.5])[0] == pytest.approx(0.214, abs=1e-3)


def test_bad_input_errors(tmp_path: Path) -> None:
    with pytest.raises(MeshError, match="not found"):
        load_mesh(tmp_path / "nope.stl")
    (tmp_path / "x.fbx").write_text("")
    with pytest.raises(MeshError, match=r"unsupported mesh file type '\.fbx'"):
        load_mesh(tmp_path / "x.fbx")
    (tmp_path / "broken.glb").write_bytes(b"not a glb at all")
    with pytest.raises(MeshError, match="cannot read mesh"):
        load_mesh(tmp_path / "broken.glb")
    with pytest.raises(MeshError, match="zero component"):
        load_mesh(_dae(tmp_path, 1.0, "Z_UP"), scale=(1, 0, 1))
    with pytest.raises(MeshError, match="cylinder radius"):
        primitive_mesh(_geometry("cylinder", radius=-1.0, length=1.0))
    with pytest.raises(MeshError, match="unknown geometry kind 'torus'"):
        primitive_mesh(_geometry("torus"))
    with pytest.raises(MeshError, match="package_paths"):
        primitive_mesh(_geometry("mesh", uri="package://x/y.stl"))


def test_link_meshes_of_a_real_robot_line_up() -> None:
    """robotiq_2f_85: every visual loads (scale 0.001, mixed up-axis tags) and sits on its collision geometry."""
    from apollo_blender_core.model.link_meshes import link_collision_mesh, link_visual_mesh
    from apollo_blender_core.model.loading import load_urdf_robot

    urdf = shared_data("urdf", "robotiq_2f_85", "robotiq_2f_85_gripper_visualization", "urdf",
                       "robotiq_arg2f_85_model.urdf")
    robot = load_urdf_robot(urdf)
    checked = 0
    for link in robot.links:
        visual = link_visual_mesh(robot, link.name)
        collision = link_collision_mesh(robot, link)
        if not link.visuals:
            assert visual is None
            continue
        assert visual is not None and visual.normals is not None
        if collision is None:
            continue
        assert collision.colors is None
        extent = visual.bounds()[1] - visual.bounds()[0]
        assert 0.005 < extent.max() < 0.2  # millimetre files scaled to metres
        centre_offset = np.linalg.norm(visual.bounds().mean(axis=0) - collision.bounds().mean(axis=0))
        assert centre_offset < 0.25 * np.linalg.norm(extent), link.name
        checked += 1
    assert checked >= 8
    with pytest.raises(MeshError, match="robot has no link 'nope'"):
        link_visual_mesh(robot, "nope")
