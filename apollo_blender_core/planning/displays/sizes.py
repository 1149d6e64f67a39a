"""Display sizes given in pixels of the picture, measured in metres at each display (pure).

Points and scans (``point_size_px``), path and polygon lines (``line_width_px``) and arrows (``arrow_length_px``)
default to sizes in pixels of the picture. Once the camera is planned, :func:`measured_options` turns each topic's
pixel sizes into metres at that topic's distance from the camera (:meth:`.PictureCamera.size_m`, one definition
for every kind) and writes them as the topic's metre sizes; :func:`resized_track` gives a planned track those
sizes. A size given in metres is kept as it is.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from typing import Any

from numpy.typing import ArrayLike

from apollo_blender_core.planning.displays.arrows import ArrowSet
from apollo_blender_core.planning.displays.lines import PolylineSet
from apollo_blender_core.planning.displays.model import DisplayOptions, DisplayTrack
from apollo_blender_core.planning.displays.points import PointSet
from apollo_blender_core.planning.picture import PictureCamera, Size
from apollo_blender_core.session.decode.poses import ODOMETRY_TYPE

SIZED_KINDS = ("point", "line", "arrow")
_FIELDS = {"point": ("point_size_px", "point_size_m"), "line": ("line_width_px", "line_width_m"),
           "arrow": ("arrow_length_px", "arrow_scale")}


def size_fields(size: Size, kinds: Iterable[str] = SIZED_KINDS) -> dict[str, Any]:
    """The :class:`DisplayOptions` fields that give ``kinds`` (``"point"``: a point's diameter, ``"line"``: a line's
    width, ``"arrow"``: an arrow's length, base to tip) the size ``size``: pixels of the picture (the metre size
    then None, so the pixels apply) or metres (an arrow's as the factor on its proportions)."""
    d = DisplayOptions()
    fields: dict[str, Any] = {}
    for kind in kinds:
        px_field, m_field = _FIELDS[kind]
        if size.unit == "px":
            fields[px_field], fields[m_field] = size.value, None
        elif kind == "arrow":
            fields[m_field] = size.value / (d.arrow_shaft_length_m + d.arrow_head_length_m)
        else:
            fields[m_field] = size.value
    return fields


def measured_sizes(options: DisplayOptions, camera: PictureCamera, box: ArrayLike) -> dict[str, float]:
    """The metre sizes (``point_size_m``, ``line_width_m``, ``arrow_scale``) of the pixel sizes of one topic's
    ``options`` for a display in the world ``box (2, 3)`` seen by ``camera``; sizes already in metres are left out."""
    sizes: dict[str, float] = {}
    if options.point_size_m is None:
        sizes["point_size_m"] = camera.size_m(Size(options.point_size_px, "px"), box)
    if options.line_width_m is None:
        sizes["line_width_m"] = camera.size_m(Size(options.line_width_px, "px"), box)
    if options.arrow_scale is None:
        proportions = options.arrow_shaft_length_m + options.arrow_head_length_m
        length = camera.size_m(Size(options.arrow_length_px, "px"), box)
        sizes["arrow_scale"] = length / proportions if proportions > 0 else 1.0
    return sizes


def measured_options(options: DisplayOptions, topics: Iterable[str], camera: PictureCamera,
                     boxes: Mapping[str, Any], fallback_box: ArrayLike) -> DisplayOptions:
    """``options`` with the pixel sizes of every topic of ``topics`` measured (:func:`measured_sizes`) at its box
    in ``boxes`` (``fallback_box`` for a topic without one), as per-topic overrides."""
    overrides = {topic: dict(changes) for topic, changes in options.topic_overrides.items()}
    for topic in topics:
        sizes = measured_sizes(options.for_topic(topic), camera, boxes.get(topic, fallback_box))
        if sizes:
            overrides[topic] = {**overrides.get(topic, {}), **sizes}
    return dataclasses.replace(options, topic_overrides=overrides)


def needs_replanning(track: DisplayTrack) -> bool:
    """Whether the track's elements depend on its sizes (an odometry trail spaces its arrows by their length), so
    that new sizes need it planned anew rather than resized."""
    return track.msgtype == ODOMETRY_TYPE


def resized_track(track: DisplayTrack, options: DisplayOptions) -> DisplayTrack:
    """``track`` with the sizes of ``options`` (for its topic): point radius, line radius or arrow proportions."""
    o = options.for_topic(track.topic)
    geometry = track.geometry
    if isinstance(geometry, PointSet):
        geometry = dataclasses.replace(geometry, radius_m=o.point_diameter_m / 2)
    elif isinstance(geometry, PolylineSet):
        geometry = dataclasses.replace(geometry, radius_m=o.line_diameter_m / 2)
    elif isinstance(geometry, ArrowSet):
        s = o.arrow_factor
        geometry = dataclasses.replace(geometry, shaft_length_m=o.arrow_shaft_length_m * s,
                                       shaft_radius_m=o.arrow_shaft_radius_m * s,
                                       head_length_m=o.arrow_head_length_m * s, head_radius_m=o.arrow_head_radius_m * s)
    else:
        return track
    return dataclasses.replace(track, geometry=geometry)
