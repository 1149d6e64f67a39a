"""Where the objects of a Blender scene are: the objects a render shows, the world bounding-box corners of chosen
objects over frames, and the centre, size and lowest point of a subject (what the camera, the lights and the ground
are fitted to).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.blender.primitives import flush_primitives
from apollo_blender_core.errors import RenderError


def mesh_like(obj: Any) -> bool:
    return obj.type in {"MESH", "CURVE", "FONT", "SURFACE", "META"}


def rendered_objects(scene: Any) -> list[Any]:
    """The objects of ``scene`` a render shows now: not hidden themselves (``hide_render``) and in a collection
    whose every parent up to the scene's is shown in renders too."""
    shown: set[int] = set()
    pending = [scene.collection]
    while pending:
        collection = pending.pop()
        if collection.as_pointer() in shown:
            continue
        shown.add(collection.as_pointer())
        pending.extend(child for child in collection.children if not child.hide_render)
    return [obj for obj in scene.objects if not obj.hide_render
            and any(c.as_pointer() in shown for c in obj.users_collection)]


def _with_children(objects: Iterable[Any]) -> list[Any]:
    out: list[Any] = []
    seen: set[str] = set()
    stack = list(objects)
    while stack:
        obj = stack.pop()
        if obj.name in seen:
            continue
        seen.add(obj.name)
        out.append(obj)
        stack.extend(obj.children)
    return out


def _resolve_objects(objects: Any) -> list[Any]:
    """Objects from a list of objects / names, a collection, an object, or anything with ``.objects``."""
    if objects is None:
        return [obj for obj in bpy.context.scene.objects if mesh_like(obj)]
    if isinstance(objects, bpy.types.Collection):
        return list(objects.all_objects)
    if isinstance(objects, bpy.types.Object):
        return [objects]
    collection = getattr(objects, "collection", None)
    if isinstance(collection, bpy.types.Collection):  # a ChainBlender, a primitive set
        return list(collection.all_objects)
    if hasattr(objects, "objects") and not isinstance(objects, (list, tuple)):
        inner = objects.objects
        return _resolve_objects(list(inner() if callable(inner) else inner))
    resolved = []
    for item in objects:
        if isinstance(item, str):
            obj = bpy.data.objects.get(item)
            if obj is None:
                raise RenderError(f"no object named {item!r} to frame; check the name (bpy.data.objects)")
            resolved.append(obj)
        elif isinstance(item, (list, tuple)):
            resolved.extend(_resolve_objects(item))
        else:
            resolved.extend(_resolve_objects(item))
    return resolved


def world_bounding_points(
    objects: Any, frames: Sequence[int] | None = None, scene: Any | None = None
) -> NDArray[np.float64]:
    """World-space bounding-box corners ``(k, 3)`` of the visible geometry of ``objects`` (and their children)
    at each of ``frames`` (default: the current frame). The scene is returned to its current frame."""
    scene = scene or bpy.context.scene
    flush_primitives()
    chosen = [obj for obj in _with_children(_resolve_objects(objects)) if mesh_like(obj)]
    if not chosen:
        raise RenderError("nothing to frame: the chosen objects hold no meshes, curves or text")
    current = scene.frame_current
    sample_frames = [current] if frames is None else list(frames)
    corners: list[NDArray[np.float64]] = []
    try:
        for frame in sample_frames:
            if frames is not None:
                scene.frame_set(int(frame))
            depsgraph = bpy.context.evaluated_depsgraph_get()
            for obj in chosen:
                if obj.hide_render:
                    continue
                # the evaluated object: curves, text and modifiers only have their real extent there
                evaluated = obj.evaluated_get(depsgraph)
                box = _evaluated_box(evaluated)
                if box is None:
                    continue
                M = np.array(evaluated.matrix_world, dtype=np.float64)
                corners.append(box @ M[:3, :3].T + M[:3, 3])
    finally:
        if frames is not None:
            scene.frame_set(current)
    if not corners:
        raise RenderError("nothing to frame: the chosen objects are hidden or empty on every sampled frame")
    return np.concatenate(corners, axis=0)


def _evaluated_box(evaluated: Any) -> NDArray[np.float64] | None:
    """Local bounding-box corners (8, 3) of an evaluated object, or None when it has no geometry."""
    if evaluated.type == "MESH":
        box = np.array([tuple(c) for c in evaluated.bound_box], dtype=np.float64)
        return box if len(evaluated.data.vertices) else None
    # curves and text: bound_box of an empty curve is a unit cube placeholder, so measure the evaluated mesh
    mesh = evaluated.to_mesh()
    try:
        n = len(mesh.vertices)
        if n == 0:
            return None
        co = np.empty(3 * n, dtype=np.float64)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(n, 3)
        lo, hi = co.min(axis=0), co.max(axis=0)
        return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]] for i in (0, 1) for j in (0, 1)
                         for k in (0, 1)])
    finally:
        evaluated.to_mesh_clear()


def subject_bounds(objects: Any, scene: Any,
                    points: ArrayLike | None = None) -> tuple[NDArray[np.float64], float, float]:
    """Centre (3,), diagonal (m) and lowest z of ``points (n, 3)``, else of ``objects`` (default: all meshes in
    the scene)."""
    if points is not None:
        chosen = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    else:
        try:
            chosen = world_bounding_points(objects, None, scene)
        except RenderError:
            chosen = np.zeros((0, 3))
    if len(chosen) == 0:
        return np.zeros(3), 1.0, 0.0
    lo, hi = chosen.min(axis=0), chosen.max(axis=0)
    return 0.5 * (lo + hi), float(np.linalg.norm(hi - lo)), float(lo[2])
