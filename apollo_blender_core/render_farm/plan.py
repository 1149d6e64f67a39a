"""What a farm job renders: the settings, the frame range, the chunks and the content-addressed frame names.

A frame's file name holds the scene's content hash, a hash of the settings that change its pixels and the frame
number (``<scene>-<settings>-<frame>.png``), so a rerun finds the frames it already has and two scenes, or two
sets of settings, never share a file.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from apollo_blender_core.errors import RenderError
from apollo_blender_core.planning.quality import ENGINES, QUALITIES
from apollo_blender_core.planning.replay_plan import FrameSpan, absolute_frames

LOOPBACK = "127.0.0.1"  # the only address the embedded cluster serves (its dashboard) on
DEVICES = ("cpu", "cuda", "optix", "hip", "metal", "oneapi", "auto")
SCENE_DIGEST_CHARS = 16
SETTINGS_DIGEST_CHARS = 8
_READ_BYTES = 1 << 20


@dataclass(frozen=True)
class RenderSettings:
    """How each frame is rendered.

    Args:
        engine: one of :data:`ENGINES`.
        samples: render samples (None: the engine's default, see ``blender.render.configure_render``).
        resolution: ``(width, height)`` pixels.
        device: Cycles' device, one of :data:`DEVICES`; ``auto`` takes a GPU where Blender finds one, else the CPU.
        threads: Blender render threads per worker (None: Blender's choice, every core). Not part of the frame
            names: the thread count does not change the pixels.
        quality: the look of a quality preset (``apollo_blender_core.planning.quality``) the frames get.
    """

    engine: str = "workbench"
    samples: int | None = None
    resolution: tuple[int, int] = (1280, 720)
    device: str = "cpu"
    threads: int | None = None
    quality: str = "preview"

    def __post_init__(self) -> None:
        if self.engine not in ENGINES:
            raise RenderError(f"unknown engine {self.engine!r}; use one of {', '.join(ENGINES)}")
        if self.quality not in QUALITIES:
            raise RenderError(f"unknown quality {self.quality!r}; use one of {', '.join(QUALITIES)}")
        if self.device not in DEVICES:
            raise RenderError(f"unknown device {self.device!r}; use one of {', '.join(DEVICES)}")
        if self.samples is not None and self.samples < 1:
            raise RenderError(f"samples must be >= 1, got {self.samples}")
        width, height = self.resolution
        if width < 1 or height < 1:
            raise RenderError(f"the resolution must be positive, got {width}x{height}")
        if self.threads is not None and self.threads < 1:
            raise RenderError(f"threads must be >= 1, got {self.threads}")

    def digest(self) -> str:
        """A short hash of everything that changes a frame's pixels (the device only for Cycles)."""
        key = asdict(self)
        del key["threads"]
        if self.engine != "cycles":
            del key["device"]
        text = json.dumps(key, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:SETTINGS_DIGEST_CHARS]


def resolve_frame_range(wanted: FrameSpan, first: int, last: int) -> list[int]:
    """The frames of ``wanted`` (from :func:`~apollo_blender_core.planning.replay_plan.parse_frame_range`) within the
    scene's ``first..last``."""
    a, b = absolute_frames(wanted, first, last)
    shown = f"{'' if wanted[0] is None else wanted[0]}:{'' if wanted[1] is None else wanted[1]}"
    if b < a:
        raise RenderError(f"the frame range {shown} ends before it starts in the scene's frames {first}..{last}")
    if a < first or b > last:
        raise RenderError(f"the frame range {shown} ({a}..{b}) is outside the scene's frames {first}..{last}")
    return list(range(a, b + 1))


def chunk_frames(frames: Sequence[int], size: int) -> list[list[int]]:
    """``frames`` in consecutive chunks of ``size`` (the last may be shorter): one farm task each."""
    if size < 1:
        raise RenderError(f"the chunk size must be >= 1, got {size}")
    return [list(frames[i:i + size]) for i in range(0, len(frames), size)]


def default_chunk_size(num_frames: int, num_workers: int) -> int:
    """About four chunks per worker (so a lost worker costs little and the load evens out), 1 to 16 frames."""
    return max(1, min(16, num_frames // max(1, 4 * num_workers)))


def scene_digest(path: Path) -> str:
    """A short SHA-256 of the .blend file's bytes: what names its frames."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        while block := stream.read(_READ_BYTES):
            digest.update(block)
    return digest.hexdigest()[:SCENE_DIGEST_CHARS]


def frame_name(scene: str, settings: RenderSettings, frame: int) -> str:
    """The content-addressed file name of one frame: ``<scene digest>-<settings digest>-<frame>.png``."""
    return f"{scene}-{settings.digest()}-{frame:06d}.png"


def output_paths(out: Path) -> tuple[Path, Path | None]:
    """``(frames folder, video or None)`` for an output: a folder, or an ``.mp4`` whose frames go in
    ``<stem>_frames/`` beside it."""
    out = out.expanduser().resolve()
    if out.suffix.lower() == ".mp4":
        return out.with_name(out.stem + "_frames"), out
    if out.suffix and not out.is_dir():
        raise RenderError(f"the output must be a folder for the frames or a .mp4 path, got {out}")
    return out, None


#: A new worker must save this many times its start-up: starting Blender takes CPU from the running workers.
GROWTH_MARGIN = 2.0


def workers_worth_adding(frames_left: int, frame_s: float, start_s: float, running: int, most: int,
                         chunks_waiting: int, idle_cores: float | None = None) -> int:
    """How many workers to start beside ``running`` ones (``most`` in all, no more than the chunks not started
    nor than the cores standing idle, ``idle_cores``; None: not known, no limit).

    A new worker renders only after its start-up (``start_s``), so it pays only when the running workers would
    still be busy then: with work ``W = frames_left * frame_s`` shared by ``n`` workers, ``k`` more finish at
    ``(W + k * start_s) / (n + k)``, sooner than ``W / n`` exactly when ``W / n > start_s``, and then the more the
    sooner. The bar is :data:`GROWTH_MARGIN` start-ups, so a few cheap frames stay on one worker. The formula
    assumes a core for each new worker: on a machine whose cores are all busy (other jobs included), a new worker
    only takes CPU from the running ones, so none is added.
    """
    if running < 1 or running >= most or chunks_waiting < 1 or frame_s <= 0:
        return 0
    if frames_left * frame_s / running <= GROWTH_MARGIN * start_s:
        return 0
    cores = most - running if idle_cores is None else max(0, round(idle_cores))
    return min(most - running, chunks_waiting, cores)
