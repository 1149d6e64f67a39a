"""The shared material: one per file, colour/alpha per object, mesh colours multiplied in, real renders."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender's bpy module")

from apollo_blender_core.blender import compat, materials, mesh  # noqa: E402
from apollo_blender_core.errors import MeshError, ReplayError  # noqa: E402


@pytest.fixture(autouse=True)
def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)


def _quad(colors: np.ndarray | None = None, size: float = 1.0) -> SimpleNamespace:
    vertices = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64) * size
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return SimpleNamespace(vertices=vertices, faces=faces, normals=None, colors=colors)


def _object(data: SimpleNamespace, name: str = "quad") -> object:
    obj = bpy.data.objects.new(name, mesh.mesh_from_data(data, name))
    bpy.context.scene.collection.objects.link(obj)
    return obj


def test_one_material_per_file() -> None:
    first = materials.shared_material()
    assert materials.shared_material() == first
    a, b = _object(_quad(), "a"), _object(_quad(), "b")
    assert a.data.materials[0] == b.data.materials[0] == first
    assert len(bpy.data.materials) == 1
    if hasattr(first, "surface_render_method"):
        assert first.surface_render_method == "BLENDED"


def test_colour_and_alpha_live_on_the_object_and_key() -> None:
    obj = _object(_quad())
    materials.set_object_color(obj, (0.1, 0.2, 0.9), frame=1)
    materials.set_object_alpha(obj, 0.25, frame=1)
    materials.set_object_color(obj, (1.0, 0.0, 0.0, 1.0), frame=11)
    scene = bpy.context.scene
    scene.frame_set(1)
    np.testing.assert_allclose(tuple(obj.color), (0.1, 0.2, 0.9, 0.25), atol=1e-6)
    scene.frame_set(6)
    np.testing.assert_allclose(tuple(obj.color), (0.55, 0.1, 0.45, 0.625), atol=1e-6)
    scene.frame_set(11)
    np.testing.assert_allclose(tuple(obj.color), (1.0, 0.0, 0.0, 1.0), atol=1e-6)


def test_bad_colour_and_alpha_are_reported() -> None:
    obj = _object(_quad())
    with pytest.raises(ReplayError, match="3 or 4 finite numbers"):
        materials.set_object_color(obj, (1, 0))
    with pytest.raises(ReplayError, match=r"within 0\.\.1"):
        materials.set_object_alpha(obj, 1.5)


def test_mesh_colours_become_a_colour_attribute() -> None:
    colors = np.tile(np.array([[0.2, 0.4, 0.6, 1.0]], np.float32), (4, 1))
    obj = _object(_quad(colors))
    assert mesh.has_color_attribute(obj.data)
    stored = np.empty(16, np.float32)
    obj.data.color_attributes[materials.COLOR_ATTRIBUTE].data.foreach_get("color", stored)
    np.testing.assert_allclose(stored.reshape(4, 4), colors, atol=1e-6)


def test_bad_mesh_is_reported() -> None:
    data = _quad()
    data.faces = np.array([[0, 1, 7]])
    with pytest.raises(MeshError, match="refers to vertex 7 but there are only 4"):
        mesh.mesh_from_data(data, "broken")


def test_cached_mesh_builds_once() -> None:
    calls = []

    def build() -> SimpleNamespace:
        calls.append(1)
        return _quad()

    first = mesh.cached_mesh("quad-key", build, "quad")
    assert mesh.cached_mesh("quad-key", build, "quad") == first
    assert len(calls) == 1


def _render_cycles(tmp_path: Path, name: str) -> np.ndarray:
    scene = bpy.context.scene
    compat.set_engine(scene, "CYCLES")
    scene.cycles.samples = 64
    scene.cycles.use_denoising = False
    scene.cycles.device = "CPU"
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.film_transparent = True
    compat.set_image_output(scene, "PNG")
    scene.render.filepath = str(tmp_path / f"{name}.png")
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(str(tmp_path / f"{name}.png"))
    pixels = np.empty(len(image.pixels), np.float32)
    image.pixels.foreach_get(pixels)
    return pixels.reshape(-1, 4)


def _camera_looking_down() -> None:
    data = bpy.data.cameras.new("cam")
    data.type = "ORTHO"
    data.ortho_scale = 1.0
    cam = bpy.data.objects.new("cam", data)
    cam.location = (0, 0, 2)
    bpy.context.scene.collection.objects.link(cam)
    bpy.context.scene.camera = cam
    world = bpy.data.worlds.new("w")
    bpy.context.scene.world = world
    tree = compat.ensure_node_tree(world)
    tree.nodes["Background"].inputs["Color"].default_value = (1, 1, 1, 1)


def test_cycles_renders_object_alpha_and_mesh_colour(tmp_path: Path) -> None:
    _camera_looking_down()
    colors = np.tile(np.array([[0.0, 1.0, 0.0, 1.0]], np.float32), (4, 1))
    obj = _object(_quad(colors, size=2.0))
    materials.set_object_color(obj, (1.0, 1.0, 1.0, 1.0), use_mesh_colors=True)
    materials.set_object_alpha(obj, 0.25)
    pixels = _render_cycles(tmp_path, "tinted")
    # film alpha = 1 - transparency = the object's alpha
    assert pixels[:, 3].mean() == pytest.approx(0.25, abs=0.03)
    # the mesh's green comes through (white object colour times green attribute)
    assert np.all(pixels[:, 1] > pixels[:, 0] + 0.15)  # white specular lifts red a little
    materials.set_object_color(obj, (1.0, 0.0, 0.0, 1.0))  # an explicit colour replaces the mesh colours
    pixels = _render_cycles(tmp_path, "red")
    np.testing.assert_allclose(pixels[:, 3], 1.0, atol=0.02)
    assert np.all(pixels[:, 0] > pixels[:, 1] + 0.15)


def test_persistent_mesh_cache_skips_parsing_in_a_new_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path))
    from apollo_blender_core.model.meshes import MeshData

    calls = []
    colors = np.tile(np.array([[0.1, 0.2, 0.3, 1.0]], np.float32), (4, 1))

    def build() -> MeshData:
        calls.append(1)
        quad = _quad(colors)
        return MeshData(vertices=quad.vertices, faces=quad.faces, colors=colors)

    first = mesh.cached_mesh("disk-key", build, "quad", persistent=True)
    assert len(list((tmp_path / "meshes").glob("*.npz"))) == 1
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh._data_cache.clear()  # as in a new process
    again = mesh.cached_mesh("disk-key", build, "quad", persistent=True)
    assert calls == [1]
    assert len(again.vertices) == 4 and len(again.polygons) == 2 and first is not again
    assert mesh.has_color_attribute(again)


def test_workbench_object_colour_mode_shows_object_alpha(tmp_path: Path) -> None:
    from apollo_blender_core.blender import render
    from apollo_blender_core.errors import RenderError

    try:
        render.probe_engine("WORKBENCH")
    except RenderError as exc:
        pytest.skip(f"Workbench cannot render here: {exc}")
    _camera_looking_down()
    obj = _object(_quad(size=2.0))
    scene = bpy.context.scene
    compat.set_engine(scene, "WORKBENCH")
    scene.display.shading.color_type = "OBJECT"
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.film_transparent = True
    compat.set_image_output(scene, "PNG")
    alphas = {}
    for alpha in (1.0, 0.25):
        materials.set_object_color(obj, (1.0, 0.0, 0.0))
        materials.set_object_alpha(obj, alpha)
        scene.render.filepath = str(tmp_path / f"wb_{alpha}.png")
        bpy.ops.render.render(write_still=True)
        image = bpy.data.images.load(scene.render.filepath)
        pixels = np.empty(len(image.pixels), np.float32)
        image.pixels.foreach_get(pixels)
        pixels = pixels.reshape(-1, 4)
        alphas[alpha] = float(pixels[:, 3].mean())
        assert np.all(pixels[:, 0] > pixels[:, 1] + 0.1)  # red object colour
    assert alphas[1.0] > 0.95
    assert alphas[0.25] < 0.5


def test_mean_coloured_object_shows_the_exact_mesh_colours_in_cycles(tmp_path: Path) -> None:
    _camera_looking_down()
    rgb = (0.2, 0.4, 0.6)
    colors = np.tile(np.array([[*rgb, 1.0]], np.float32), (4, 1))
    painted = _object(_quad(colors, size=2.0), "painted")
    np.testing.assert_allclose(mesh.mean_color(painted.data), rgb, atol=1e-6)
    painted.color = (*mesh.mean_color(painted.data), 1.0)  # the default look of mesh-coloured robot links
    painted[materials.MESH_COLORS_PROPERTY] = 1.0
    from_mesh = _render_cycles(tmp_path, "from_mesh")
    painted.hide_render = True
    plain = _object(_quad(size=2.0), "plain")
    materials.set_object_color(plain, rgb)
    from_object = _render_cycles(tmp_path, "from_object")
    np.testing.assert_allclose(from_mesh.mean(axis=0), from_object.mean(axis=0), atol=0.02)


def test_mesh_geometry_reads_back_exactly_without_bad_triangles() -> None:
    rng = np.random.default_rng(2)
    vertices = rng.normal(size=(50, 3))
    faces = rng.integers(0, 50, size=(80, 3))
    faces[3] = [7, 7, 9]  # degenerate
    faces[5] = faces[4][::-1]  # the same triangle again
    normals = rng.normal(size=(50, 3))
    built = mesh.mesh_from_data(SimpleNamespace(vertices=vertices, faces=faces, normals=normals, colors=None), "rb")
    assert built.validate(verbose=False) is False  # nothing for Blender to repair
    co = np.empty(150, np.float32)
    built.vertices.foreach_get("co", co)
    np.testing.assert_allclose(co.reshape(-1, 3), vertices, atol=1e-6)
    corners = np.empty(3 * len(built.polygons), np.int32)
    built.loops.foreach_get("vertex_index", corners)
    kept = [f for k, f in enumerate(faces.tolist()) if k not in (3, 5) and len(set(f)) == 3]
    unique = list({tuple(sorted(f)): f for f in reversed(kept)}.values())
    assert len(built.polygons) == len(unique)
    assert {tuple(sorted(f)) for f in corners.reshape(-1, 3).tolist()} == {tuple(sorted(f)) for f in unique}


def test_disk_cache_is_pruned_least_recently_used_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("APOLLO_BLENDER_CACHE", str(tmp_path))
    monkeypatch.setattr(mesh, "DISK_CACHE_BYTES", 1)  # every save drops all but the newest file
    from apollo_blender_core.model.meshes import MeshData

    def build() -> MeshData:
        quad = _quad()
        return MeshData(vertices=quad.vertices, faces=quad.faces)

    mesh.cached_mesh("first", build, "a", persistent=True)
    mesh.cached_mesh("second", build, "b", persistent=True)
    files = list((tmp_path / "meshes").glob("*.npz"))
    assert files == [mesh._disk_path("second")]
