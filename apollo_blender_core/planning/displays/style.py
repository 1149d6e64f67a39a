"""Style files (pure): per-topic looks of the world displays in a small YAML file (``replay --style FILE.yaml``, the
add-on's *Style file*).

The file maps display topics to their style; every key is optional::

    /scan: {color: "#ff8800", size: 0.02m, decay: all}
    /points: {color_map: viridis, color_range: [0, 2.5]}
    /camera/image_raw: {visible: false}

==============  ==================================================================================================
key             value
==============  ==================================================================================================
``color``       ``"#rrggbb"`` (quoted: an unquoted ``#`` starts a YAML comment) or ``[r, g, b]`` in 0..1: the
                flat colour of a path, polygon, pose or odometry, and of a cloud or scan (drawn flat then, unless
                ``color_by`` says otherwise)
``color_by``    ``auto``, ``rgb``, ``intensity``, ``axis``, ``range`` or ``flat`` (as ``--color-by``)
``color_map``   ``turbo``, ``viridis``, ``gray`` or ``rainbow`` (as ``--color-map``)
``color_range`` ``[min, max]`` or ``"min:max"`` (as ``--color-range``)
``size``        a point's diameter, a line's width or an arrow's length: pixels of the picture (``3px``) or
                metres (``0.02m`` or a bare number)
``decay``       seconds, or ``all`` (as ``--decay``)
``visible``     ``false`` hides the topic (as leaving it out of ``--displays``)
``alpha``       opacity, 0..1
==============  ==================================================================================================

Each key becomes :class:`~apollo_blender_core.planning.displays.model.DisplayOptions` fields in the topic's
``topic_overrides``; a style file's keys win over the command line's options for their topic. An unknown key, a bad
value or a file that is not such a mapping is a :class:`~apollo_blender_core.errors.ReplayError` naming the file,
the topic and the key.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from apollo_blender_core.errors import ReplayError
from apollo_blender_core.model.colors import COLOR_MAPS, parse_color
from apollo_blender_core.planning.displays.model import COLOR_MODES, DisplayOptions, parse_decay
from apollo_blender_core.planning.displays.sizes import size_fields
from apollo_blender_core.planning.picture import parse_size

_BARE_HASH = re.compile(r":\s+#[0-9a-fA-F]{3,6}\b")


def _color(value: Any) -> dict[str, Any]:
    return {"flat_color": parse_color(value)}


def _choice(field: str, choices: tuple[str, ...], what: str) -> Callable[[Any], dict[str, Any]]:
    def parse(value: Any) -> dict[str, Any]:
        if value not in choices:
            raise ValueError(f"{value!r} is not a {what}: use one of {', '.join(choices)}")
        return {field: value}
    return parse


def _color_range(value: Any) -> dict[str, Any]:
    parts = value.split(":") if isinstance(value, str) else value
    try:
        low, high = (float(v) for v in parts)
    except (TypeError, ValueError):
        raise ValueError(f"{value!r}: give [min, max] or 'min:max', e.g. [0, 2.5]") from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"{value!r}: give two finite numbers, min < max")
    return {"color_range": (low, high)}


def _size(value: Any) -> dict[str, Any]:
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ValueError(f"{value!r}: give pixels or metres, e.g. 3px, 0.02m or 0.02")
    try:
        return size_fields(parse_size(value, ""))
    except ReplayError as exc:
        raise ValueError(str(exc)) from None


def _decay(value: Any) -> dict[str, Any]:
    try:
        return {"decay_s": parse_decay(value)}
    except ReplayError as exc:
        raise ValueError(str(exc)) from None


def _visible(value: Any) -> dict[str, Any]:
    if not isinstance(value, bool):
        raise ValueError(f"{value!r}: give true or false")
    return {"visible": value}


def _alpha(value: Any) -> dict[str, Any]:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{value!r}: give an opacity within 0..1")
    return {"alpha": float(value)}


STYLE_KEYS: dict[str, Callable[[Any], dict[str, Any]]] = {
    "color": _color,
    "color_by": _choice("color_mode", COLOR_MODES, "colouring"),
    "color_map": _choice("color_map", COLOR_MAPS, "colour map"),
    "color_range": _color_range,
    "size": _size,
    "decay": _decay,
    "visible": _visible,
    "alpha": _alpha,
}
"""Style key -> its parser (value -> ``DisplayOptions`` fields; ``ValueError`` naming the value)."""


def parse_style(data: Any, source: str = "style") -> dict[str, dict[str, Any]]:
    """The ``topic_overrides`` of a style file's parsed content (``source`` names it in errors).

    Raises:
        ReplayError: not a mapping of topics to mappings, an unknown key or a bad value.
    """
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ReplayError(f"{source}: expected topics mapped to their style, e.g. '/scan: {{color: \"#ff8800\"}}'; "
                          f"got {type(data).__name__}")
    overrides: dict[str, dict[str, Any]] = {}
    for topic, style in data.items():
        if not isinstance(topic, str) or not topic.strip():
            raise ReplayError(f"{source}: {topic!r} is not a topic name")
        name = "/" + topic.strip().lstrip("/")
        if style is None:
            continue
        if not isinstance(style, Mapping):
            raise ReplayError(f"{source}: {name}: expected keys ({', '.join(STYLE_KEYS)}), got {style!r}")
        changes: dict[str, Any] = {}
        for key, value in style.items():
            parser = STYLE_KEYS.get(key)
            if parser is None:
                raise ReplayError(f"{source}: {name}: unknown key {key!r}; known keys: {', '.join(STYLE_KEYS)}")
            try:
                changes.update(parser(value))
            except ValueError as exc:
                hint = " (quote it: an unquoted # starts a YAML comment)" if key == "color" and value is None else ""
                raise ReplayError(f"{source}: {name}: {key}: {exc}{hint}") from None
        if "color" in style and "color_by" not in style:
            changes["color_mode"] = "flat"
        try:  # the topic's values together, as DisplayOptions checks them
            DisplayOptions(**changes)
        except ReplayError as exc:
            raise ReplayError(f"{source}: {name}: {exc}") from None
        overrides[name] = changes
    return overrides


def read_style(path: str | os.PathLike[str]) -> dict[str, dict[str, Any]]:
    """The ``topic_overrides`` of the style file at ``path`` (YAML; see the module docstring).

    Raises:
        ReplayError: the file cannot be read, is not YAML, or holds an unknown key or a bad value.
    """
    import yaml

    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ReplayError(f"style file {file}: cannot be read ({exc})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        hint = " (an unquoted # starts a YAML comment: quote colours, \"#ff8800\")" if _BARE_HASH.search(text) else ""
        raise ReplayError(f"style file {file}: not valid YAML{where}: {problem}{hint}") from None
    return parse_style(data, f"style file {file}")


def with_style(options: DisplayOptions, path: str | os.PathLike[str] | None) -> DisplayOptions:
    """``options`` with the style file at ``path`` (None: ``options`` as they are) over its topic overrides."""
    if path is None or str(path) == "":
        return options
    merged = {topic: dict(changes) for topic, changes in options.topic_overrides.items()}
    for topic, changes in read_style(path).items():
        merged.setdefault(topic, {}).update(changes)
    return dataclasses.replace(options, topic_overrides=merged)
