"""Textured planes in Blender: map versions (OccupancyGrid) and camera images, one quad object per version whose
visibility is keyed to its frame span (hidden before ``start_frame`` and from ``end_frame``).

Each plane's mesh is its picture cut into quads, one per run of equal cells in a row
(:mod:`apollo_blender_core.planning.displays.cell_quads`), between the plane's world-space corners (texture
coordinates (0,0), (1,0), (1,1), (0,1)). The quads carry their cells' colour as the active colour attribute
``apollo_color`` (what Workbench shows) and texture coordinates into the picture; the material of each plane is an
Image Texture with closest-pixel interpolation (cells and pixels stay crisp), drawn unlit (Emission) and mixed with
Transparent by the texture's alpha (what Cycles and EEVEE show). The images are sRGB bytes packed into the
``.blend``, which needs no file beside it. The planes cast no Workbench shadow (a flat plane's shadow volume drew
dashed streaks along its edges on the ground).

A live view shows newer planes on the same objects (:func:`update_textured_planes`): the quads rebuilt in the same
mesh, the texture's pixels written into its image (resized when the picture's size changed), which is packed again.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender import animation, compat
from apollo_blender_core.blender.materials import COLOR_ATTRIBUTE
from apollo_blender_core.planning.displays.cell_quads import cell_quads
from apollo_blender_core.planning.displays.maps import TexturedPlane
from apollo_blender_core.planning.displays.model import DisplayTrack


def texture_image(name: str, rgba: np.ndarray) -> Any:
    """A packed sRGB image of ``rgba (rows, columns, 4)`` uint8, row 0 at the bottom."""
    image = bpy.data.images.new(name, width=int(rgba.shape[1]), height=int(rgba.shape[0]), alpha=True)
    image.colorspace_settings.name = "sRGB"
    write_texture(image, rgba)
    return image


def write_texture(image: Any, rgba: np.ndarray) -> None:
    """Write ``rgba (rows, columns, 4)`` uint8 into ``image`` (scaled to that size first when it differs) and pack
    it (a packed image whose pixels changed is saved with its old pixels unless packed again)."""
    rows, columns = int(rgba.shape[0]), int(rgba.shape[1])
    if tuple(image.size) != (columns, rows):
        image.scale(columns, rows)
    image.pixels.foreach_set((np.ascontiguousarray(rgba, dtype=np.float32) / 255.0).ravel())
    image.pack()


def texture_material(name: str, image: Any) -> Any:
    """An unlit material showing ``image`` (closest pixel), transparent where its alpha is."""
    material = bpy.data.materials.new(name)
    tree = compat.ensure_node_tree(material)
    nodes, links = tree.nodes, tree.links
    nodes.clear()
    texture = nodes.new("ShaderNodeTexImage")
    texture.image = image
    texture.interpolation = "Closest"
    texture.extension = "EXTEND"
    emission = nodes.new("ShaderNodeEmission")
    transparent = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    output = nodes.new("ShaderNodeOutputMaterial")
    links.new(texture.outputs["Color"], emission.inputs["Color"])
    links.new(texture.outputs["Alpha"], mix.inputs[0])
    links.new(transparent.outputs[0], mix.inputs[1])
    links.new(emission.outputs[0], mix.inputs[2])
    links.new(mix.outputs[0], output.inputs["Surface"])
    for x, node in enumerate((texture, emission, transparent, mix, output)):
        node.location = (x * 250.0 - 600.0, 0.0)
    compat.configure_material_transparency(material)
    return material


def write_cell_quads(mesh: Any, plane: TexturedPlane) -> None:
    """Make ``mesh`` (new, or one this function wrote) the quads of ``plane``'s picture between its corners: texture
    coordinates into the picture and the cells' colour as the active colour attribute ``apollo_color``."""
    quads = cell_quads(plane.rgba)
    n = len(quads)
    # each quad's corners in texture space, counter-clockwise from (u0, v0)
    u = quads.u[:, [0, 1, 1, 0]].reshape(-1)
    v = quads.v[:, [0, 0, 1, 1]].reshape(-1)
    c = np.asarray(plane.corners_world, dtype=np.float64).reshape(4, 3)
    positions = (((1 - u) * (1 - v))[:, None] * c[0] + (u * (1 - v))[:, None] * c[1] + (u * v)[:, None] * c[2]
                 + ((1 - u) * v)[:, None] * c[3])
    mesh.clear_geometry()
    mesh.vertices.add(4 * n)
    compat.set_vertex_positions(mesh, np.ascontiguousarray(positions, dtype=np.float32).reshape(-1))
    mesh.loops.add(4 * n)
    compat.set_corner_vertices(mesh, np.arange(4 * n, dtype=np.int32))
    mesh.polygons.add(n)
    mesh.polygons.foreach_set("loop_start", np.arange(0, 4 * n, 4, dtype=np.int32))
    mesh.update(calc_edges=True)
    uv_layer = mesh.uv_layers.get("UVMap") or mesh.uv_layers.new(name="UVMap")
    uv_layer.data.foreach_set("uv", np.ascontiguousarray(np.stack([u, v], axis=1), dtype=np.float32).reshape(-1))
    colors = mesh.color_attributes.get(COLOR_ATTRIBUTE) or mesh.color_attributes.new(COLOR_ATTRIBUTE, "BYTE_COLOR",
                                                                                     "POINT")
    colors.data.foreach_set("color_srgb", (np.repeat(quads.rgba, 4, axis=0) / 255.0).astype(np.float32).reshape(-1))
    mesh.color_attributes.active_color = colors
    mesh.color_attributes.render_color_index = mesh.color_attributes.find(COLOR_ATTRIBUTE)
    mesh.update()


def add_textured_plane(name: str, plane: TexturedPlane, collection: Any) -> Any:
    """One object showing ``plane`` on its frame span."""
    mesh = bpy.data.meshes.new(name)
    write_cell_quads(mesh, plane)
    mesh.materials.append(texture_material(name, texture_image(name, plane.rgba)))
    obj = bpy.data.objects.new(name, mesh)
    obj.display.show_shadows = False  # a flat picture casts no useful shadow; Workbench's drew streaks at its edges
    collection.objects.link(obj)
    animation.keyframe_visibility_spans(obj, [(plane.start_frame, plane.end_frame)])
    return obj


def add_textured_planes(name: str, planes: Sequence[TexturedPlane], collection: Any) -> list[Any]:
    """``name.000``, ``name.001``, ... one per plane."""
    return [add_textured_plane(f"{name}.{k:03d}", plane, collection) for k, plane in enumerate(planes)]


def update_textured_plane(obj: Any, plane: TexturedPlane) -> None:
    """Show ``plane`` on ``obj``, an object of :func:`add_textured_plane`: its quads and texture, in place (its
    visibility keys are kept)."""
    mesh = obj.data
    write_cell_quads(mesh, plane)
    texture = next(node for node in mesh.materials[0].node_tree.nodes if node.type == "TEX_IMAGE")
    write_texture(texture.image, plane.rgba)


def apply_maps(track: DisplayTrack, collection: Any) -> list[Any]:
    """A ``map`` track: one textured plane per map version."""
    return add_textured_planes(track.collection_name, track.geometry.versions, collection)


def update_textured_planes(shown: DisplayTrack, track: DisplayTrack, objects: list[Any]) -> bool:
    """Show ``track``'s planes (a map's versions, camera images) on the ``objects`` made for ``shown``'s, in place,
    when they are as many and on the same frame spans (False otherwise: nothing changed)."""
    old, new = shown.geometry.versions, track.geometry.versions
    if len(objects) != len(new) or [(p.start_frame, p.end_frame) for p in old] != [
            (p.start_frame, p.end_frame) for p in new]:
        return False
    for obj, plane in zip(objects, new, strict=True):
        update_textured_plane(obj, plane)
    return True
