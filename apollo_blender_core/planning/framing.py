"""What a replay's automatic camera, lights and ground plane are fitted to (pure numpy).

:func:`plan_framing` returns world-space points that enclose everything the replay shows (robot links, alive
markers and world displays) on a subsample of its frames (:data:`FRAMING_SAMPLES` at most, evenly spread, first and
last included): the corners of each link's or marker's bounding box, moved by its planned pose, and (for the
camera, not the lights and ground) per display topic and sampled frame the corners of the box around what it shows
there (:func:`display_points`). Nothing is
loaded into Blender or evaluated there, so the cost grows with the number of links, markers and display topics, not
with the session length. Mesh bounds come from
:func:`~apollo_blender_core.model.mesh_bounds.mesh_file_bounds` (the file's header where it has one, else the file
loaded once). Only finite points are returned, and no strays (:func:`stray_mask`): one wild value cannot
move the camera, the lights or the ground.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import ApolloBlenderError
from apollo_blender_core.model.mesh_bounds import mesh_file_bounds, min_max_corners
from apollo_blender_core.planning.displays.arrows import ArrowSet
from apollo_blender_core.planning.displays.camera import CameraGeometry, CameraImageGeometry
from apollo_blender_core.planning.displays.lines import PolylineSet
from apollo_blender_core.planning.displays.maps import MAP_KIND, MapGeometry
from apollo_blender_core.planning.displays.model import SHOWN_FOREVER
from apollo_blender_core.planning.displays.points import PointSet
from apollo_blender_core.planning.displays.trajectories import TrajectoryGeometry

FloatArray = NDArray[np.float64]
FRAMING_SAMPLES = 60
TEXT_WIDTH_PER_CHARACTER = 0.6  # of the text height, a generous average advance of Blender's default font
_CORNER_PICK = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])


DEFAULT_AZIMUTH_DEG = -50.0
"""The automatic camera's azimuth about +z from +x (a three-quarter view of a robot facing +x)."""
DEFAULT_ELEVATION_DEG = 22.0
"""The automatic camera's elevation above the ground for a robot: low enough to see its height."""
FLAT_ELEVATION_DEG = 55.0
"""The elevation for flat data (a floor plan, a trail, a map): high enough to see its layout, as a figure would."""
FLAT_RATIO, UPRIGHT_RATIO = 0.1, 0.5
"""Height over width of what is framed at (and below) which the view is :data:`FLAT_ELEVATION_DEG`, and at (and
above) which it is :data:`DEFAULT_ELEVATION_DEG`; between, the elevation goes linearly from one to the other."""
LONG_RATIO = 0.6
"""A footprint whose short side is at most this share of its long side is viewed across its long side."""


@dataclass(frozen=True)
class Framing:
    """World corners of what the replay shows: ``points (n, 3)`` on the sampled ``frame_numbers`` (what the camera
    fits: robots, markers and displays) and ``start_points (m, 3)``, what the lights and ground fit: with a robot the
    robots and markers on the first frame (as the scene opens; a ground grown to a map would hide it), without one
    everything shown (the ground then lies under the data and holds its footprint); ``robot_points (k, 3)``: the
    robots' link box corners on the frame ``plan_framing`` was asked to focus on (empty without one, or without a
    robot). ``azimuth_deg`` and ``elevation_deg``: the automatic camera's view (:func:`view_angles`)."""

    points: FloatArray
    start_points: FloatArray
    frame_numbers: NDArray[np.int64]
    robot_points: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    azimuth_deg: float = DEFAULT_AZIMUTH_DEG
    elevation_deg: float = DEFAULT_ELEVATION_DEG


def view_angles(points: FloatArray, *, has_robot: bool) -> tuple[float, float]:
    """``(azimuth, elevation)`` in degrees of the automatic camera for what it frames, ``points (n, 3)``.

    With a robot: the three-quarter view (:data:`DEFAULT_AZIMUTH_DEG`, :data:`DEFAULT_ELEVATION_DEG`). Without one
    the view follows the data's shape: flat data (height at most :data:`FLAT_RATIO` of its width: a floor plan, an
    odometry trail) is seen from :data:`FLAT_ELEVATION_DEG`, upright data (:data:`UPRIGHT_RATIO`) from the robot's
    elevation, linearly between; a long footprint (:data:`LONG_RATIO`) is seen across its long side, so that it
    lies along the picture's width.
    """
    p = np.asarray(points, np.float64).reshape(-1, 3)
    if has_robot or len(p) < 2:
        return DEFAULT_AZIMUTH_DEG, DEFAULT_ELEVATION_DEG
    extent = np.ptp(p, axis=0)
    width = float(max(extent[0], extent[1]))
    if width <= 0:
        return DEFAULT_AZIMUTH_DEG, DEFAULT_ELEVATION_DEG
    share = (float(extent[2]) / width - FLAT_RATIO) / (UPRIGHT_RATIO - FLAT_RATIO)
    elevation = FLAT_ELEVATION_DEG + float(np.clip(share, 0.0, 1.0)) * (DEFAULT_ELEVATION_DEG - FLAT_ELEVATION_DEG)
    azimuth = DEFAULT_AZIMUTH_DEG
    if extent[1] <= LONG_RATIO * extent[0]:
        azimuth = -75.0  # long along x: seen from -y, a little from the side
    elif extent[0] <= LONG_RATIO * extent[1]:
        azimuth = -15.0  # long along y: seen from +x
    return azimuth, elevation


def sample_frame_indices(num_frames: int, count: int = FRAMING_SAMPLES) -> NDArray[np.int64]:
    """Up to ``count`` frame indices spread evenly over ``0 .. num_frames - 1``, both ends included."""
    if num_frames <= 0:
        return np.zeros(0, np.int64)
    indices: NDArray[np.int64] = np.unique(np.round(np.linspace(0, num_frames - 1, min(num_frames, count)))).astype(
        np.int64)
    return indices


def box_corners(bounds: FloatArray) -> FloatArray:
    """The 8 corners ``(..., 8, 3)`` of axis-aligned boxes ``bounds (..., 2, 3)`` (min and max corner)."""
    bounds = np.asarray(bounds, np.float64)
    return np.where(_CORNER_PICK == 0, bounds[..., :1, :], bounds[..., 1:, :])


def _moved(corners: FloatArray, T: FloatArray) -> FloatArray:
    """``corners (..., c, 3)`` moved by ``T (..., 4, 4)`` (the leading axes broadcast)."""
    moved: FloatArray = np.einsum("...ij,...cj->...ci", T[..., :3, :3], corners) + T[..., None, :3, 3]
    return moved


# ----------------------------------------------------------------------------------------------------------------
# link geometry (the boxes of mesh files: model.mesh_bounds)


def geometry_bounds(geometry: Any, bounds_of_file: Callable[[Path], FloatArray | None]) -> FloatArray | None:
    """``(2, 3)`` bounds of a URDF geometry in its own frame (None: a mesh without a readable file)."""
    kind = geometry.kind
    if kind == "mesh":
        if geometry.path is None:
            return None
        bounds = bounds_of_file(Path(geometry.path))
        if bounds is None:
            return None
        return min_max_corners(bounds * np.asarray(geometry.scale, np.float64))
    half: FloatArray
    if kind == "box":
        half = 0.5 * np.asarray(geometry.size, np.float64)
    elif kind == "sphere":
        half = np.full(3, float(geometry.radius))
    elif kind in ("cylinder", "capsule"):
        r, length = float(geometry.radius), float(geometry.length or 0.0)
        half = np.array([r, r, 0.5 * length + (r if kind == "capsule" else 0.0)])
    else:
        return None
    return min_max_corners([-half, half])


def link_bounds(robot: Any, chain: Any | None = None,
                bounds_of_file: Callable[[Path], FloatArray | None] = mesh_file_bounds) -> list[FloatArray | None]:
    """Per link of ``robot`` (in ``link_names`` order): ``(2, 3)`` bounds in the link frame of what a spawned robot
    shows there, or None for a link without geometry. As the spawner does, a link's URDD ``plain`` meshes are used
    when ``chain`` has them, else the link's visuals."""
    urdd = getattr(chain, "urdd", None)
    urdd_robot = getattr(chain, "robot", None)
    out: list[FloatArray | None] = []
    for link in robot.links:
        paths: list[Path] = []
        if urdd is not None and urdd_robot is not None and link.name in urdd_robot.link_names:
            try:
                paths = [Path(p) for p in urdd.mesh_paths("plain", urdd_robot.link_index(link.name))]
            except ApolloBlenderError:  # a URDD without plain meshes: the visuals, as the spawner does
                paths = []
        if paths:
            boxes = [b for b in (bounds_of_file(p) for p in paths) if b is not None]
        else:
            boxes = []
            for visual in link.visuals:
                local = geometry_bounds(visual.geometry, bounds_of_file)
                if local is not None:
                    boxes.append(min_max_corners(_moved(box_corners(local), np.asarray(visual.origin, np.float64))))
        out.append(min_max_corners(np.concatenate(boxes)) if boxes else None)
    return out


def robot_points(motion: Any, bounds: Sequence[FloatArray | None], indices: NDArray[np.int64]) -> FloatArray:
    """World corners ``(n, 3)`` of every link box of ``motion`` (a planned robot) on frame ``indices``."""
    having = [b for b in bounds if b is not None]
    links = [i for i, b in enumerate(bounds) if b is not None]
    if not having or len(indices) == 0:
        return np.zeros((0, 3))
    q = np.asarray(motion.q, np.float64)[indices]
    T_root_link = motion.robot.fk(q)[:, links]  # (K, L, 4, 4)
    T = np.asarray(motion.T_fixed_root, np.float64)[indices][:, None] @ T_root_link
    return link_box_points(np.stack(having)[None], T)


def link_box_points(bounds: FloatArray, T_world_link: FloatArray) -> FloatArray:
    """World corners ``(n, 3)`` of link boxes ``bounds (..., L, 2, 3)`` (each in its link's frame) at the poses
    ``T_world_link (..., L, 4, 4)`` (the leading axes broadcast)."""
    return _moved(box_corners(np.asarray(bounds, np.float64)), np.asarray(T_world_link, np.float64)).reshape(-1, 3)


# ----------------------------------------------------------------------------------------------------------------
# markers


def _track_boxes(track: Any, geometry: NDArray[np.int64], scale: FloatArray,
                 bounds_of_file: Callable[[Path], FloatArray | None],
                 resources: Mapping[str, Path]) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Boxes ``(P, 2, 3)`` in the marker frame of a track's geometries ``geometry (P,)`` at ``scale (P, 3)``, and
    ``(P,)`` which of them have any."""
    table = track.geometries
    boxes = np.zeros((len(geometry), 2, 3))
    if track.kind in ("text", "mesh"):  # one object per distinct text or mesh: few
        found = np.ones(len(geometry), bool)
        for row, g in enumerate(geometry):
            if track.kind == "text":
                height = abs(float(scale[row, 2]))
                half = max(0.5, 0.5 * TEXT_WIDTH_PER_CHARACTER * len(table.texts[g])) * height
                # it turns about the vertical to face the camera: its width is horizontal, its height vertical
                boxes[row] = [[-half, -half, -height], [half, half, height]]
                continue
            path = resources.get(table.mesh_resources[g])
            bounds = bounds_of_file(Path(path)) if path is not None else None
            if bounds is None:
                found[row] = False
            else:
                boxes[row] = min_max_corners(bounds * scale[row])
        return boxes, found
    starts, counts = table.point_offsets[geometry], table.point_offsets[geometry + 1] - table.point_offsets[geometry]
    found = counts > 0
    starts, counts = starts[found], counts[found]
    first = np.cumsum(counts) - counts
    points = np.asarray(table.points[np.arange(int(counts.sum())) + np.repeat(starts - first, counts)], np.float64)
    if track.kind in ("cubes", "spheres", "cylinders"):
        pad = 0.5 * np.abs(scale[found])
    elif track.kind == "lines":
        pad = np.repeat(0.5 * np.abs(scale[found, :1]), 3, axis=1)
    else:  # triangles: the points are scaled already
        pad = np.zeros((int(found.sum()), 3))
    boxes[found, 0] = np.minimum.reduceat(points, first, axis=0) - pad
    boxes[found, 1] = np.maximum.reduceat(points, first, axis=0) + pad
    return boxes, found


def marker_points(timeline: Any, indices: NDArray[np.int64], resources: Mapping[str, Path] | None = None,
                  bounds_of_file: Callable[[Path], FloatArray | None] = mesh_file_bounds) -> FloatArray:
    """World corners ``(n, 3)`` of every marker alive on frame ``indices`` (``resources``: mesh URI -> file)."""
    out = []
    for track in timeline.tracks:
        geometry, look = track.geometry_index[indices], track.look_index[indices]
        alive = (geometry >= 0) & (look >= 0)
        if not alive.any():
            continue
        pairs = np.unique(np.stack([geometry[alive], look[alive]], axis=1), axis=0).astype(np.int64)
        boxes, found = _track_boxes(track, pairs[:, 0], np.asarray(track.look_scale, np.float64)[pairs[:, 1]],
                                    bounds_of_file, resources or {})
        poses = np.asarray(track.look_pose, np.float64)[pairs[found, 1]]
        out.append(_moved(box_corners(boxes[found]), poses).reshape(-1, 3))
    return np.concatenate(out) if out else np.zeros((0, 3))


MAP_GROUND_GAP_M = 0.01
"""How far under the lowest map shown the studio ground goes when that map lies at or below the ground's height, and
under the lowest thing shown for the automatic ground of a scene without a robot."""
AUTO_GROUND = "auto"
"""``ground_z`` that puts the ground where a figure wants it (:func:`ground_height`)."""


def ground_height(ground_z: float | str | None, framing: Framing | None, has_robot: bool) -> float | None:
    """The ground's height in the fixed frame: ``ground_z`` as given (None: no ground), or for
    :data:`AUTO_GROUND` z = 0 under a robot (where RViz draws its grid: the plane an arm is mounted on, the floor a
    mobile robot drives on) and, without a robot, :data:`MAP_GROUND_GAP_M` under the lowest thing framed (a cloud of a
    table top, a lidar's road 1.8 m below its frame, scans at z = 0: the ground lies under the data)."""
    if ground_z != AUTO_GROUND:
        return None if ground_z is None else float(ground_z)
    if has_robot or framing is None or not len(framing.start_points):
        return 0.0
    return float(np.min(framing.start_points[:, 2])) - MAP_GROUND_GAP_M


def ground_under_maps(ground_z: float | None, tracks: Sequence[Any]) -> float | None:
    """The studio ground's height: ``ground_z``, or :data:`MAP_GROUND_GAP_M` under the lowest map shown when a map
    lies at or below it (an opaque ground at a map's height would hide the map or flicker with it). A map more than
    :data:`STRAY_GAP_M` below ``ground_z`` (or not finite) is a stray and moves nothing."""
    lows = [float(np.min(version.corners_world[:, 2])) for track in tracks if isinstance(track.geometry, MapGeometry)
            and track.kind == MAP_KIND for version in track.geometry.versions]
    if ground_z is None:
        return ground_z
    lows = [low for low in lows if np.isfinite(low) and low >= ground_z - STRAY_GAP_M]
    if not lows:
        return ground_z
    return min(ground_z, min(lows) - MAP_GROUND_GAP_M)


# ----------------------------------------------------------------------------------------------------------------
# strays

STRAY_GAP_M = 1000.0
"""What is framed leaves out strays: the few values (at most :data:`STRAY_SHARE` of them) past a gap wider than
this (metres) ..."""
STRAY_SPREAD_GAPS = 20.0
"""... and wider than this many times the values' median absolute deviation, on any axis. A robot that drives off
leaves a trail without such gaps; one wild pose among many sits alone past one."""
STRAY_SHARE = 0.01


def stray_mask(points: FloatArray, least: int = 1) -> NDArray[np.bool_]:
    """(n,) which of ``points (n, 3)`` to frame: all but the strays at either end of an axis (see
    :data:`STRAY_GAP_M`), at most ``max(least, STRAY_SHARE * n)`` at each end. Non-finite points are strays."""
    p = np.asarray(points, np.float64).reshape(-1, 3)
    keep: NDArray[np.bool_] = np.isfinite(p).all(axis=1)
    n = int(keep.sum())
    if n < 2:
        return keep
    rows = np.flatnonzero(keep)
    tail = min(max(least, int(STRAY_SHARE * n)), n - 1)
    for axis in range(3):
        order = rows[np.argsort(p[rows, axis], kind="stable")]
        values = p[order, axis]
        spread = float(np.median(np.abs(values - np.median(values))))
        gaps = np.diff(values) > max(STRAY_GAP_M, STRAY_SPREAD_GAPS * spread)
        top = np.flatnonzero(gaps[n - 1 - tail:])
        if top.size:
            keep[order[n - tail + int(top[0]):]] = False
        bottom = np.flatnonzero(gaps[:tail])
        if bottom.size:
            keep[order[:int(bottom[-1]) + 1]] = False
    return keep if keep.any() else np.isfinite(p).all(axis=1)


# ----------------------------------------------------------------------------------------------------------------
# world displays

CLOUD_PERCENTILE = 1.0
"""A cloud message frames its ``CLOUD_PERCENTILE`` .. ``100 - CLOUD_PERCENTILE`` percentile box per axis ..."""
CLOUD_WIDENING = 0.1
"""... widened by this share of its size on each side (never beyond the message's points): a dense cloud is framed
whole, a few stray points far outside it are not."""
CLOUD_POINTS_PER_TOPIC = 100_000
"""Points of one cloud topic that its percentiles are taken over (evenly picked in each message)."""

ElementBoxes = tuple[FloatArray, NDArray[np.int64], NDArray[np.int64]]
"""World boxes ``(M, 2, 3)`` of a display's elements and the Blender frames each is shown on (``start <= f < end``)."""


def shown_on(start: Any, end: Any, frames: NDArray[np.int64]) -> NDArray[np.bool_]:
    """(M,) whether each element shown on ``start <= f < end`` is shown on one of the sorted Blender ``frames``."""
    start, end = np.asarray(start, np.int64).reshape(-1), np.asarray(end, np.int64).reshape(-1)
    if len(frames) == 0:
        return np.zeros(start.size, bool)
    at = np.searchsorted(frames, start, side="left")
    shown: NDArray[np.bool_] = (at < len(frames)) & (frames[np.minimum(at, len(frames) - 1)] < end)
    return shown


def robust_bounds(points: FloatArray) -> FloatArray:
    """``(2, 3)`` box of a cloud's ``points (n, 3)`` that leaves out far strays (see :data:`CLOUD_PERCENTILE`)."""
    low, high = np.percentile(points, [CLOUD_PERCENTILE, 100 - CLOUD_PERCENTILE], axis=0, method="nearest")
    widening = CLOUD_WIDENING * (high - low)
    return np.stack([np.maximum(low - widening, points.min(axis=0)), np.minimum(high + widening, points.max(axis=0))])


def _grouped_bounds(points: FloatArray, counts: NDArray[np.int64], pad: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Boxes ``(M, 2, 3)`` of consecutive groups of ``counts (M,)`` points each, grown by ``pad``, and which groups
    have points."""
    having = counts > 0
    boxes = np.zeros((counts.size, 2, 3))
    if having.any():
        first = (np.cumsum(counts) - counts)[having]
        boxes[having, 0] = np.minimum.reduceat(points, first, axis=0) - pad
        boxes[having, 1] = np.maximum.reduceat(points, first, axis=0) + pad
    return boxes, having


def _cloud_boxes(cloud: Any, frames: NDArray[np.int64]) -> ElementBoxes:
    counts = np.asarray(cloud.counts, np.int64)
    shown = np.flatnonzero(shown_on(cloud.start_frame, cloud.end_frame, frames) & (counts > 0))
    offsets = np.cumsum(counts) - counts
    per_message = max(CLOUD_POINTS_PER_TOPIC // max(shown.size, 1), 16)
    boxes = np.zeros((shown.size, 2, 3))
    for row, message in enumerate(shown):
        step = -(-int(counts[message]) // per_message)
        boxes[row] = robust_bounds(np.asarray(cloud.points[offsets[message]:offsets[message] + counts[message]:step],
                                              np.float64))
    boxes += np.array([[-1.0], [1.0]]) * cloud.radius_m
    return boxes, np.asarray(cloud.start_frame, np.int64)[shown], np.asarray(cloud.end_frame, np.int64)[shown]


def _polyline_boxes(lines: Any, frames: NDArray[np.int64]) -> ElementBoxes:
    boxes, having = _grouped_bounds(np.asarray(lines.points, np.float64), np.asarray(lines.counts, np.int64),
                                    lines.radius_m)
    return boxes[having], np.asarray(lines.start_frame, np.int64)[having], np.asarray(lines.end_frame, np.int64)[having]


def _arrow_boxes(arrows: Any, frames: NDArray[np.int64]) -> ElementBoxes:
    start, end = (np.repeat(np.asarray(f, np.int64), arrows.counts) for f in (arrows.start_frame, arrows.end_frame))
    shown = shown_on(start, end, frames)
    ends = np.stack([np.asarray(arrows.T_world_arrow, np.float64)[shown, :3, 3], arrows.tips()[shown]], axis=1)
    boxes, _ = _grouped_bounds(ends.reshape(-1, 3), np.full(int(shown.sum()), 2, np.int64), arrows.head_radius_m)
    return boxes, start[shown], end[shown]


def _plane_boxes(planes: Any, frames: NDArray[np.int64]) -> ElementBoxes:
    versions = planes.versions
    corners = np.asarray([v.corners_world for v in versions], np.float64).reshape(-1, 4, 3)
    return (np.stack([corners.min(axis=1), corners.max(axis=1)], axis=1),
            np.array([v.start_frame for v in versions], np.int64), np.array([v.end_frame for v in versions], np.int64))


def _camera_boxes(camera: Any, frames: NDArray[np.int64]) -> ElementBoxes:
    keys = np.asarray(camera.frames, np.int64).reshape(-1)
    centres = np.asarray(camera.T_world_camera, np.float64).reshape(-1, 4, 4)[:, None, :3, 3]
    start = np.append(np.iinfo(np.int32).min, keys[1:])  # the first pose holds before its key too
    return np.repeat(centres, 2, axis=1), start, np.append(keys[1:], SHOWN_FOREVER)


def display_points(tracks: Sequence[Any], frames: Any,
                   bounds_of_robot: Callable[[Any], Sequence[FloatArray | None]] = link_bounds) -> FloatArray:
    """World corners ``(n, 3)`` of what the display ``tracks`` (:class:`~.displays.DisplayTrack`) show on the Blender
    ``frames``: per topic and frame, the 8 corners of the box around its elements shown there (distinct corners
    only, so a flat map that never changes gives its 4 corners however long the replay). What frames an element:

    - point clouds and scans: each message's robust box (:func:`robust_bounds`), grown by the point radius;
    - paths and polygons: each polyline's points, grown by the line radius;
    - poses and odometry: each arrow's base and tip, grown by the head radius;
    - maps and camera images: the four corners of each version's plane;
    - cameras: the optical centre (its images frame the rest of the frustum);
    - planned trajectories: every link box of every ghost (``bounds_of_robot(robot)``: per link, see
      :func:`link_bounds`).

    Elements of a topic that are strays among its others (:func:`stray_mask` of their centres) frame nothing.
    """
    sampled = np.unique(np.asarray(frames, np.int64))
    out = []
    for track in tracks:
        boxes = topic_frame_boxes(track, sampled, bounds_of_robot)
        if len(boxes):
            out.append(np.unique(box_corners(boxes).reshape(-1, 3), axis=0))
    return np.concatenate(out) if out else np.zeros((0, 3))


def topic_frame_boxes(track: Any, frames: NDArray[np.int64],
                      bounds_of_robot: Callable[[Any], Sequence[FloatArray | None]] = link_bounds) -> FloatArray:
    """World boxes ``(k, 2, 3)`` around what one display track shows on each of the sorted Blender ``frames`` that
    show something of it (see :func:`display_points` for what frames an element)."""
    geometry = track.geometry
    if geometry is None:
        return np.zeros((0, 2, 3))
    if isinstance(geometry, TrajectoryGeometry):
        boxes, start, end = _ghost_boxes(geometry, frames, bounds_of_robot(geometry.robot))
    else:
        boxes, start, end = _ELEMENT_BOXES[type(geometry)](geometry, frames)
    framed = stray_mask(boxes.mean(axis=1)) & np.isfinite(boxes).all(axis=(1, 2))
    boxes, start, end = boxes[framed], start[framed], end[framed]
    out = [np.stack([boxes[on, 0].min(axis=0), boxes[on, 1].max(axis=0)])
           for on in ((start <= f) & (f < end) for f in frames) if on.any()]
    return np.asarray(out, np.float64).reshape(-1, 2, 3)


def display_boxes(tracks: Sequence[Any], frames: Any,
                  bounds_of_robot: Callable[[Any], Sequence[FloatArray | None]] = link_bounds) -> dict[str, FloatArray]:
    """Per display topic: the world box ``(2, 3)`` around everything it shows on the Blender ``frames`` (topics
    shown on none of them are left out)."""
    sampled = np.unique(np.asarray(frames, np.int64))
    out = {}
    for track in tracks:
        boxes = topic_frame_boxes(track, sampled, bounds_of_robot)
        if len(boxes):
            out[track.topic] = np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])
    return out


def _ghost_boxes(trajectory: Any, frames: NDArray[np.int64], bounds: Sequence[FloatArray | None]) -> ElementBoxes:
    motions = [m for m in trajectory.motions if shown_on(m.start_frame, m.end_frame, frames)[0]]
    boxes = []
    for m in motions:
        ghost = _Posed(trajectory.robot, m.states, m.T_world_base)
        corners = robot_points(ghost, bounds, np.asarray(m.ghost_points, np.int64))
        boxes.append(min_max_corners(corners) if len(corners) else np.full((2, 3), np.nan))
    found = [i for i, box in enumerate(boxes) if np.isfinite(box).all()]
    return (np.asarray([boxes[i] for i in found]).reshape(-1, 2, 3),
            np.array([motions[i].start_frame for i in found], np.int64),
            np.array([motions[i].end_frame for i in found], np.int64))


@dataclass(frozen=True)
class _Posed:
    """A robot's states and root poses, as :func:`robot_points` reads a planned motion."""

    robot: Any
    q: FloatArray
    T_fixed_root: FloatArray


_ELEMENT_BOXES: dict[type, Callable[[Any, NDArray[np.int64]], ElementBoxes]] = {
    PointSet: _cloud_boxes, PolylineSet: _polyline_boxes, ArrowSet: _arrow_boxes, MapGeometry: _plane_boxes,
    CameraImageGeometry: _plane_boxes, CameraGeometry: _camera_boxes,
}


def plan_framing(plan: Any, chains: Sequence[Any | None] = (), resources: Mapping[str, Path] | None = None, *,
                 displays: Sequence[Any] = (), samples: int = FRAMING_SAMPLES, frame_indices: Any = None,
                 focus_index: int | None = None) -> Framing:
    """What to frame over ``plan`` (a :class:`~apollo_blender_core.planning.replay_plan.ReplayPlan`): its robots (with
    the URDD ``chains`` they are spawned from, one per robot or None), markers and, for the camera only, the world
    ``displays`` (:class:`~.displays.DisplayTrack`, see :func:`display_points`), on ``samples`` frames spread over
    the replay, or on the frame indices ``frame_indices`` (0 = the first frame). ``focus_index``: the frame index
    whose robot corners go into ``Framing.robot_points``, and whose robots and markers the lights and ground fit
    (``Framing.start_points``) instead of the first frame's."""
    if frame_indices is None:
        indices = sample_frame_indices(plan.num_frames, samples)
    else:
        chosen = np.unique(np.asarray(frame_indices, np.int64).reshape(-1))
        indices = chosen[(chosen >= 0) & (chosen < plan.num_frames)]
    frame_numbers = np.asarray(plan.frame_numbers, np.int64)
    cache: dict[Path, FloatArray | None] = {}

    def bounds_of_file(path: Path) -> FloatArray | None:
        if path not in cache:
            cache[path] = mesh_file_bounds(path)
        return cache[path]

    links = [link_bounds(motion.robot, chains[index] if index < len(chains) else None, bounds_of_file)
             for index, motion in enumerate(plan.robots)]

    def bounds_of_robot(robot: Any) -> Sequence[FloatArray | None]:
        same = [bounds for motion, bounds in zip(plan.robots, links, strict=True) if motion.robot is robot]
        return same[0] if same else link_bounds(robot, None, bounds_of_file)

    def corners(at: NDArray[np.int64], shown: Sequence[Any]) -> FloatArray:
        parts = [robot_points(motion, bounds, at) for motion, bounds in zip(plan.robots, links, strict=True)]
        parts.append(marker_points(plan.markers, at, resources, bounds_of_file))
        parts.append(display_points(shown, frame_numbers[at], bounds_of_robot))
        points = np.concatenate(parts)
        framed: FloatArray = points[stray_mask(points, least=8)]
        return framed

    focus = np.zeros((0, 3))
    if focus_index is not None and 0 <= focus_index < plan.num_frames and plan.robots:
        at = np.array([focus_index], np.int64)
        focus = np.concatenate([robot_points(motion, bounds, at) for motion, bounds in zip(plan.robots, links,
                                                                                            strict=True)])
        focus = focus[np.all(np.isfinite(focus), axis=1)]
    points = corners(indices, displays)
    if plan.robots:  # the lights and the ground stay with the robots and markers: a ground grown to a map hides
        # it; a still with a robot has them under what its frame shows, anything else under the first frame
        first = sample_frame_indices(plan.num_frames, samples)[:1]
        if len(focus):
            first = np.array([focus_index], np.int64)
        start = corners(first, ())
    else:  # nothing but data: the ground lies under all of it
        start = points
    azimuth, elevation = view_angles(points, has_robot=bool(plan.robots))
    return Framing(points=points, start_points=start, frame_numbers=frame_numbers[indices], robot_points=focus,
                   azimuth_deg=azimuth, elevation_deg=elevation)
