"""Every difference between the Blender versions we support (5.0, 4.5 LTS, 4.2 LTS) lives here.

- Actions: 4.4+ are "slotted" (layers -> strips -> channelbags); 5.0 removed ``Action.fcurves``. 4.4+ offer
  ``action.fcurve_ensure_for_datablock`` (5.0 adds ``group_name=``); 4.2/4.3 use ``action.fcurves``.
- Engine identifiers: EEVEE is ``BLENDER_EEVEE`` in 5.0 and ``BLENDER_EEVEE_NEXT`` in 4.2-4.5.
- Video output: 5.0 needs ``image_settings.media_type = 'VIDEO'`` before ``file_format = 'FFMPEG'``.
- Materials: transparency settings for EEVEE (``surface_render_method`` from 4.2; ``blend_method`` before).

Other modules never test ``bpy.app.version`` themselves; they call these functions.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import bpy

from apollo_blender_core.errors import RenderError

BLENDER_VERSION: tuple[int, int, int] = tuple(bpy.app.version)  # type: ignore[assignment]
SLOTTED_ACTIONS = BLENDER_VERSION >= (4, 4, 0)

_ENGINE_IDS = {
    "CYCLES": "CYCLES",
    "WORKBENCH": "BLENDER_WORKBENCH",
    "EEVEE": "BLENDER_EEVEE" if BLENDER_VERSION >= (5, 0, 0) else "BLENDER_EEVEE_NEXT",
}


_ENGINE_ALIASES = {
    "CYCLES": "CYCLES",
    "WORKBENCH": "WORKBENCH",
    "BLENDER_WORKBENCH": "WORKBENCH",
    "EEVEE": "EEVEE",
    "BLENDER_EEVEE": "EEVEE",
    "BLENDER_EEVEE_NEXT": "EEVEE",
}


def engine_id(engine: str) -> str:
    """Blender's identifier for ``engine``: ``"CYCLES"``, ``"EEVEE"``, ``"WORKBENCH"`` (any case) or one of
    Blender's own identifiers of any supported version (``"BLENDER_EEVEE_NEXT"`` works on 5.0 too)."""
    short = _ENGINE_ALIASES.get(engine.upper())
    if short is None:
        raise RenderError(f"unknown render engine {engine!r}; use one of {sorted(_ENGINE_IDS)}")
    return _ENGINE_IDS[short]


def engine_name(ident: str) -> str:
    """The short name (``"CYCLES"``, ``"EEVEE"``, ``"WORKBENCH"``) of a Blender engine identifier."""
    return _ENGINE_ALIASES.get(ident.upper(), ident)


def set_engine(scene: Any, engine: str) -> str:
    """Select a render engine by short name on ``scene``; returns the identifier set."""
    ident = engine_id(engine)
    scene.render.engine = ident
    return ident


def set_video_output(scene: Any, *, container: str = "MPEG4", codec: str = "H264", quality: str = "HIGH") -> None:
    """Configure ``scene`` to write a video file (FFmpeg) instead of an image sequence."""
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):  # 5.0: the media type gates which file formats are offered
        settings.media_type = "VIDEO"
    settings.file_format = "FFMPEG"
    ffmpeg = scene.render.ffmpeg
    ffmpeg.format = container
    ffmpeg.codec = codec
    ffmpeg.constant_rate_factor = quality


def set_image_output(scene: Any, file_format: str = "PNG", *, color_mode: str = "RGBA") -> None:
    """Configure ``scene`` to write still images (``PNG`` by default)."""
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "IMAGE"
    settings.file_format = file_format
    settings.color_mode = color_mode


def configure_material_transparency(material: Any) -> None:
    """Make ``material``'s Principled alpha render as transparency in EEVEE (Cycles needs nothing).

    Uses blended rendering with transparent shadows; front faces only, so an opaque mesh that uses the material
    still sorts its own faces correctly.
    """
    if hasattr(material, "surface_render_method"):  # 4.2+ (EEVEE Next)
        material.surface_render_method = "BLENDED"
    else:
        material.blend_method = "BLEND"
    if hasattr(material, "use_transparent_shadow"):
        material.use_transparent_shadow = True
    else:
        material.shadow_method = "HASHED"
    if hasattr(material, "use_transparency_overlap"):
        material.use_transparency_overlap = False
    elif hasattr(material, "show_transparent_back"):
        material.show_transparent_back = False


def ensure_node_tree(material: Any) -> Any:
    """The material's node tree (4.x needs ``use_nodes = True``; 5.0 always has one)."""
    if material.node_tree is None or (BLENDER_VERSION < (5, 0, 0) and not material.use_nodes):
        material.use_nodes = True
    return material.node_tree


def _write_geometry(mesh: Any, attribute: str, field: str, fallback: str, fallback_field: str, values: Any) -> None:
    """Write flat ``values`` through the raw geometry attribute where this Blender has it (3.5+/4.0+: a plain
    copy, 10-100x faster), else through the older per-element collection."""
    raw = mesh.attributes.get(attribute)
    if raw is not None:
        raw.data.foreach_set(field, values)
    else:
        getattr(mesh, fallback).foreach_set(fallback_field, values)


def set_vertex_positions(mesh: Any, positions: Any) -> None:
    """Write ``positions`` (flat float32, 3 per vertex) into a mesh whose vertices were added."""
    _write_geometry(mesh, "position", "vector", "vertices", "co", positions)


def set_corner_vertices(mesh: Any, vertex_indices: Any) -> None:
    """Write the vertex of every face corner (flat int32) into a mesh whose loops were added."""
    _write_geometry(mesh, ".corner_vert", "value", "loops", "vertex_index", vertex_indices)


def set_edge_vertices(mesh: Any, vertex_pairs: Any) -> None:
    """Write the vertex pair of every edge (flat int32) into a mesh whose edges were added."""
    _write_geometry(mesh, ".edge_verts", "value", "edges", "vertices", vertex_pairs)


def shade_smooth(mesh: Any) -> None:
    """Mark every face of ``mesh`` smooth-shaded."""
    if hasattr(mesh, "shade_smooth"):  # 4.1+: drops the sharp_face attribute
        mesh.shade_smooth()
    else:
        import numpy as np

        mesh.polygons.foreach_set("use_smooth", np.ones(len(mesh.polygons), dtype=bool))


def vertex_normals(mesh: Any) -> Any:
    """Blender's own vertex normals of ``mesh`` as a flat float32 array (3 per vertex)."""
    import numpy as np

    out = np.empty(3 * len(mesh.vertices), dtype=np.float32)
    if hasattr(mesh, "vertex_normals"):  # 4.1+
        mesh.vertex_normals.foreach_get("vector", out)
    else:
        mesh.vertices.foreach_get("normal", out)
    return out


def ensure_action(id_block: Any) -> Any:
    """The action animating ``id_block``, created (and its slot assigned) on first use."""
    anim = id_block.animation_data or id_block.animation_data_create()
    if anim.action is None:
        anim.action = bpy.data.actions.new(f"{id_block.name}Action")
    return anim.action


def fcurve_for(id_block: Any, data_path: str, index: int = 0, group: str | None = None) -> Any:
    """The F-curve driving ``id_block.<data_path>[index]``, created if missing (existing keys are kept).

    Args:
        id_block: any animatable ID (object, material, world, ...).
        data_path: RNA path relative to ``id_block``, e.g. ``"location"`` or ``"color"``.
        index: array index (0 for scalar properties).
        group: optional channel group name (shown in the Graph Editor).
    """
    action = ensure_action(id_block)
    if not SLOTTED_ACTIONS:
        fcurve = action.fcurves.find(data_path, index=index)
        if fcurve is None:
            fcurve = action.fcurves.new(data_path, index=index, action_group=group or "")
        return fcurve
    if BLENDER_VERSION >= (5, 0, 0):
        if group:
            return action.fcurve_ensure_for_datablock(id_block, data_path, index=index, group_name=group)
        return action.fcurve_ensure_for_datablock(id_block, data_path, index=index)
    fcurve = action.fcurve_ensure_for_datablock(id_block, data_path, index=index)
    if group and fcurve.group is None:
        bag = channelbag_for(id_block)
        if bag is not None:
            action_group = bag.groups.get(group) or bag.groups.new(group)
            fcurve.group = action_group
    return fcurve


def channelbag_for(id_block: Any) -> Any:
    """The slotted-action channelbag animating ``id_block`` (4.4+), or None when it has none."""
    anim = id_block.animation_data
    if anim is None or anim.action is None or not SLOTTED_ACTIONS:
        return None
    slot = anim.action_slot
    if slot is None:
        return None
    for layer in anim.action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                return bag
    return None


def iter_fcurves(id_block: Any) -> Iterator[Any]:
    """Every F-curve of the action animating ``id_block`` (on 4.4+ only those of its slot)."""
    anim = id_block.animation_data
    if anim is None or anim.action is None:
        return iter(())
    if not SLOTTED_ACTIONS:
        return iter(list(anim.action.fcurves))
    bag = channelbag_for(id_block)
    return iter(list(bag.fcurves) if bag is not None else [])


def find_fcurve(id_block: Any, data_path: str, index: int = 0) -> Any:
    """The existing F-curve for ``data_path[index]`` on ``id_block``, or None (never creates one)."""
    for fcurve in iter_fcurves(id_block):
        if fcurve.data_path == data_path and fcurve.array_index == index:
            return fcurve
    return None


def clear_keyframe_points(fcurve: Any) -> None:
    """Remove every key of ``fcurve``."""
    points = fcurve.keyframe_points
    if hasattr(points, "clear"):
        points.clear()
        return
    while len(points):
        points.remove(points[len(points) - 1], fast=True)
