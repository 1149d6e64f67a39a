"""Image textures of display planes (maps, camera images) in a bpy scene: read them, compare them, save them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def image_of(obj: Any) -> Any:
    """The image of the first image-texture node in ``obj``'s first material."""
    return next(node.image for node in obj.data.materials[0].node_tree.nodes if node.type == "TEX_IMAGE")


def assert_same_textures(objects: list[Any], fresh: list[Any], size: tuple[int, int]) -> None:
    """Each object's texture has ``size`` and the pixels of the matching freshly built object's."""
    for obj, built in zip(objects, fresh, strict=True):
        image, fresh_image = image_of(obj), image_of(built)
        assert tuple(image.size) == tuple(fresh_image.size) == size
        np.testing.assert_array_equal(np.array(image.pixels[:]), np.array(fresh_image.pixels[:]))


def assert_saved_with_its_pixels(plane: Any, path: Path, size: tuple[int, int]) -> None:
    """Save the scene to ``path``, open it again: ``plane``'s image comes back with its size and pixels."""
    import bpy

    image_name, pixels = image_of(plane).name, np.array(image_of(plane).pixels[:])
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.open_mainfile(filepath=str(path))
    reopened = bpy.data.images[image_name]
    assert tuple(reopened.size) == size
    assert np.allclose(np.array(reopened.pixels[:]), pixels, atol=0.5 / 255)
