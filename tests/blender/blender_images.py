"""Reading rendered images back through Blender, for the tests that check what a render shows."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def image_pixels(path: Path) -> np.ndarray:
    """(h, w, 4) float pixels of an image file, read by Blender."""
    import bpy  # only the bpy tests import this module

    image = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = image.size
        pixels = np.empty(w * h * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
        return pixels.reshape(h, w, 4)
    finally:
        bpy.data.images.remove(image)
