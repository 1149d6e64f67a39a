"""The worker side of the render farm: open a .blend once per process and render frames of it to PNG.

A farm worker is a process with one task thread: Blender holds one open file per process, so the scene stays
open across the chunks that process renders, and reopens only when a task names another scene (by its content
digest). Tasks receive plain values (a job dict, the scene's bytes or None, ``(frame, name)`` pairs) and send one
message per frame to the client through a Dask queue: the frame's PNG bytes when the job ships them, else just the
news that the frame was written to the shared folder. Only this module of the farm imports bpy.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import bpy

from apollo_blender_core.blender import compat
from apollo_blender_core.blender.render import _render, _require_camera, configure_render, probe_engine
from apollo_blender_core.errors import RenderError

GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI")  # the order --device auto tries them in
ATTEMPTS = 2  # a frame that fails this many times is reported and skipped
SHIPPED_SCENES = Path(tempfile.gettempdir()) / "apollo_render_farm"
DONE_WAIT_S = 5.0

_open_digest: str | None = None
_devices: dict[str, str] = {}  # requested device -> what this process renders with


def describe_scene(job: dict[str, Any], scene_bytes: bytes | None) -> dict[str, Any]:
    """Open the job's scene and say what it holds: ``name``, ``frame_start``, ``frame_end``, ``fps``, ``camera``
    (a name or None), ``device`` (what this worker would render with) and ``blender`` (the version).

    Raises:
        RenderError: the file cannot be opened, differs from the client's, or the engine or device is missing.
    """
    scene = _open_scene(job, scene_bytes)
    probe_engine(job["engine"])
    return {
        "name": scene.name,
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "fps": scene.render.fps / scene.render.fps_base,
        "camera": scene.camera.name if scene.camera is not None else None,
        "device": _select_device(scene, job["engine"], job["device"]),
        "blender": bpy.app.version_string,
    }


def render_chunk(job: dict[str, Any], scene_bytes: bytes | None, frames: list[tuple[int, str]]) -> int:
    """Render ``frames`` (``(number, file name)`` pairs) of the job's scene; returns how many were rendered.

    Frames the client already holds (the job's ``done`` variable) or that exist in the shared folder are skipped,
    so a chunk that Dask reruns after its worker died renders only what that worker had not finished. Each frame
    gets :data:`ATTEMPTS` tries; a frame that fails them all is reported with Blender's error.
    """
    from distributed import Queue, Variable, get_worker

    scene = _open_scene(job, scene_bytes)
    device = _configure(scene, job)
    queue = Queue(job["queue"])
    try:
        done = set(Variable(job["done"]).get(timeout=DONE_WAIT_S))
    except TimeoutError:
        done = set()
    shared = Path(job["frames_dir"]) if job["frames_dir"] else None
    worker = get_worker().address
    rendered = 0
    for frame, name in frames:
        message: dict[str, Any] = {"frame": frame, "name": name, "worker": worker, "pid": os.getpid(),
                                   "device": device}
        if frame in done or (shared is not None and (shared / name).is_file()):
            queue.put({**message, "skipped": True})
            continue
        started = time.perf_counter()
        if shared is not None:
            message["error"] = _render_with_retries(scene, frame, shared / name)
        else:
            message["error"], message["png"] = _render_to_bytes(scene, frame, name)
        message["seconds"] = time.perf_counter() - started
        rendered += message["error"] is None
        queue.put(message)
    return rendered


def partial_path(final: Path) -> Path:
    """Where a frame is written before it is moved to ``final`` in one step (so no reader sees half a PNG)."""
    return final.with_name(f".{final.stem}.part.png")


def _render_with_retries(scene: Any, frame: int, final: Path) -> str | None:
    """Render ``frame`` to ``final``; None, or Blender's error when every attempt failed."""
    error = None
    for _ in range(ATTEMPTS):
        part = partial_path(final)
        try:
            render_frame(scene, frame, part)
            os.replace(part, final)
            return None
        except (RenderError, RuntimeError, OSError) as exc:
            error = str(exc).strip()
    return error


def _render_to_bytes(scene: Any, frame: int, name: str) -> tuple[str | None, bytes | None]:
    """Render ``frame`` in a private folder; ``(None, png bytes)`` or ``(error, None)``."""
    with tempfile.TemporaryDirectory(prefix="apollo_frame_") as folder:
        path = Path(folder) / name
        error = _render_with_retries(scene, frame, path)
        return (error, None) if error is not None else (None, path.read_bytes())


def render_frame(scene: Any, frame: int, path: Path) -> None:
    """Render one frame of an already configured ``scene`` to the PNG ``path``."""
    scene.frame_set(frame)
    previous = scene.render.filepath
    scene.render.filepath = str(path)
    try:
        with _quiet_stdout():
            _render(scene, animation=False)
    finally:
        scene.render.filepath = previous
    if not path.is_file():
        raise RenderError(f"the render of frame {frame} finished but wrote no file at {path}")


def _open_scene(job: dict[str, Any], scene_bytes: bytes | None) -> Any:
    """The job's scene, opened unless this process has it open already."""
    global _open_digest
    digest = job["digest"]
    if _open_digest != digest:
        path = _local_copy(digest, scene_bytes) if scene_bytes is not None else Path(job["scene"])
        if not path.is_file():
            raise RenderError(f"the scene {path} does not exist on worker {_worker_name()}; put it on a disk the "
                              f"workers share, or ship it (--ship)")
        if _file_digest(path, len(digest)) != digest:
            raise RenderError(f"the scene {path} on worker {_worker_name()} differs from the client's copy; "
                              f"make the shared disk agree, or ship the scene (--ship)")
        _open_digest = None
        try:
            with _quiet_stdout():
                bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        except RuntimeError as exc:
            raise RenderError(f"Blender cannot open {path}: {str(exc).strip()}") from None
        _open_digest = digest
    return bpy.context.scene


def _local_copy(digest: str, scene_bytes: bytes) -> Path:
    """The shipped scene written once per machine, named by its digest."""
    path = SHIPPED_SCENES / f"{digest}.blend"
    if not path.is_file():
        SHIPPED_SCENES.mkdir(parents=True, exist_ok=True)
        part = path.with_name(f".{digest}.{os.getpid()}.part")
        part.write_bytes(scene_bytes)
        os.replace(part, path)
    return path


def _file_digest(path: Path, chars: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()[:chars]


def _configure(scene: Any, job: dict[str, Any]) -> str:
    """Apply the job's render settings to ``scene`` once per chunk; returns the device used."""
    configure_render(scene, engine=job["engine"], resolution=job["resolution"], samples=job["samples"],
                     quality=job.get("quality", "preview"))
    _require_camera(scene)
    compat.set_image_output(scene, "PNG", color_mode="RGB")
    scene.render.use_file_extension = True
    threads = job["threads"]
    scene.render.threads_mode = "AUTO" if threads is None else "FIXED"
    if threads is not None:
        scene.render.threads = threads
    return _select_device(scene, job["engine"], job["device"])


def _select_device(scene: Any, engine: str, requested: str) -> str:
    """Point Cycles at the requested device (``auto``: the first GPU backend Blender finds, else the CPU);
    returns what renders, e.g. ``"CPU"``, ``"OPTIX (NVIDIA H100)"`` or ``"OpenGL"`` for Workbench/EEVEE."""
    if engine != "cycles":
        return "OpenGL"
    if requested not in _devices:
        _devices[requested] = _find_device(requested)
    found = _devices[requested]
    if found == "CPU":
        scene.cycles.device = "CPU"
        return found
    backend = found.split(" ")[0]
    prefs = bpy.context.preferences.addons["cycles"].preferences
    prefs.compute_device_type = backend
    for device in prefs.devices:
        device.use = device.type == backend
    scene.cycles.device = "GPU"
    return found


def _find_device(requested: str) -> str:
    if requested == "cpu":
        return "CPU"
    prefs = bpy.context.preferences.addons["cycles"].preferences
    backends = GPU_BACKENDS if requested == "auto" else (requested.upper(),)
    offered = [item.identifier for item in prefs.bl_rna.properties["compute_device_type"].enum_items]
    for backend in backends:
        if backend not in offered:
            continue
        prefs.compute_device_type = backend
        prefs.refresh_devices()
        names = [device.name for device in prefs.get_devices_for_type(backend) if device.type == backend]
        if names:
            return f"{backend} ({', '.join(names)})"
    if requested == "auto":
        return "CPU"
    raise RenderError(f"Blender finds no {requested.upper()} device on worker {_worker_name()} (this build offers "
                      f"{', '.join(b for b in offered if b != 'NONE') or 'no GPU backend'}); use --device auto or cpu")


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except ValueError:  # not inside a Dask worker
        return f"pid {os.getpid()}"


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Keep Blender's per-frame log lines ("Saved: ...") off the worker's stdout; errors still raise."""
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
