"""Textured planes in Blender: map versions (OccupancyGrid) and camera images, one quad object per version whose
visibility is keyed to its frame span (hidden before ``start_frame`` and from ``end_frame``).

Each quad has world-space corners, texture coordinates (0,0), (1,0), (1,1), (0,1) on them, and a material of its
own: an Image Texture with closest-pixel interpolation (cells and pixels stay crisp), drawn unlit (Emission) and
mixed with Transparent by the texture's alpha. The images are sRGB bytes packed into the ``.blend``, which needs no
file beside it.

A live view shows newer planes on the same objects (:func:`update_textured_planes`): the corners written into the
quad, the texture's pixels into its image (resized when the picture's size changed), which is packed again.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np

from apollo_blender_core.blender import animation, compat
from apollo_blender_core.planning.displays.maps import TexturedPlane
from apollo_blender_core.planning.displays.model import DisplayTrack

UV_CORNERS = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], np.float32)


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


def add_textured_plane(name: str, plane: TexturedPlane, collection: Any) -> Any:
    """One quad object showing ``plane`` on its frame span."""
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(np.asarray(plane.corners_world, dtype=np.float64).tolist(), [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", UV_CORNERS.ravel())
    mesh.materials.append(texture_material(name, texture_image(name, plane.rgba)))
    obj = bpy.data.objects.new(name, mesh)
    collection.objects.link(obj)
    animation.keyframe_visibility_spans(obj, [(plane.start_frame, plane.end_frame)])
    return obj


def add_textured_planes(name: str, planes: Sequence[TexturedPlane], collection: Any) -> list[Any]:
    """``name.000``, ``name.001``, ... one per plane."""
    return [add_textured_plane(f"{name}.{k:03d}", plane, collection) for k, plane in enumerate(planes)]


def update_textured_plane(obj: Any, plane: TexturedPlane) -> None:
    """Show ``plane`` on ``obj``, a quad of :func:`add_textured_plane`: its corners and texture, in place (its
    visibility keys are kept)."""
    mesh = obj.data
    compat.set_vertex_positions(mesh, np.ascontiguousarray(plane.corners_world, dtype=np.float32).reshape(-1))
    mesh.update()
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
