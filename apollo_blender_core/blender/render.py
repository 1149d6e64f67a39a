"""Rendering: stills and animations (PNG sequence or MP4) with Workbench (fast preview, default), EEVEE or Cycles.

EEVEE and Workbench need an OpenGL context (EGL when headless). Where none exists Blender aborts the whole process
(SIGABRT, which Python cannot catch), so before the first render with those engines a tiny render runs in a
subprocess; if it dies, :class:`RenderError` says so and suggests Cycles, which renders on the CPU without GL.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import bpy

from apollo_blender_core.blender import compat
from apollo_blender_core.errors import RenderError

ENGINES = ("WORKBENCH", "EEVEE", "CYCLES")
NEEDS_GL = ("WORKBENCH", "EEVEE")
PROBE_TIMEOUT_S = 120.0
WORKBENCH_EXPOSURE = 0.7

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
) -> Any:
    """Select and set up an engine on ``scene`` (default: the current scene); returns the scene.

    Args:
        engine: ``"WORKBENCH"`` (fast, flat studio look), ``"EEVEE"`` or ``"CYCLES"`` (path traced; shadow
            catcher ground planes).
        resolution: ``(width, height)`` pixels.
        samples: anti-aliasing / path-tracing samples (defaults: Workbench 8, EEVEE 32, Cycles 64; Workbench
            below 5 uses FXAA, one pass).
        transparent: transparent background (film) instead of the world colour.
        denoise: Cycles denoising (OpenImageDenoise) when the build has it.
    """
    scene = scene or bpy.context.scene
    width, height = (int(v) for v in resolution)
    if width < 1 or height < 1:
        raise RenderError(f"resolution must be two positive integers (width, height), got {tuple(resolution)!r}")
    if samples is not None and samples < 1:
        raise RenderError(f"samples must be >= 1, got {samples}")
    short = compat.engine_name(compat.engine_id(engine))
    probe_engine(short)
    compat.set_engine(scene, short)
    render = scene.render
    render.resolution_x, render.resolution_y = width, height
    render.resolution_percentage = 100
    render.film_transparent = transparent
    if short == "WORKBENCH":
        _configure_workbench(scene, samples or 8)
    elif short == "EEVEE":
        scene.eevee.taa_render_samples = samples or 32
    else:
        cycles = scene.cycles
        cycles.device = "CPU"
        cycles.samples = samples or 64
        cycles.use_denoising = bool(denoise) and _has_oidn()
        if cycles.use_denoising:
            cycles.denoiser = "OPENIMAGEDENOISE"
        cycles.use_adaptive_sampling = True
    scene.view_settings.view_transform = "Standard" if short == "WORKBENCH" else _filmic_or_agx(scene)
    # Workbench's studio light leaves light colours (a white ground seen at a grazing angle) mid-grey
    scene.view_settings.exposure = WORKBENCH_EXPOSURE if short == "WORKBENCH" else 0.0
    return scene


def _filmic_or_agx(scene: Any) -> str:
    items = scene.view_settings.bl_rna.properties["view_transform"].enum_items.keys()
    return "AgX" if "AgX" in items else "Filmic" if "Filmic" in items else "Standard"


def _has_oidn() -> bool:
    """Whether this Cycles build has OpenImageDenoise (the CPU denoiser)."""
    try:
        import _cycles  # Cycles' own module, importable once bpy is
    except ImportError:
        return False
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def _configure_workbench(scene: Any, samples: int) -> None:
    """A clean publication look: studio light, per-object colour (alpha included), soft shadows and cavity."""
    shading = scene.display.shading
    shading.light = "STUDIO"
    shading.color_type = "OBJECT"
    shading.show_shadows = True
    shading.shadow_intensity = 0.35
    shading.show_cavity = True
    shading.cavity_type = "WORLD"
    shading.cavity_ridge_factor = 0.6
    shading.cavity_valley_factor = 0.8
    shading.show_object_outline = False
    shading.show_specular_highlight = False
    if hasattr(scene.display, "shadow_focus"):
        scene.display.shadow_focus = 0.4
    scene.display.light_direction = (0.35, -0.45, 0.82)
    # Workbench re-renders the scene once per AA sample; on software GL that is the whole cost (8 is ~5x FXAA)
    levels = [item for item in ("32", "16", "11", "8", "5") if int(item) <= samples]
    scene.display.render_aa = levels[0] if levels else "FXAA"


def _prepare_path(path: str | Path, suffix: str) -> Path:
    out = Path(path).expanduser().resolve()
    if out.suffix.lower() != suffix:
        out = out.with_suffix(suffix) if out.suffix else out.with_name(out.name + suffix)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(
            f"cannot create the output folder {out.parent}: {exc.strerror}; choose a writable path"
        ) from None
    return out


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
    scene: Any | None = None,
) -> Path:
    """Render one frame to a PNG at ``path`` (``.png`` appended when missing); returns the file written.

    Args:
        frame: frame to render (default: the scene's current frame).
        engine, resolution, samples, transparent: see :func:`configure_render`.
    """
    scene = configure_render(scene, engine=engine, resolution=resolution, samples=samples, transparent=transparent)
    _require_camera(scene)
    out = _prepare_path(path, ".png")
    compat.set_image_output(scene, "PNG", color_mode="RGBA" if transparent else "RGB")
    if frame is not None:
        scene.frame_set(int(frame))
    previous = scene.render.filepath
    scene.render.filepath = str(out)
    try:
        _render(scene, animation=False)
    finally:
        scene.render.filepath = previous
    if not out.exists():
        raise RenderError(f"the render finished but wrote no file at {out}; check the path is writable")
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
    scene: Any | None = None,
) -> list[Path]:
    """Render frames ``frame_start..frame_end`` (default: the scene's range) as an MP4 or a PNG sequence.

    Args:
        path: ``out.mp4`` for a video, or a folder / file prefix for PNGs (``frames/`` -> ``frames/0001.png``,
            ``frames/shot_`` -> ``frames/shot_0001.png``).
        video: force MP4 (True) or PNG (False); default: MP4 when ``path`` ends in ``.mp4``.
        fps: frames per second (default: the scene's).

    Returns:
        the files written: ``[video]`` or one PNG per frame.
    """
    scene = scene or bpy.context.scene
    as_video = str(path).lower().endswith(".mp4") if video is None else video
    if as_video and transparent:
        raise RenderError("an MP4 cannot hold transparency; render a PNG sequence (video=False) for transparent=True")
    scene = configure_render(scene, engine=engine, resolution=resolution, samples=samples, transparent=transparent)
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
    saved = (scene.frame_start, scene.frame_end, scene.render.filepath, scene.render.use_file_extension)
    scene.frame_start, scene.frame_end = start, end
    if as_video:
        if scene.render.resolution_x % 2 or scene.render.resolution_y % 2:
            raise RenderError(f"H.264 needs an even width and height, got {tuple(resolution)!r}")
        out = _prepare_path(path, ".mp4")
        compat.set_video_output(scene)
        scene.render.filepath = str(out)
        scene.render.use_file_extension = False
    else:
        scene.render.filepath = _sequence_prefix(path)
        compat.set_image_output(scene, "PNG", color_mode="RGBA" if transparent else "RGB")
        scene.render.use_file_extension = True
    try:
        _render(scene, animation=True)
        if as_video:
            written = [out]
        else:
            written = [Path(scene.render.frame_path(frame=f)) for f in range(start, end + 1)]
    finally:
        scene.frame_start, scene.frame_end, scene.render.filepath, scene.render.use_file_extension = saved
    missing = [p for p in written if not p.exists()]
    if missing:
        raise RenderError(f"the render finished but {len(missing)} file(s) are missing, first {missing[0]}")
    return written


def _sequence_prefix(path: str | Path) -> str:
    """Blender's output prefix for a PNG sequence: a folder (``frames/``) or a file prefix (``frames/shot_``)."""
    raw = str(path)
    target = Path(raw).expanduser().resolve()
    is_folder = raw.endswith(("/", os.sep)) or target.is_dir()
    folder = target if is_folder else target.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RenderError(f"cannot create the output folder {folder}: {exc.strerror}; choose a writable path") from None
    return str(target) + os.sep if is_folder else str(target)


def _render(scene: Any, *, animation: bool) -> None:
    try:
        with bpy.context.temp_override(scene=scene):
            if animation:
                bpy.ops.render.render(animation=True, scene=scene.name)
            else:
                bpy.ops.render.render(write_still=True, scene=scene.name)
    except RuntimeError as exc:
        raise RenderError(f"Blender could not render scene {scene.name!r}: {exc}") from None
