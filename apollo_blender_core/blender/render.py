"""Rendering: stills and animations (PNG sequence or MP4) with Workbench (fast preview, default), EEVEE or Cycles.

EEVEE and Workbench need an OpenGL context (EGL when headless). Where none exists Blender aborts the whole process
(SIGABRT, which Python cannot catch), so before the first render with those engines a tiny render runs in a
subprocess; if it dies, :class:`RenderError` says so and suggests Cycles, which renders on the CPU without GL.

Frames are rendered one at a time from Python, so Ctrl-C stops between two frames, each frame can report its time
(``progress=True``: ``frame 12/300 (0.8 s)``) and the first frame's time gives an estimate of the whole render.
An MP4 is encoded from those frames with imageio-ffmpeg's FFmpeg where it is installed, else by Blender itself in
one uninterruptible pass.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import bpy

from apollo_blender_core.blender import compat
from apollo_blender_core.errors import RenderError

ENGINES = ("WORKBENCH", "EEVEE", "CYCLES")
NEEDS_GL = ("WORKBENCH", "EEVEE")
PROBE_TIMEOUT_S = 120.0
DEFAULT_SAMPLES = {"WORKBENCH": 8, "EEVEE": 32, "CYCLES": 64}
#: Printed by Blender each time it asks EGL for an OpenGL version the driver lacks (4.6 on Mesa's llvmpipe) before
#: it settles on one that works: once per GL context, so three times on the first render of a process.
EGL_VERSION_RETRY = re.compile(r"^EGL Error \(0x3009\): EGL_BAD_MATCH")
#: Blender's own per-frame log line, which the progress lines replace.
SAVED_LINE = re.compile(r"(^|\|)\s*Saved: '")  # 5.0: "Fra:1 ... | Saved: '...'"; 4.5: "Saved: '...'" on its own line

_probed: dict[str, str | None] = {}  # engine -> None (works) or the reason it does not

_PROBE_SCRIPT = """
import sys, tempfile, os
import bpy
scene = bpy.context.scene
scene.render.engine = sys.argv[-1]
scene.render.resolution_x = 8
scene.render.resolution_y = 8
scene.render.resolution_percentage = 100
if sys.argv[-1] == 'CYCLES':
    scene.cycles.samples = 1
elif sys.argv[-1].startswith('BLENDER_EEVEE'):
    scene.eevee.taa_render_samples = 1  # the factory's 64 samples take minutes on software OpenGL
out = os.path.join(tempfile.mkdtemp(prefix='apollo_probe_'), 'probe.png')
scene.render.filepath = out
bpy.ops.render.render(write_still=True)
print('APOLLO_PROBE_OK' if os.path.exists(out) else 'APOLLO_PROBE_NO_FILE')
"""


def _probe_command(ident: str) -> list[str]:
    exe = Path(sys.executable)
    if exe.name.lower().startswith("blender"):  # inside a Blender application: run Blender in the background
        return [str(exe), "--background", "--factory-startup", "--python-expr", _PROBE_SCRIPT, "--", ident]
    return [str(exe), "-c", _PROBE_SCRIPT, ident]


def probe_engine(engine: str, *, refresh: bool = False) -> None:
    """Check in a subprocess that ``engine`` can render here; raises :class:`RenderError` when it cannot.

    Only EEVEE and Workbench are probed (they need GL); the answer is cached for the process. Set the environment
    variable ``APOLLO_BLENDER_SKIP_PROBE=1`` to skip the probe where GL is known to work.
    """
    short = compat.engine_name(compat.engine_id(engine))
    if short not in NEEDS_GL or os.environ.get("APOLLO_BLENDER_SKIP_PROBE") == "1":
        return
    if refresh or short not in _probed:
        _probed[short] = _run_probe(compat.engine_id(short))
    reason = _probed[short]
    if reason is not None:
        raise RenderError(
            f"the {short} render engine cannot run here: {reason}. {short} needs OpenGL (on a headless machine an "
            f"EGL provider such as Mesa's libegl1 + libgl1-mesa-dri); install one, or render with engine='CYCLES', "
            f"which needs no GL"
        )


def _run_probe(ident: str) -> str | None:
    env = dict(os.environ)
    try:
        result = subprocess.run(_probe_command(ident), capture_output=True, text=True, timeout=PROBE_TIMEOUT_S,
                                env=env, check=False)
    except subprocess.TimeoutExpired:
        return f"a test render did not finish within {PROBE_TIMEOUT_S:.0f} s"
    except OSError as exc:
        return f"the test render could not start ({exc})"
    if result.returncode == 0 and "APOLLO_PROBE_OK" in result.stdout:
        return None
    tail = (result.stderr or result.stdout).strip().splitlines()[-3:]
    how = f"exit status {result.returncode}" if result.returncode >= 0 else f"killed by signal {-result.returncode}"
    return f"a test render failed ({how}: {' | '.join(tail) or 'no output'})"


def available_engines() -> list[str]:
    """The engines that render in this environment (probing EEVEE and Workbench: EEVEE's first render on
    software GL compiles its shaders, which can take a minute)."""
    usable = []
    for engine in ENGINES:
        try:
            probe_engine(engine)
        except RenderError:
            continue
        usable.append(engine)
    return usable


def configure_render(
    scene: Any | None = None,
    *,
    engine: str = "WORKBENCH",
    resolution: Sequence[int] = (1280, 800),
    samples: int | None = None,
    transparent: bool = False,
    denoise: bool = True,
    quality: str = "preview",
    probe: bool = True,
) -> Any:
    """Select and set up an engine on ``scene`` (default: the current scene); returns the scene.

    Args:
        engine: ``"WORKBENCH"`` (fast, flat studio look), ``"EEVEE"`` or ``"CYCLES"`` (path traced; shadow
            catcher ground planes).
        resolution: ``(width, height)`` pixels.
        samples: anti-aliasing / path-tracing samples (defaults: :data:`DEFAULT_SAMPLES`; Workbench below 5 uses
            FXAA, one pass).
        transparent: transparent background (film) instead of the world colour.
        denoise: Cycles denoising (OpenImageDenoise) when the build has it.
        quality: the look (``draft``, ``preview``, ``final``) given to :func:`blender.scene.apply_look`; explicit
            ``samples`` win over the anti-aliasing it picks.
        probe: first check that this machine can render with the engine (:func:`probe_engine`); False only sets
            the scene up (a ``.blend`` saved to render later, or elsewhere).
    """
    from apollo_blender_core.blender.scene import apply_look

    scene = scene or bpy.context.scene
    width, height = (int(v) for v in resolution)
    if width < 1 or height < 1:
        raise RenderError(f"resolution must be two positive integers (width, height), got {tuple(resolution)!r}")
    if samples is not None and samples < 1:
        raise RenderError(f"samples must be >= 1, got {samples}")
    short = compat.engine_name(compat.engine_id(engine))
    if probe:
        probe_engine(short)
    compat.set_engine(scene, short)
    render = scene.render
    render.resolution_x, render.resolution_y = width, height
    render.resolution_percentage = 100
    render.film_transparent = transparent
    apply_look(scene, quality)
    if short == "WORKBENCH":
        if samples is not None:  # each Workbench sample is a whole extra pass: on software GL that is the cost
            levels = [item for item in ("32", "16", "11", "8", "5") if int(item) <= samples]
            scene.display.render_aa = levels[0] if levels else "FXAA"
    elif short == "EEVEE":
        scene.eevee.taa_render_samples = samples or DEFAULT_SAMPLES["EEVEE"]
    else:
        cycles = scene.cycles
        cycles.device = "CPU"
        cycles.samples = samples or DEFAULT_SAMPLES["CYCLES"]
        cycles.use_denoising = bool(denoise) and _has_oidn()
        if cycles.use_denoising:
            cycles.denoiser = "OPENIMAGEDENOISE"
        cycles.use_adaptive_sampling = True
    if short in NEEDS_GL:
        open_gl_quietly()
    return scene


def _has_oidn() -> bool:
    """Whether this Cycles build has OpenImageDenoise (the CPU denoiser)."""
    try:
        import _cycles  # Cycles' own module, importable once bpy is
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def render_samples(scene: Any) -> int:
    """The samples ``scene``'s engine renders with (Workbench FXAA: 1)."""
    short = compat.engine_name(scene.render.engine)
    if short == "WORKBENCH":
        return 1 if scene.display.render_aa in ("FXAA", "OFF") else int(scene.display.render_aa)
    return int(scene.eevee.taa_render_samples if short == "EEVEE" else scene.cycles.samples)


_gl_open = False


def open_gl_quietly() -> None:
    """Create this process's OpenGL context with an 8x8 Workbench render of a scratch scene, keeping Blender's
    :data:`EGL_VERSION_RETRY` lines off stderr (everything else it prints is passed on). Done once per process."""
    global _gl_open
    if _gl_open:
        return
    scratch = bpy.data.scenes.new("apollo_gl_init")
    camera = bpy.data.objects.new("apollo_gl_init", bpy.data.cameras.new("apollo_gl_init"))
    try:
        scratch.collection.objects.link(camera)
        scratch.camera = camera
        compat.set_engine(scratch, "WORKBENCH")
        scratch.render.resolution_x = scratch.render.resolution_y = 8
        with filtered_output(2, EGL_VERSION_RETRY), filtered_output(1, SAVED_LINE):
            _render(scratch, animation=False, write=False)
        _gl_open = True
    finally:
        camera_data = camera.data
        bpy.data.objects.remove(camera, do_unlink=True)
        bpy.data.cameras.remove(camera_data)
        bpy.data.scenes.remove(scratch)


@contextlib.contextmanager
def filtered_output(fd: int, unwanted: re.Pattern[str]) -> Iterator[None]:
    """Hold what is written to file descriptor ``fd`` (1 or 2: Blender's C code writes there directly, past
    ``sys.stdout``) in a temporary file during the block, then pass on every line ``unwanted`` does not match."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), fd)
        try:
            yield
        finally:
            for stream in (sys.stdout, sys.stderr):
                stream.flush()
            ctypes.CDLL(None).fflush(None)  # C stdio buffers, so nothing held leaks out after the restore
            os.dup2(saved, fd)
            os.close(saved)
            held.seek(0)
            lines = held.read().decode(errors="replace").splitlines(keepends=True)
            kept = "".join(line for line in lines if not unwanted.search(line))
            if kept:
                os.write(fd, kept.encode())


def _prepare_path(path: str | Path, suffix: str) -> Path:
    out = Path(path).expanduser().resolve()
    if out.suffix.lower() != suffix:
        out = out.with_suffix(suffix) if out.suffix else out.with_name(out.name + suffix)
    _make_folder(out.parent)
    return out


def _make_folder(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the output folder {folder}: {exc.strerror}; choose a writable path") from None


def _require_camera(scene: Any) -> None:
    if scene.camera is None:
        raise RenderError(
            f"scene {scene.name!r} has no camera; add one with apollo_blender_core.blender.scene.frame_camera(objects)"
        )


def render_still(
    path: str | Path,
    *,
    frame: int | None = None,
    engine: str = "WORKBENCH",
    resolution: Sequence[int] = (1280, 800),
    samples: int | None = None,
    transparent: bool = False,
    quality: str = "preview",
    progress: bool = False,
    scene: Any | None = None,
) -> Path:
    """Render one frame to a PNG at ``path`` (``.png`` appended when missing); returns the file written.

    Args:
        frame: frame to render (default: the scene's current frame).
        engine, resolution, samples, transparent, quality: see :func:`configure_render`.
        progress: print ``frame 1/1 (T s)`` on stderr when done.
    """
    scene = scene or bpy.context.scene
    frame = scene.frame_current if frame is None else int(frame)
    scene.frame_set(frame)  # the look reads what this frame shows (keyed visibility and colours)
    scene = configure_render(scene, engine=engine, resolution=resolution, samples=samples, transparent=transparent,
                             quality=quality)
    _require_camera(scene)
    out = _prepare_path(path, ".png")
    compat.set_image_output(scene, "PNG", color_mode="RGBA" if transparent else "RGB")
    _render_frames(scene, [frame], [out], progress)
    return out


def render_animation(
    path: str | Path,
    *,
    frame_start: int | None = None,
    frame_end: int | None = None,
    fps: int | None = None,
    video: bool | None = None,
    engine: str = "WORKBENCH",
    resolution: Sequence[int] = (1280, 800),
    samples: int | None = None,
    transparent: bool = False,
    quality: str = "preview",
    progress: bool = False,
    scene: Any | None = None,
) -> list[Path]:
    """Render frames ``frame_start..frame_end`` (default: the scene's range) as an MP4 or a PNG sequence.

    Args:
        path: ``out.mp4`` for a video, or a folder / file prefix for PNGs (``frames/`` -> ``frames/0001.png``,
            ``frames/shot_`` -> ``frames/shot_0001.png``).
        video: force MP4 (True) or PNG (False); default: MP4 when ``path`` ends in ``.mp4``.
        fps: frames per second (default: the scene's).
        progress: print, on stderr, one line per frame (``frame 12/300 (0.8 s)``) and after the first frame an
            estimate of the whole render.

    Returns:
        the files written: ``[video]`` or one PNG per frame.
    """
    scene = scene or bpy.context.scene
    as_video = str(path).lower().endswith(".mp4") if video is None else video
    if as_video and transparent:
        raise RenderError("an MP4 cannot hold transparency; render a PNG sequence (video=False) for transparent=True")
    scene = configure_render(scene, engine=engine, resolution=resolution, samples=samples, transparent=transparent,
                             quality=quality)
    _require_camera(scene)
    start = scene.frame_start if frame_start is None else int(frame_start)
    end = scene.frame_end if frame_end is None else int(frame_end)
    if end < start:
        raise RenderError(f"frame_end ({end}) is before frame_start ({start}); give an increasing range")
    if fps is not None:
        if fps < 1:
            raise RenderError(f"fps must be >= 1, got {fps}")
        scene.render.fps = int(fps)
        scene.render.fps_base = 1.0
    frames = list(range(start, end + 1))
    if not as_video:
        compat.set_image_output(scene, "PNG", color_mode="RGBA" if transparent else "RGB")
        return _render_frames(scene, frames, _sequence_paths(scene, path, frames), progress)
    if scene.render.resolution_x % 2 or scene.render.resolution_y % 2:
        raise RenderError(f"H.264 needs an even width and height, got {tuple(resolution)!r}")
    out = _prepare_path(path, ".mp4")
    if not _has_imageio_ffmpeg():
        _render_video_in_blender(scene, out, start, end, progress)
    else:
        from apollo_blender_core.blender.video import assemble_mp4

        folder = Path(tempfile.mkdtemp(prefix=f".{out.stem}_frames_", dir=out.parent))
        try:
            compat.set_image_output(scene, "PNG", color_mode="RGB")
            pngs = _render_frames(scene, frames, [folder / f"{f:06d}.png" for f in frames], progress)
            assemble_mp4(pngs, out, scene.render.fps / scene.render.fps_base)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    if not out.is_file():
        raise RenderError(f"the render finished but wrote no file at {out}; check the path is writable")
    return [out]


def _has_imageio_ffmpeg() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def _sequence_paths(scene: Any, path: str | Path, frames: Sequence[int]) -> list[Path]:
    """The PNG paths of ``frames`` in a sequence at a folder (``frames/``) or a file prefix (``frames/shot_``)."""
    raw = str(path)
    target = Path(raw).expanduser().resolve()
    is_folder = raw.endswith(("/", os.sep)) or target.is_dir()
    _make_folder(target if is_folder else target.parent)
    saved = scene.render.filepath, scene.render.use_file_extension
    scene.render.filepath = str(target) + os.sep if is_folder else str(target)
    scene.render.use_file_extension = True
    try:
        return [Path(scene.render.frame_path(frame=f)) for f in frames]
    finally:
        scene.render.filepath, scene.render.use_file_extension = saved


def _render_frames(scene: Any, frames: Sequence[int], paths: Sequence[Path], progress: bool) -> list[Path]:
    """Render each of ``frames`` to its PNG of ``paths``, one Blender call each (so Ctrl-C stops in between)."""
    saved = scene.render.filepath, scene.render.use_file_extension
    scene.render.use_file_extension = True
    total = len(frames)
    try:
        for index, (frame, out) in enumerate(zip(frames, paths, strict=True), 1):
            scene.frame_set(frame)
            scene.render.filepath = str(out)
            started = time.perf_counter()
            with filtered_output(1, SAVED_LINE):
                _render(scene, animation=False)
            seconds = time.perf_counter() - started
            if not out.is_file():
                raise RenderError(f"the render of frame {frame} finished but wrote no file at {out}; check the "
                                  "path is writable")
            if progress:
                _report(f"frame {index}/{total} ({seconds:.1f} s)")
                if index == 1 and total > 1:
                    _report(estimate_line(scene, seconds, total))
    finally:
        scene.render.filepath, scene.render.use_file_extension = saved
    return list(paths)


def estimate_line(scene: Any, first_frame_s: float, frames: int, *, stoppable: bool = True) -> str:
    """``estimate: ~N min for K frames at WxH (ENGINE, S samples); Ctrl-C to stop`` from the first frame's time."""
    total = first_frame_s * frames
    shown = f"~{total / 60:.0f} min" if total >= 90 else f"~{max(total, 1):.0f} s"
    engine = compat.engine_name(scene.render.engine)
    line = (f"estimate: {shown} for {frames} frames at {scene.render.resolution_x}x{scene.render.resolution_y} "
            f"({engine}, {render_samples(scene)} samples)")
    return line + ("; Ctrl-C to stop" if stoppable else "")


def _report(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _render_video_in_blender(scene: Any, out: Path, start: int, end: int, progress: bool) -> None:
    """Blender's own FFmpeg writer: one call for every frame (no per-frame progress; Ctrl-C waits for the end)."""
    if progress:
        _report(f"rendering {end - start + 1} frames at {scene.render.resolution_x}x{scene.render.resolution_y} "
                f"into {out.name} in one pass (install imageio-ffmpeg for per-frame progress)")
    saved = (scene.frame_start, scene.frame_end, scene.render.filepath, scene.render.use_file_extension)
    scene.frame_start, scene.frame_end = start, end
    compat.set_video_output(scene)
    scene.render.filepath = str(out)
    scene.render.use_file_extension = False
    try:
        _render(scene, animation=True)
    finally:
        scene.frame_start, scene.frame_end, scene.render.filepath, scene.render.use_file_extension = saved


def _render(scene: Any, *, animation: bool, write: bool = True) -> None:
    """One Blender render call: every frame of the scene's range (``animation``) or its current frame, written to
    ``scene.render.filepath`` unless ``write`` is False."""
    try:
        with bpy.context.temp_override(scene=scene):
            if animation:
                bpy.ops.render.render(animation=True, scene=scene.name)
            else:
                bpy.ops.render.render(write_still=write, scene=scene.name)
    except RuntimeError as exc:
        raise RenderError(f"Blender could not render scene {scene.name!r}: {exc}") from None
