"""One farm job: a .blend scene's frames rendered by the workers of a Dask cluster into a PNG sequence (+ MP4).

The client hashes the scene, asks one worker to describe it (frame range, fps, camera), names every frame by
content (:func:`~apollo_blender_core.render_farm.plan.frame_name`), skips the frames the output folder already
has, and submits the rest in chunks, one task each. Workers call the functions of :data:`WORKER_MODULE` by name,
so this package never imports Blender.

Where the scene and the frames travel:

- shared disk (default): workers open the scene at its path and write frames straight into the output folder;
- ``ship=True`` (no shared disk): the scene's bytes travel once to the scheduler as the input of a small task
  whose result every render task depends on (unlike scattered data, Dask recomputes it when the worker holding
  it dies), and each frame's PNG comes back as bytes, written by the client.

Each frame is reported to the client through a Dask queue as soon as it is done. When a worker dies, Dask reruns
its chunk elsewhere; the rerun skips the frames the client already has (a Dask variable lists them) or that are
already on the shared disk, so only the unfinished frames are rendered again.
"""

from __future__ import annotations

import importlib
import os
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from apollo_blender_core.errors import RenderError
from apollo_blender_core.render_farm.cluster import DaskClient, worker_count
from apollo_blender_core.render_farm.plan import (
    RenderSettings,
    chunk_frames,
    default_chunk_size,
    frame_name,
    output_paths,
    resolve_frame_range,
    scene_digest,
)
from apollo_blender_core.render_farm.progress import FrameProgress

WORKER_MODULE = "apollo_blender_core.blender.frame_render"
POLL_S = 0.05


@dataclass(frozen=True)
class WorkerFunction:
    """A function of :data:`WORKER_MODULE`, imported by name where it runs (in a worker process)."""

    name: str

    def __call__(self, *args: Any) -> Any:
        if "bpy" not in sys.modules:
            _hide_blender_script_folders()
        return getattr(importlib.import_module(WORKER_MODULE), self.name)(*args)


def _hide_blender_script_folders() -> None:
    """Drop ``sys.path`` entries holding Blender's Python-side ``bpy`` package (``scripts/modules``).

    A worker spawned by a client that had Blender loaded inherits its ``sys.path``, where that package would
    shadow the compiled module and fail (``No module named '_bpy'``); Blender adds the folder back on import.
    """
    sys.path[:] = [entry for entry in sys.path if not Path(entry, "bpy", "__init__.py").is_file()]


@dataclass(frozen=True)
class SceneInfo:
    """What a worker found in the scene."""

    name: str
    frame_start: int
    frame_end: int
    fps: float
    camera: str | None
    device: str  # what that worker renders with: "CPU", "OPTIX (...)", "OpenGL"
    blender: str


@dataclass(frozen=True)
class FrameReport:
    """One frame as a worker reported it."""

    frame: int
    worker: str
    pid: int
    device: str
    seconds: float | None = None  # render time, None for a frame found already written
    error: str | None = None


@dataclass
class FarmResult:
    """What a job rendered, reused and failed to render."""

    scene: SceneInfo
    frames_dir: Path
    frames: list[Path]  # every frame of the range that exists now, in order
    rendered: dict[int, FrameReport] = field(default_factory=dict)  # frames this job finished
    reused: list[int] = field(default_factory=list)  # frames the folder already had
    failed: dict[int, str] = field(default_factory=dict)  # frame -> Blender's error
    video: Path | None = None
    elapsed_s: float = 0.0

    @property
    def devices(self) -> set[str]:
        return {report.device for report in self.rendered.values()} or {self.scene.device}

    def summary(self) -> str:
        done = len(self.rendered)
        rate = f", {done / self.elapsed_s:.2f} frames/s" if done and self.elapsed_s > 0 else ""
        lines = [f"scene {self.scene.name!r} (Blender {self.scene.blender}): {done} frames rendered, "
                 f"{len(self.reused)} already there, {len(self.failed)} failed in {self.elapsed_s:.1f} s{rate}",
                 f"  device: {', '.join(sorted(self.devices))}", f"  frames: {self.frames_dir}"]
        if self.video is not None:
            lines.append(f"  video: {self.video} at {self.scene.fps:g} fps")
        lines += [f"  frame {frame} failed: {error}" for frame, error in sorted(self.failed.items())]
        return "\n".join(lines)


def check_scene_path(scene: Path) -> Path:
    """The absolute path of an existing ``.blend`` file; raises :class:`RenderError` otherwise."""
    path = Path(scene).expanduser().resolve()
    if path.suffix.lower() != ".blend":
        raise RenderError(f"the scene must be a .blend file, got {scene}")
    if not path.is_file():
        raise RenderError(f"the scene {scene} does not exist")
    return path


def render_scene(
    client: DaskClient,
    scene: Path,
    out: Path,
    *,
    settings: RenderSettings | None = None,
    frames: tuple[int | None, int | None] = (None, None),
    chunk: int | None = None,
    ship: bool = False,
    progress: bool = True,
    on_frame: Callable[[FrameReport], None] | None = None,
) -> FarmResult:
    """Render ``frames`` of the .blend ``scene`` on the workers of ``client`` into ``out``.

    Args:
        settings: how to render (default: :class:`RenderSettings`'s defaults).
        out: a folder for the PNG frames, or an ``.mp4`` (frames in ``<stem>_frames/`` beside it).
        frames: ``(first, last)`` from :func:`~apollo_blender_core.render_farm.plan.parse_frame_range`
            (None: the scene's own start / end; negatives count from the end).
        chunk: frames per task (default: about four tasks per worker, at most 16 frames each).
        ship: send the scene to the workers and the frames back through Dask (workers without a shared disk).
        progress: show a progress bar on stderr.
        on_frame: called on the client with each frame's report as it arrives.

    Returns:
        the :class:`FarmResult`; frames that failed twice are in ``failed`` and leave out the MP4.

    Raises:
        RenderError: a bad scene path, output or frame range, a scene without a camera, a missing engine or
            device; all checked before any frame is rendered.
    """
    started = time.perf_counter()
    settings = settings or RenderSettings()
    scene = check_scene_path(scene)
    frames_dir, video = output_paths(Path(out))
    try:
        frames_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the frames folder {frames_dir}: {exc.strerror}") from None
    digest = scene_digest(scene)
    job_id = uuid.uuid4().hex[:12]
    job = {"scene": None if ship else str(scene), "digest": digest, "engine": settings.engine,
           "samples": settings.samples, "resolution": list(settings.resolution), "device": settings.device,
           "quality": settings.quality, "threads": settings.threads, "frames_dir": None if ship else str(frames_dir),
           "queue": f"apollo-frames-{job_id}", "done": f"apollo-done-{job_id}"}
    scene_bytes = client.submit(held_bytes, scene.read_bytes(), key=f"scene-{job_id}") if ship else None
    describe = client.submit(WorkerFunction("describe_scene"), job, scene_bytes, key=f"describe-{job_id}")
    info = SceneInfo(**describe.result())
    if info.camera is None:
        raise RenderError(f"scene {info.name!r} in {scene} has no camera; add one and make it the scene camera")
    numbers = resolve_frame_range(frames, info.frame_start, info.frame_end)
    names = {number: frame_name(digest, settings, number) for number in numbers}
    result = FarmResult(info, frames_dir, [], video=video)
    result.reused = [n for n in numbers if (frames_dir / names[n]).is_file()]
    todo = [n for n in numbers if n not in set(result.reused)]
    if todo:
        size = chunk or default_chunk_size(len(todo), worker_count(client))
        tasks = [[(n, names[n]) for n in part] for part in chunk_frames(todo, size)]
        _run_tasks(client, job, scene_bytes, tasks, result, progress, on_frame)
    missing = [n for n in numbers if n not in result.failed and not (frames_dir / names[n]).is_file()]
    if missing:
        raise RenderError(f"{len(missing)} frame(s) were reported done but are not in {frames_dir}, first {missing[0]}")
    result.frames = [frames_dir / names[n] for n in numbers if n not in result.failed]
    if video is not None and not result.failed:
        from apollo_blender_core.blender.video import assemble_mp4  # no bpy: FFmpeg from imageio-ffmpeg

        assemble_mp4(result.frames, video, info.fps)
    elif video is not None:
        result.video = None
    result.elapsed_s = time.perf_counter() - started
    return result


def held_bytes(data: bytes) -> bytes:
    """The scene's bytes as a task result, so a worker that dies holding them costs a recompute, not the job."""
    return data


def _run_tasks(client: DaskClient, job: dict[str, Any], scene_bytes: Any, tasks: list[list[tuple[int, str]]],
               result: FarmResult, progress: bool, on_frame: Callable[[FrameReport], None] | None) -> None:
    """Submit one task per chunk and take in the frame messages until every task has finished."""
    from distributed import Queue, Variable

    queue, done = Queue(job["queue"], client=client), Variable(job["done"], client=client)
    done.set([])
    bar = FrameProgress(len(result.reused) + sum(map(len, tasks)), done=len(result.reused), enabled=progress)
    finished: set[int] = set()
    futures = [client.submit(WorkerFunction("render_chunk"), job, scene_bytes, task, key=f"render-{job['queue']}-{i}")
               for i, task in enumerate(tasks)]
    try:
        while True:
            all_done = all(future.done() for future in futures)  # before the drain: their messages are queued
            for future in futures:
                _raise_task_error(future)
            messages = queue.get(batch=True)
            for message in messages:
                report = _take_message(message, result, finished)
                if report is not None:
                    bar.frame_done(report.worker)
                    if on_frame is not None:
                        on_frame(report)
            if messages:
                done.set(sorted(finished))
            if all_done and not messages:
                break
            if not messages:
                time.sleep(POLL_S)
    finally:
        bar.close()
        client.cancel(futures)
        done.delete()
        queue.close()


def _take_message(message: dict[str, Any], result: FarmResult, finished: set[int]) -> FrameReport | None:
    """Record one frame message (writing shipped PNG bytes); None for a frame already recorded."""
    frame = int(message["frame"])
    if frame in finished:
        return None  # a rerun chunk reporting a frame that its dead worker had sent already
    finished.add(frame)
    report = FrameReport(frame, message["worker"], message["pid"], message["device"], message.get("seconds"),
                         message.get("error"))
    if report.error is not None:
        result.failed[frame] = report.error
        return report
    png = message.get("png")
    if png is not None:
        _write_atomically(result.frames_dir / message["name"], png)
    result.rendered[frame] = report
    return report


def _write_atomically(path: Path, data: bytes) -> None:
    part = path.with_name(f".{path.name}.{os.getpid()}.part")
    part.write_bytes(data)
    os.replace(part, path)


def _raise_task_error(future: Any) -> None:
    """Re-raise a task's own error (RenderError from the worker as it is; a lost worker as a RenderError)."""
    if future.status in ("pending", "finished", "lost"):  # lost: its worker died; Dask computes it again
        return
    if future.status != "error":  # cancelled: Dask gave up on it without a result
        raise RenderError(f"render task {future.key} ended {future.status} without a result; rerun the job "
                          "(frames already rendered are kept)")
    exc = future.exception()
    if isinstance(exc, RenderError):
        raise exc
    raise RenderError(f"render task {future.key} failed: {type(exc).__name__}: {exc}") from None
