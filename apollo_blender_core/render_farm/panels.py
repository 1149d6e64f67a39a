"""A figure's panels rendered on a Dask cluster: one task per panel of a saved figure scene.

The figure's .blend holds its panels (``blender.figure`` stores them on the scene), so a task needs only the scene
and a panel's index: the worker's Blender process (``render_farm.worker``) opens the scene once, shows the panel
(its frame, camera and ghosts) and renders it. The PNG comes back through Dask as bytes and the client writes it,
so only the scene needs a shared disk, or travels with ``ship=True``.
"""

from __future__ import annotations

import uuid
from pathlib import Path

from apollo_blender_core.errors import RenderError
from apollo_blender_core.render_farm.cluster import DaskClient
from apollo_blender_core.render_farm.job import check_scene_path, farm_job, ship_scene, write_atomically
from apollo_blender_core.render_farm.plan import RenderSettings, scene_digest


def panel_name(index: int) -> str:
    """The file name of panel ``index`` (``panel_00.png``)."""
    return f"panel_{index:02d}.png"


def render_panels_on_farm(client: DaskClient, blend: Path, count: int, out_dir: Path, settings: RenderSettings,
                          *, ship: bool = False, progress: bool = True) -> list[Path]:
    """Render the ``count`` panels of the figure scene ``blend`` on the workers of ``client`` into ``out_dir``
    (``panel_00.png``, ...); returns their paths in panel order.

    Args:
        settings: how to render (the figure's panel resolution, engine, samples, look).
        ship: send the scene to the workers (no shared disk); the panels always come back through Dask.
        progress: a progress bar over the panels on stderr.

    Raises:
        RenderError: a bad scene path, or a panel that failed twice (Blender's error is in the message).
    """
    from distributed import as_completed

    from apollo_blender_core.progress import Progress
    from apollo_blender_core.render_farm.worker import render_panel

    scene = check_scene_path(blend)
    if count < 1:
        raise RenderError(f"a figure has at least one panel, got {count}")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the panels folder {out_dir}: {exc.strerror}") from None
    job_id = uuid.uuid4().hex[:12]
    job = farm_job(client, scene, scene_digest(scene), settings, job_id)
    scene_bytes = ship_scene(client, scene, job_id) if ship else None
    futures = {client.submit(render_panel, job, scene_bytes, index, panel_name(index),
                             key=f"panel-{job_id}-{index}"): index for index in range(count)}
    paths: dict[int, Path] = {}
    failed: dict[int, str] = {}
    bar = Progress(count, desc="panels", unit="panel", enabled=progress, leave=True)
    try:
        for future, outcome in as_completed(futures, with_results=True, raise_errors=False):
            index = futures[future]
            if future.status == "error":
                failed[index] = f"{type(outcome).__name__}: {outcome}"
            elif outcome["error"] is not None:
                failed[index] = outcome["error"]
            else:
                paths[index] = out_dir / panel_name(index)
                write_atomically(paths[index], outcome["png"])
            bar.update(1)
    finally:
        bar.close()
        client.cancel(list(futures))
    if failed:
        first = min(failed)
        raise RenderError(f"{len(failed)} of {count} panel(s) failed to render twice; panel {first}: {failed[first]}")
    return [paths[index] for index in range(count)]
