"""The farm's tasks, as they run on a Dask worker: each worker renders through a Blender process of its own.

Blender is not imported into the worker. :class:`BlenderWorker`, a Dask worker plugin, starts a render process
(``python -m apollo_blender_core.blender.frame_render``, driven by ``render_farm.blender_process``) when the
worker starts; that process imports bpy in its main thread, keeps the scene open across the chunks the worker
renders and answers one request at a time through pipes. The worker's own threads (event loop, heartbeats,
profiler, communication) never share an interpreter with Blender: bpy releases the GIL inside its operators,
and other Python threads running then crash Blender's process now and then. The worker also stays responsive
while Blender renders a long frame. A render process that dies (a Blender crash, a kill) is started again and
the frame is tried again; the Dask worker itself is not lost.

The tasks take plain values: a job dict, the scene's bytes (shipped scenes) or None, ``(frame, name)`` pairs.
Frames are reported to the client through a Dask queue as soon as they are done.
"""

from __future__ import annotations

import os
import tempfile
import threading
from pathlib import Path
from typing import Any

try:
    from distributed import Queue, Variable, WorkerPlugin, get_client, get_worker
except ImportError:  # every module imports without Dask; the farm itself needs it (farm_client says so)
    WorkerPlugin = object  # type: ignore[misc,assignment]

from apollo_blender_core.errors import RenderError
from apollo_blender_core.render_farm.blender_process import BlenderExitedError, BlenderProcess, take_spare

PLUGIN_NAME = "apollo-blender-render"
ATTEMPTS = 2  # a frame that fails this many times (Blender's error, or its process dying) is reported and skipped
SHIPPED_SCENES = Path(tempfile.gettempdir()) / "apollo_render_farm"
DONE_WAIT_S = 5.0
NEEDS_GL = ("workbench", "eevee")


class BlenderWorker(WorkerPlugin):
    """Gives a Dask worker its render process, started with the worker and ended with it."""

    name = PLUGIN_NAME
    idempotent = True  # registered once per cluster; registering again keeps the running processes

    def __init__(self, threads: int | None = None) -> None:
        self.threads = threads
        self.blender: BlenderProcess | None = None

    def setup(self, worker: Any) -> None:
        self.blender = take_spare(self.threads) or BlenderProcess(self.threads)
        self.blender.start()

    def teardown(self, worker: Any) -> None:
        if self.blender is not None:
            self.blender.close()


def _blender() -> BlenderProcess:
    """The render process of the worker running the current task (started now if the worker has none)."""
    worker = get_worker()
    plugin = worker.plugins.get(PLUGIN_NAME)
    if not isinstance(plugin, BlenderWorker) or plugin.blender is None:
        plugin = BlenderWorker()
        plugin.setup(worker)
        worker.plugins[PLUGIN_NAME] = plugin
    assert plugin.blender is not None
    return plugin.blender


def held_bytes(data: bytes) -> bytes:
    """The scene's bytes as a task result, so a worker that dies holding them costs a recompute, not the job."""
    return data


def describe_scene(job: dict[str, Any], scene_bytes: bytes | None) -> dict[str, Any]:
    """What the job's scene holds (see ``frame_render.describe_scene``), from this worker's render process, and
    ``start_s``: what loading Blender and setting the scene up took that process (what a new worker costs).

    Raises:
        RenderError: the scene is missing, differs from the client's or cannot be opened; the engine or device
            is missing, or Blender dies setting the engine up (no OpenGL for Workbench and EEVEE).
    """
    job = _local_job(job, scene_bytes)
    try:
        answer = dict(_blender().call("describe", job))
        # a new worker pays for loading Blender and for opening and setting up the scene
        answer["start_s"] = answer.pop("import_s") + answer.pop("setup_s")
        return answer
    except BlenderExitedError as exc:
        hint = (f"; the {job['engine']} engine needs OpenGL (on a headless machine an EGL provider such as Mesa's "
                f"libegl1 + libgl1-mesa-dri): install one, or render with --engine cycles, which needs none"
                if job["engine"] in NEEDS_GL else "")
        raise RenderError(f"Blender could not set up the scene {job['scene']}: {exc}{hint}") from None


def render_chunk(job: dict[str, Any], scene_bytes: bytes | None, frames: list[tuple[int, str]]) -> int:
    """Render ``frames`` (``(number, file name)`` pairs) of the job's scene; returns how many were rendered.

    Frames the client already holds (the job's ``done`` variable) or that exist in the shared folder are skipped,
    so a chunk that Dask reruns after its worker died renders only what that worker had not finished. Each frame
    gets :data:`ATTEMPTS` tries; a frame that fails them all is reported with Blender's error.
    """
    job = _local_job(job, scene_bytes)
    queue = Queue(job["queue"])
    try:
        done = set(Variable(job["done"]).get(timeout=DONE_WAIT_S))
    except TimeoutError:
        done = set()
    shared = Path(job["frames_dir"]) if job["frames_dir"] else None
    blender = _blender()
    rendered = 0
    for frame, name in frames:
        message: dict[str, Any] = {"frame": frame, "name": name, "worker": job["worker"]}
        if frame in done or (shared is not None and (shared / name).is_file()):
            queue.put({**message, "pid": blender.pid, "device": None, "skipped": True})
            continue
        if shared is not None:
            message.update(_render_with_retries(blender, job, frame, shared / name))
        else:
            with tempfile.TemporaryDirectory(prefix="apollo_frame_") as folder:
                path = Path(folder) / name
                message.update(_render_with_retries(blender, job, frame, path))
                if message["error"] is None:
                    message["png"] = path.read_bytes()
        rendered += message["error"] is None
        queue.put(message)
    return rendered


def render_panel(job: dict[str, Any], scene_bytes: bytes | None, index: int, name: str) -> dict[str, Any]:
    """Render panel ``index`` of the job's figure scene (``apollo_blender_core.blender.figure.show_panel`` picks
    its frame, camera and ghosts); ``{"error": None or Blender's error, "png": its bytes, "seconds", "device",
    "pid", "worker"}``. The panel gets :data:`ATTEMPTS` tries."""
    job = _local_job(job, scene_bytes)
    blender = _blender()
    with tempfile.TemporaryDirectory(prefix="apollo_panel_") as folder:
        path = Path(folder) / name
        outcome = _render_with_retries(blender, job, index, path, request="panel")
        if outcome["error"] is None:
            outcome["png"] = path.read_bytes()
    return {**outcome, "worker": job["worker"]}


def _render_with_retries(blender: BlenderProcess, job: dict[str, Any], frame: int, path: Path,
                         request: str = "render") -> dict[str, Any]:
    """Render ``frame`` (a panel's index for ``request="panel"``) to ``path`` in up to :data:`ATTEMPTS` tries;
    the message fields of the outcome."""
    error = None
    for _ in range(ATTEMPTS):
        try:
            answer = blender.call(request, job, frame, str(path))
        except RenderError as exc:  # BlenderExitedError too: the next try starts a new render process
            error = str(exc)
            continue
        return {"error": None, "pid": blender.pid, **answer}
    return {"error": error, "pid": blender.pid, "device": None, "seconds": None}


def _local_job(job: dict[str, Any], scene_bytes: bytes | None) -> dict[str, Any]:
    """The job as this worker's render process needs it: the scene's local path (a shipped scene is written
    once per machine, named by its digest) and the worker's address for messages."""
    local = {**job, "worker": get_worker().address}
    if job.get("share_cores"):  # this machine's cores over the workers running
        local["threads"] = max(1, job["share_cores"] // max(1, len(get_client().nthreads())))
    if scene_bytes is not None:
        local["scene"] = str(_local_copy(job["digest"], scene_bytes))
    return local


def _local_copy(digest: str, scene_bytes: bytes) -> Path:
    path = SHIPPED_SCENES / f"{digest}.blend"
    if not path.is_file():
        SHIPPED_SCENES.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f".{digest}.{os.getpid()}.{threading.get_ident()}.part")
        part.write_bytes(scene_bytes)
        os.replace(part, path)
    return path
