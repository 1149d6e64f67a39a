"""Render quality presets: ``draft``, ``preview`` (the default) and ``final``, each an engine, a sample count, a
resolution and a look (``blender.scene.apply_look``). Pure data, shared by ``replay``, ``render`` and the farm.

The defaults suit a machine without a GPU, where Workbench and EEVEE run on Mesa's software OpenGL and every
anti-aliasing sample of Workbench costs a whole extra pass: ``draft`` and ``preview`` render one Workbench pass
(smoothed by FXAA), ``final`` path-traces with Cycles on the CPU, which needs no OpenGL at all. Another engine
asked for without ``samples`` takes the quality's count for it (:data:`ENGINE_SAMPLES`): each EEVEE sample is a
whole pass too, so a draft takes 4 of them, without shadows and ray tracing (``apply_look``): a 640x360 draft of a
14k-point cloud takes 11-16 s on two busy cores, where EEVEE's own default of 32 samples took 167 s.
"""

from __future__ import annotations

from dataclasses import dataclass

from apollo_blender_core.errors import OptionError, RenderError

ENGINES = ("workbench", "eevee", "cycles")


@dataclass(frozen=True)
class RenderQuality:
    """What a render uses: ``look`` is the preset name handed to ``apply_look``; ``samples`` None means the
    engine's own default (see ``blender.render.configure_render``)."""

    look: str
    engine: str
    samples: int | None
    resolution: tuple[int, int]

    def describe(self) -> str:
        """``960x540 (workbench, 1 samples)``."""
        samples = "engine default samples" if self.samples is None else f"{self.samples} samples"
        return f"{self.resolution[0]}x{self.resolution[1]} ({self.engine}, {samples})"


QUALITY_PRESETS: dict[str, RenderQuality] = {
    "draft": RenderQuality("draft", "workbench", 1, (640, 360)),
    "preview": RenderQuality("preview", "workbench", 1, (960, 540)),
    "final": RenderQuality("final", "cycles", 64, (1920, 1080)),
}
QUALITIES = tuple(QUALITY_PRESETS)
ENGINE_SAMPLES: dict[str, dict[str, int | None]] = {
    "draft": {"workbench": 1, "eevee": 4, "cycles": 16},
    "preview": {"workbench": 1, "eevee": 16, "cycles": 64},
    "final": {"workbench": None, "eevee": 64, "cycles": 64},
}
"""Samples of each engine at each quality, when ``samples`` is not given (None: the look's own anti-aliasing)."""
DEFAULT_QUALITY = "preview"


def parse_resolution(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> ``(1280, 720)``: the one reading of a render size (``--resolution``).

    Raises:
        OptionError: text that is not WIDTHxHEIGHT of positive whole numbers.
    """
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise OptionError(f"the resolution must be WIDTHxHEIGHT, e.g. 1280x720; got {text!r}") from None
    if width < 1 or height < 1:
        raise OptionError(f"the resolution must be positive, got {text!r}")
    return width, height


def resolve_quality(
    quality: str | None = None,
    *,
    engine: str | None = None,
    samples: int | None = None,
    resolution: tuple[int, int] | None = None,
) -> RenderQuality:
    """The preset ``quality`` (default :data:`DEFAULT_QUALITY`) with each explicit setting put over it.

    An ``engine`` other than the preset's, given without ``samples``, takes that engine's count for the quality
    (:data:`ENGINE_SAMPLES`: one Workbench pass is not one Cycles sample).

    Raises:
        RenderError: an unknown quality, or samples below 1.
    """
    name = DEFAULT_QUALITY if quality is None else quality.lower()
    preset = QUALITY_PRESETS.get(name)
    if preset is None:
        raise RenderError(f"unknown quality {quality!r}; choose one of {', '.join(QUALITIES)}")
    if samples is not None and samples < 1:
        raise RenderError(f"samples must be >= 1, got {samples}")
    chosen_engine = preset.engine if engine is None else engine.lower()
    if chosen_engine not in ENGINES:
        raise RenderError(f"unknown engine {engine!r}; use one of {', '.join(ENGINES)}")
    if samples is None:
        samples = preset.samples if chosen_engine == preset.engine else ENGINE_SAMPLES[name][chosen_engine]
    return RenderQuality(preset.look, chosen_engine, samples, resolution or preset.resolution)
