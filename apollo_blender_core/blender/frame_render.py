"""The render process of a farm worker: Blender in the main thread of a process of its own, rendering frames on request.

``python -m apollo_blender_core.blender.frame_render`` reads requests on stdin and answers each on stdout
(:class:`multiprocessing.connection.Connection` framing: pickled tuples); what Blender prints goes to stderr.
The Dask worker that started it (``apollo_blender_core.render_farm.worker``) sends one request at a time:

- ``("describe", job)``: open the job's scene, set its engine up (for Workbench and EEVEE that is a tiny render,
  so a machine without OpenGL fails here, before any frame) and answer what it holds;
- ``("render", job, frame, path)``: render one frame to the PNG ``path`` (written as ``.<name>.part.png`` and
  moved into place, so no reader sees half a file); answers ``{"seconds", "device"}``;
- ``("panel", job, index, path)``: the same for panel ``index`` of a figure scene (``blender.figure.show_panel``
  chooses its frame, camera and ghosts).

Each answer is ``("ok", value)`` or ``("error", message)``. The scene stays open across requests and is reopened
only for another scene (by content digest); the render settings are applied again only when the job's change.
End of input ends the process. Blender is imported here, in the main thread, and no other Python thread runs in
this process: bpy is not made to share its interpreter with the threads of a Dask worker.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

_IMPORT_STARTED = time.perf_counter()

import bpy  # noqa: E402

from apollo_blender_core.blender import compat  # noqa: E402
from apollo_blender_core.blender.render import _render, _require_camera, configure_render  # noqa: E402
from apollo_blender_core.errors import RenderError  # noqa: E402

IMPORT_S = time.perf_counter() - _IMPORT_STARTED  # what loading Blender cost this process

GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "METAL", "ONEAPI")  # the order --device auto tries them in
#: The job keys that change how a frame is rendered (the scene is keyed by its digest).
SETTINGS_KEYS = ("engine", "samples", "resolution", "quality", "threads", "device")

_open_digest: str | None = None
_configured: tuple[Any, ...] | None = None
_devices: dict[str, str] = {}  # requested device -> what this process renders with


def describe_scene(job: dict[str, Any]) -> dict[str, Any]:
    """Open the job's scene and say what it holds: ``name``, ``frame_start``, ``frame_end``, ``fps``, ``camera``
    (a name or None), ``device`` (what this process would render with), ``blender`` (the version),
    ``import_s`` (what importing bpy took this process) and ``setup_s`` (opening and setting up the scene).

    Raises:
        RenderError: the file cannot be opened, differs from the client's, or the engine or device is missing.
    """
    started = time.perf_counter()
    scene = _open_scene(job)
    camera = scene.camera.name if scene.camera is not None else None
    device = _configure(scene, job) if camera is not None else _select_device(scene, job["engine"], job["device"])
    return {
        "name": scene.name,
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "fps": scene.render.fps / scene.render.fps_base,
        "camera": camera,
        "device": device,
        "blender": bpy.app.version_string,
        "import_s": IMPORT_S,
        "setup_s": time.perf_counter() - started,
    }


def render_to(job: dict[str, Any], frame: int, path: str) -> dict[str, Any]:
    """Render ``frame`` of the job's scene to the PNG ``path``; ``{"seconds": render time, "device": ...}``.

    Raises:
        RenderError: Blender could not render or write the frame.
    """
    scene = _open_scene(job)
    return _render_configured(scene, job, frame, Path(path))


def render_panel_to(job: dict[str, Any], index: int, path: str) -> dict[str, Any]:
    """Render panel ``index`` of the job's figure scene to the PNG ``path``: its frame, camera and ghosts as
    :func:`apollo_blender_core.blender.figure.show_panel` sets them; answers as :func:`render_to`.

    Raises:
        RenderError: the scene holds no figure, or no such panel; Blender could not render or write it.
    """
    from apollo_blender_core.blender.figure import show_panel

    scene = _open_scene(job)
    show_panel(scene, index)
    return _render_configured(scene, job, scene.frame_current, Path(path))


def _render_configured(scene: Any, job: dict[str, Any], frame: int, final: Path) -> dict[str, Any]:
    device = _configure(scene, job)
    started = time.perf_counter()
    part = partial_path(final)
    try:
        render_frame(scene, frame, part)
        os.replace(part, final)
    except OSError as exc:
        raise RenderError(f"cannot write frame {frame} to {final}: {exc.strerror or exc}") from None
    return {"seconds": time.perf_counter() - started, "device": device}


def partial_path(final: Path) -> Path:
    """Where a frame is written before it is moved to ``final`` in one step (so no reader sees half a PNG)."""
    return final.with_name(f".{final.stem}.part.png")


def render_frame(scene: Any, frame: int, path: Path) -> None:
    """Render one frame of an already configured ``scene`` to the PNG ``path``."""
    scene.frame_set(frame)
    previous = scene.render.filepath
    scene.render.filepath = str(path)
    try:
        _render(scene, animation=False)
    except RuntimeError as exc:
        raise RenderError(f"Blender could not render frame {frame}: {str(exc).strip()}") from None
    finally:
        scene.render.filepath = previous
    if not path.is_file():
        raise RenderError(f"the render of frame {frame} finished but wrote no file at {path}")


def _open_scene(job: dict[str, Any]) -> Any:
    """The job's scene, opened unless this process has it open already."""
    global _open_digest, _configured
    digest = job["digest"]
    if _open_digest != digest:
        path = Path(job["scene"])
        where = job.get("worker") or f"pid {os.getpid()}"
        if not path.is_file():
            raise RenderError(f"the scene {path} does not exist on worker {where}; put it on a disk the workers "
                              f"share, or ship it (--ship)")
        if _file_digest(path, len(digest)) != digest:
            raise RenderError(f"the scene {path} on worker {where} differs from the client's copy; make the shared "
                              f"disk agree, or ship the scene (--ship)")
        _open_digest = _configured = None
        try:
            bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
        except RuntimeError as exc:
            raise RenderError(f"Blender cannot open {path}: {str(exc).strip()}") from None
        _open_digest = digest
    return bpy.context.scene


def _file_digest(path: Path, chars: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()[:chars]


def _configure(scene: Any, job: dict[str, Any]) -> str:
    """Apply the job's render settings to ``scene`` unless they are applied already; returns the device used."""
    global _configured
    wanted = tuple(str(job.get(key)) for key in SETTINGS_KEYS)
    if _configured != wanted:
        configure_render(scene, engine=job["engine"], resolution=job["resolution"], samples=job["samples"],
                         quality=job.get("quality", "preview"))
        _require_camera(scene)
        compat.set_image_output(scene, "PNG", color_mode="RGB")
        scene.render.use_file_extension = True
        threads = job["threads"]
        scene.render.threads_mode = "AUTO" if threads is None else "FIXED"
        if threads is not None:
            scene.render.threads = threads
        _configured = wanted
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
    raise RenderError(f"Blender finds no {requested.upper()} device here (this build offers "
                      f"{', '.join(b for b in offered if b != 'NONE') or 'no GPU backend'}); use --device auto or cpu")


REQUESTS: dict[str, Callable[..., dict[str, Any]]] = {"describe": describe_scene, "render": render_to,
                                                      "panel": render_panel_to}


def serve(requests: Connection, answers: Connection) -> None:
    """Answer requests until the input ends."""
    while True:
        try:
            name, *args = requests.recv()
        except EOFError:
            return
        try:
            answer: tuple[str, Any] = ("ok", REQUESTS[name](*args))
        except RenderError as exc:
            answer = ("error", str(exc))
        except Exception as exc:  # Blender's own errors (RuntimeError, ...) travel as text, the process lives on
            answer = ("error", f"{type(exc).__name__}: {str(exc).strip()}")
        answers.send(answer)


def main() -> None:
    """Serve on stdin/stdout, with fd 1 handed to stderr so that Blender's prints never mix with the answers."""
    answers = Connection(os.dup(1), readable=False)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    serve(Connection(os.dup(0), writable=False), answers)


if __name__ == "__main__":
    main()
