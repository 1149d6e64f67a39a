"""The scene as a file: emptied for a figure built from nothing (:func:`clear_scene`) and saved as ``.blend``
(:func:`save_blend`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import bpy

from apollo_blender_core.blender.primitives import flush_primitives
from apollo_blender_core.errors import RenderError


def clear_scene(scene: Any | None = None) -> Any:
    """Remove every object of ``scene`` (the factory cube, light and camera included) and orphaned data;
    returns the scene. Use it at the top of a script that builds a figure from nothing."""
    scene = scene or bpy.context.scene
    for obj in list(scene.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for collection in list(scene.collection.children):
        if collection.users <= 1 and not collection.objects and not collection.children:
            bpy.data.collections.remove(collection)
    for datablocks in (bpy.data.meshes, bpy.data.cameras, bpy.data.lights, bpy.data.curves):
        for block in list(datablocks):
            if block.users == 0:
                datablocks.remove(block)
    return scene


def save_blend(path: str | Path, *, compress: bool = False) -> Path:
    """Save the current file as ``path`` (``.blend`` appended when missing); returns the path written."""
    out = Path(path).expanduser().resolve()
    if out.suffix != ".blend":
        out = out.with_name(out.name + ".blend")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the folder {out.parent} for {out.name}: {exc.strerror}") from None
    flush_primitives()
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(out), check_existing=False, compress=compress)
    except RuntimeError as exc:
        raise RenderError(f"could not save {out}: {exc}") from None
    return out
