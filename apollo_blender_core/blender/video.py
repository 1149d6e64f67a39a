"""An H.264 MP4 from a PNG sequence, with the FFmpeg that the imageio-ffmpeg wheel ships (no bpy needed).

Shared by the in-process renderer (:mod:`.render`) and the render farm, which sits above this layer.

The PNG files are piped to FFmpeg as they are (no decoding in Python), in the order given, so the frames' file
names need not follow a numeric pattern.
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path

from apollo_blender_core.errors import RenderError

FPS_DENOMINATOR_LIMIT = 1001  # 29.97 -> 30000/1001


def ffmpeg_executable() -> str:
    """The path of imageio-ffmpeg's FFmpeg; raises :class:`RenderError` when the package is missing."""
    try:
        import imageio_ffmpeg
    except ImportError:
        raise RenderError("an MP4 needs imageio-ffmpeg: pip install 'apollo_blender[render]', or render to a "
                          "folder of PNG frames") from None
    return str(imageio_ffmpeg.get_ffmpeg_exe())


def assemble_mp4(frames: Sequence[Path], out: Path, fps: float) -> Path:
    """Encode ``frames`` (PNG files, in playback order) to ``out`` at ``fps``; returns ``out``.

    Odd sizes are padded by one pixel (H.264 with 4:2:0 chroma needs even ones).

    Raises:
        RenderError: no frames, a bad fps, or FFmpeg failing (its message is included).
    """
    if not frames:
        raise RenderError(f"no frames to put in {out}")
    if fps <= 0:
        raise RenderError(f"the frame rate must be positive, got {fps}")
    rate = Fraction(fps).limit_denominator(FPS_DENOMINATOR_LIMIT)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(f".{out.stem}.part.mp4")
    command = [ffmpeg_executable(), "-y", "-loglevel", "error", "-f", "image2pipe", "-framerate", str(rate),
               "-c:v", "png", "-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264",
               "-pix_fmt", "yuv420p", "-movflags", "+faststart", str(part)]
    with subprocess.Popen(command, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as process:
        assert process.stdin is not None and process.stderr is not None
        try:
            for frame in frames:
                process.stdin.write(frame.read_bytes())
        except BrokenPipeError:
            pass  # FFmpeg stopped early; its message is read below
        finally:
            process.stdin.close()
        message = process.stderr.read().decode(errors="replace").strip()
    if process.returncode != 0:
        part.unlink(missing_ok=True)
        raise RenderError(f"FFmpeg could not encode {out}: {message or f'exit status {process.returncode}'}")
    os.replace(part, out)
    return out
