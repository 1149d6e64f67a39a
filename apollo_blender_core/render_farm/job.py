"""One farm job: a .blend scene's frames rendered by the workers of a Dask cluster into a PNG sequence (+ MP4).

The client hashes the scene, asks one worker to describe it (frame range, fps, camera), names every frame by
content (:func:`~apollo_blender_core.render_farm.plan.frame_name`), skips the frames the output folder already
has, and submits the rest in chunks, one task each. The tasks (``render_farm.worker``) render through a Blender
process per worker, so this package never imports Blender.

Where the scene and the frames travel:

- shared disk (default): workers open the scene at its path and write frames straight into the output folder;
- ``ship=True`` (no shared disk): the scene's bytes travel once to the scheduler as the input of a small task
  whose result every render task depends on (unlike scattered data, Dask recomputes it when the worker holding
  it dies), and each frame's PNG comes back as bytes, written by the client.

Each frame is reported to the client through a Dask queue as soon as it is done. When a worker dies, Dask reruns
its chunk elsewhere; the rerun skips the frames the client already has (a Dask variable lists them) or that are
already on the shared disk, so only the unfinished frames are rendered again. On the embedded cluster
(``render_farm.local``) the job starts further workers only when its frames show that they pay.
"""

from __future__ import annotations

import os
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

POLL_S = 0.05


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
    pid: int | None  # the Blender process that rendered it
    device: str | None  # None for a frame found already written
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
    lost_workers: list[str] = field(default_factory=list)  # workers that left the cluster during the job

    @property
    def devices(self) -> set[str]:
        return {report.device for report in self.rendered.values() if report.device} or {self.scene.device}

    def summary(self) -> str:
        done = len(self.rendered)
        rate = f", {done / self.elapsed_s:.2f} frames/s" if done and self.elapsed_s > 0 else ""
        workers = len({report.worker for report in self.rendered.values() if report.seconds is not None})
        rate += f" on {workers} worker{'s' if workers != 1 else ''}" if workers else ""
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
    notice: Callable[[str], None] | None = None,
) -> FarmResult:
    """Render ``frames`` of the .blend ``scene`` on the workers of ``client`` into ``out``.

    Args:
        settings: how to render (default: :class:`RenderSettings`'s defaults).
        out: a folder for the PNG frames, or an ``.mp4`` (frames in ``<stem>_frames/`` beside it).
        frames: ``(first, last)`` from :func:`~apollo_blender_core.planning.replay_plan.parse_frame_range`
            (None: the scene's own start / end; negatives count from the end).
        chunk: frames per task (default: about four tasks per worker, at most 16 frames each).
        ship: send the scene to the workers and the frames back through Dask (workers without a shared disk).
        progress: show a progress bar on stderr.
        on_frame: called on the client with each frame's report as it arrives.
        notice: called with one line when a worker leaves the cluster during the job (its unfinished frames
            are rendered elsewhere); a Blender process that dies and starts again is not news.

    Returns:
        the :class:`FarmResult`; frames that failed twice are in ``failed`` and leave out the MP4.

    Raises:
        RenderError: a bad scene path, output or frame range, a scene without a camera, a missing engine or
            device; all checked before any frame is rendered.
    """
    from apollo_blender_core.render_farm import worker as tasks
    from apollo_blender_core.render_farm.local import FarmCluster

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
    job = farm_job(client, scene, digest, settings, job_id)
    job.update(frames_dir=None if ship else str(frames_dir), queue=f"apollo-frames-{job_id}",
               done=f"apollo-done-{job_id}")
    cluster = getattr(client, "cluster", None)
    embedded = cluster if isinstance(cluster, FarmCluster) else None
    scene_bytes = ship_scene(client, scene, job_id) if ship else None
    describe = client.submit(tasks.describe_scene, job, scene_bytes, key=f"describe-{job_id}")
    described = describe.result()
    start_s = described.pop("start_s", None)
    info = SceneInfo(**described)
    if embedded is not None:
        embedded.worker_ready(start_s)
    if info.camera is None:
        raise RenderError(f"scene {info.name!r} in {scene} has no camera; add one and make it the scene camera")
    numbers = resolve_frame_range(frames, info.frame_start, info.frame_end)
    names = {number: frame_name(digest, settings, number) for number in numbers}
    result = FarmResult(info, frames_dir, [], video=video)
    result.reused = [n for n in numbers if (frames_dir / names[n]).is_file()]
    todo = [n for n in numbers if n not in set(result.reused)]
    if todo:
        workers = embedded.maximum if embedded is not None else worker_count(client)
        size = chunk or default_chunk_size(len(todo), workers)
        chunks = [[(n, names[n]) for n in part] for part in chunk_frames(todo, size)]
        run = _Run(client, job, scene_bytes, chunks, result, embedded, notice)
        run.wait(FrameProgress(len(numbers), done=len(result.reused), enabled=progress), on_frame)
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


def farm_job(client: DaskClient, scene: Path, digest: str, settings: RenderSettings, job_id: str) -> dict[str, Any]:
    """The job dict the tasks of ``render_farm.worker`` take (the scene, its digest, how to render), once the
    cluster's workers have their render processes (the plugin is registered; a cluster keeps the one it has)."""
    from apollo_blender_core.render_farm import worker as tasks
    from apollo_blender_core.render_farm.local import FarmCluster

    job: dict[str, Any] = {"scene": str(scene), "digest": digest, "engine": settings.engine,
                           "samples": settings.samples, "resolution": list(settings.resolution),
                           "device": settings.device, "quality": settings.quality, "threads": settings.threads,
                           "frames_dir": None, "share_cores": None, "job": job_id}
    if isinstance(getattr(client, "cluster", None), FarmCluster) and settings.threads is None:
        job["share_cores"] = os.cpu_count() or 1  # each task: this machine's cores over the workers running
    client.register_plugin(tasks.BlenderWorker(settings.threads))
    return job


def ship_scene(client: DaskClient, scene: Path, job_id: str) -> Any:
    """The scene's bytes as the result of a small task (for workers without a shared disk): Dask recomputes it
    when the worker holding it dies, unlike scattered data."""
    from apollo_blender_core.render_farm import worker as tasks

    return client.submit(tasks.held_bytes, scene.read_bytes(), key=f"scene-{job_id}")


class _Run:
    """The chunks of one job on the cluster: submitted at once, their frames taken in as they come."""

    def __init__(self, client: DaskClient, job: dict[str, Any], scene_bytes: Any, chunks: list[list[tuple[int, str]]],
                 result: FarmResult, embedded: Any, notice: Callable[[str], None] | None) -> None:
        from distributed import Queue, Variable

        from apollo_blender_core.render_farm.worker import render_chunk

        self.client, self.result, self.embedded, self.notice = client, result, embedded, notice
        self.queue, self.done = Queue(job["queue"], client=client), Variable(job["done"], client=client)
        self.done.set([])
        self.chunk_of = {frame: i for i, chunk in enumerate(chunks) for frame, _ in chunk}
        self.frames_left = len(self.chunk_of)
        self.started_chunks: set[int] = set()
        self.finished: set[int] = set()
        self.lost: list[str] = []  # workers that left the cluster during the job (scheduler events)
        self.futures = [client.submit(render_chunk, job, scene_bytes, chunk, key=f"render-{job['queue']}-{i}")
                        for i, chunk in enumerate(chunks)]
        self.keys = {future.key for future in self.futures}

    def wait(self, bar: FrameProgress, on_frame: Callable[[FrameReport], None] | None) -> None:
        """Take in the frame messages until every task has finished."""
        self.client.subscribe_topic("all", self._event)
        try:
            while True:
                all_done = all(future.done() for future in self.futures)  # before the drain: their messages are queued
                for future in self.futures:
                    _raise_task_error(future)
                self._report_lost()
                messages = self.queue.get(batch=True)
                for message in messages:
                    report = _take_message(message, self.result, self.finished)
                    if report is not None:
                        self.started_chunks.add(self.chunk_of[report.frame])
                        bar.frame_done(report.worker)
                        if on_frame is not None:
                            on_frame(report)
                if messages:
                    self.done.set(sorted(self.finished))
                    self._grow()
                if all_done and not messages:
                    break
                if not messages:
                    time.sleep(POLL_S)
        finally:
            bar.close()
            self._report_lost()
            self.client.unsubscribe_topic("all")
            self.client.cancel(self.futures)
            self.done.delete()
            self.queue.close()

    def _grow(self) -> None:
        """Ask the embedded cluster for the workers that would finish the job sooner."""
        if self.embedded is None or self.embedded.planned >= self.embedded.maximum:
            return
        seconds = [report.seconds for report in self.result.rendered.values() if report.seconds]
        if not seconds:
            return
        frames_left = self.frames_left - len(self.finished)
        waiting = len(self.futures) - len(self.started_chunks) - self.embedded.planned
        self.embedded.grow(frames_left, sum(seconds) / len(seconds), waiting)

    def _event(self, event: tuple[float, dict[str, Any]]) -> None:
        """A scheduler event (on the client's event loop): note workers removed without being asked to leave."""
        message = event[1]
        if isinstance(message, dict) and message.get("action") == "remove-worker" and not message.get("expected"):
            self.lost.append(str(message.get("worker")))

    def _report_lost(self) -> None:
        while self.lost:
            address = self.lost.pop(0)
            self.result.lost_workers.append(address)
            if self.notice is not None:
                self.notice(f"render worker {address} left the cluster (its process ended or its machine went "
                            f"away); its unfinished frames are rendered on the other workers")


def _take_message(message: dict[str, Any], result: FarmResult, finished: set[int]) -> FrameReport | None:
    """Record one frame message (writing shipped PNG bytes); None for a frame already recorded."""
    frame = int(message["frame"])
    if frame in finished:
        return None  # a rerun chunk reporting a frame that its dead worker had sent already
    finished.add(frame)
    report = FrameReport(frame, message["worker"], message.get("pid"), message.get("device"), message.get("seconds"),
                         message.get("error"))
    if report.error is not None:
        result.failed[frame] = report.error
        return report
    png = message.get("png")
    if png is not None:
        write_atomically(result.frames_dir / message["name"], png)
    result.rendered[frame] = report
    return report


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` in one step (a partial file moved into place: no reader sees half of it)."""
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
