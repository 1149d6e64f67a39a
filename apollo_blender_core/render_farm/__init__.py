"""Distributed rendering of .blend scenes on a Dask cluster: chunks of frames, content-addressed PNGs, an MP4.

Pure orchestration: this package never imports Blender. Each worker renders through a process running
:mod:`apollo_blender_core.blender.frame_render`, which opens each scene once. Dask is needed only when a job runs
(``pip install 'apollo_blender[render]'``).

    from apollo_blender_core.render_farm import RenderSettings, farm_client, render_scene

    with farm_client(workers=2) as client:
        result = render_scene(client, Path("scene.blend"), Path("out.mp4"),
                              settings=RenderSettings(engine="cycles", samples=16, resolution=(640, 360)))
"""

from __future__ import annotations

from apollo_blender_core.render_farm.cluster import dashboard_link, farm_client
from apollo_blender_core.render_farm.job import FarmResult, FrameReport, SceneInfo, render_scene
from apollo_blender_core.render_farm.plan import (
    RenderSettings,
    chunk_frames,
    frame_name,
    scene_digest,
)

__all__ = [
    "FarmResult",
    "FrameReport",
    "RenderSettings",
    "SceneInfo",
    "chunk_frames",
    "dashboard_link",
    "farm_client",
    "frame_name",
    "render_scene",
    "scene_digest",
]
