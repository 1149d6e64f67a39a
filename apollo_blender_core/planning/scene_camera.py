"""The camera of a replayed scene (pure): which frames it frames (the ``camera`` modes), what it frames there, the
rule that keeps a robot from being a speck in a still, and the display sizes measured from it.

Modes (``--camera``):

- ``auto`` (default): everything shown over the whole replay (robots, markers, displays); but in a still where the
  robot would be a speck (its box under :data:`ROBOT_MIN_SHARE` of the picture's height) the robot's neighbourhood
  (:data:`NEIGHBOURHOOD_DIAGONALS` robot diagonals wide) instead, and in a still without a robot whose frame would
  show in a corner of the whole replay (under :data:`CONTENT_MIN_SHARE` of the picture) what that frame shows, each
  with a note saying how to see everything;
- ``all``: everything shown over the whole replay, however small the robot;
- ``frame`` (alias ``instant``): what the rendered frames show (a still: its frame), with the same speck rule
  whenever one frame is framed (also for a scene saved to be rendered later);
- ``robot``: the robots and markers over the whole replay.

The camera is a :class:`~.picture.PictureCamera` for the figure's resolution; each display's pixel sizes are
measured at its own distance from it (:mod:`.displays.sizes`), then everything is framed once more with those
sizes, so arrows sized in pixels do not stretch the framing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.errors import RenderError
from apollo_blender_core.planning.displays import DisplayOptions, DisplayTrack
from apollo_blender_core.planning.displays.sizes import measured_options, needs_replanning, resized_track
from apollo_blender_core.planning.framing import (
    Framing,
    box_corners,
    display_boxes,
    plan_framing,
    sample_frame_indices,
    topic_frame_boxes,
)
from apollo_blender_core.planning.picture import FIGURE_RESOLUTION, PictureCamera, plan_picture_camera
from apollo_blender_core.planning.replay_plan import ReplayPlan

FloatArray = NDArray[np.float64]
FRAME_CAMERAS = ("frame", "instant")
FRAMING_CAMERAS = ("auto", "all", "robot", *FRAME_CAMERAS)
"""``camera`` values that fit a new camera (the others: ``none`` or a camera object's name)."""
ROBOT_MIN_SHARE = 0.2
"""A still's robot spans at least this share of the picture's height (its box's larger projected side)."""
NEIGHBOURHOOD_DIAGONALS = 4.0
"""A speck robot's still frames a cube this many robot diagonals wide around it."""
CONTENT_MIN_SHARE = 0.5
"""Without a robot, an ``auto`` still frames its own frame when what it shows would span less than this share of
the picture framed for the whole replay (the last scan of a long run in a corner of the run)."""

Replan = Callable[[Sequence[str], DisplayOptions], list[DisplayTrack]]
"""Plan these display topics anew with these options."""


@dataclass(frozen=True)
class SceneCamera:
    """The planned camera of a scene.

    Attributes:
        framing: what the camera, lights and ground fit.
        picture: the camera fitted (None: ``none``, a camera object of the scene, or nothing to frame).
        displays: the display tracks with their sizes measured from the camera.
        notes: one line per choice the user should hear of (a speck robot's neighbourhood framed).
    """

    framing: Framing
    picture: PictureCamera | None
    displays: list[DisplayTrack]
    notes: list[str] = field(default_factory=list)


def framed_indices(camera: str, num_frames: int, shot: tuple[int, int] | None, frame_start: int,
                   video: bool) -> NDArray[np.int64] | None:
    """Frame indices (0 = the first frame) that ``camera`` frames: for ``frame``, the rendered ``shot`` (Blender
    frames, inclusive), else the last frame, or the whole replay for a video; None (the whole replay) otherwise."""
    if camera not in FRAME_CAMERAS:
        return None
    if shot is None:
        if video:
            return None
        return np.array([num_frames - 1], np.int64)
    return np.arange(shot[0] - frame_start, shot[1] - frame_start + 1, dtype=np.int64)


def still_index(shot: tuple[int, int] | None, num_frames: int, frame_start: int, still: bool) -> int | None:
    """The frame index a one-picture still shows (None: not a still, or a range of pictures)."""
    if not still:
        return None
    if shot is None:
        return num_frames - 1
    return shot[0] - frame_start if shot[0] == shot[1] else None


def picture_share(picture: PictureCamera, points: FloatArray) -> float:
    """The larger share of the picture's width or height that ``points (n, 3)`` span in it (0 without points)."""
    if len(points) == 0:
        return 0.0
    return float(np.max(np.ptp(picture.pixels(points), axis=0) / np.asarray(picture.resolution, np.float64)))


def robot_neighbourhood(boxes: FloatArray, robot: FloatArray,
                        picture: PictureCamera) -> tuple[PictureCamera, str] | None:
    """When the robot (its box corners ``robot (k, 3)``) spans less than :data:`ROBOT_MIN_SHARE` of the height of
    ``picture``: the camera fitted to the robot and to what the world boxes ``boxes (m, 2, 3)`` (what the still
    shows) hold within a cube around it (:data:`NEIGHBOURHOOD_DIAGONALS` robot diagonals wide, narrowed until the
    robot spans that share), and the note saying so; else None."""
    if len(robot) == 0:
        return None
    height = picture.resolution[1]

    def share(camera: PictureCamera) -> float:
        return float(np.max(np.ptp(camera.pixels(robot), axis=0))) / height

    seen = share(picture)
    if seen >= ROBOT_MIN_SHARE:
        return None
    low, high = robot.min(axis=0), robot.max(axis=0)
    centre = 0.5 * (low + high)
    half = 0.5 * NEIGHBOURHOOD_DIAGONALS * max(float(np.linalg.norm(high - low)), 0.1)
    boxes = np.asarray(boxes, np.float64).reshape(-1, 2, 3)
    closer = picture
    for _ in range(6):  # each try narrows the cube by what the robot still lacks
        inner = np.stack([np.maximum(boxes[:, 0], centre - half), np.minimum(boxes[:, 1], centre + half)], axis=1)
        inner = inner[np.all(inner[:, 0] <= inner[:, 1], axis=1)]  # the parts of the boxes inside the cube
        closer = plan_picture_camera(np.concatenate([robot, box_corners(inner).reshape(-1, 3)]), picture.resolution,
                                     lens_mm=picture.lens_mm, sensor_mm=picture.sensor_mm)
        now = share(closer)
        if now >= ROBOT_MIN_SHARE:
            break
        half *= 0.9 * now / ROBOT_MIN_SHARE
    note = (f"the robot would be {seen * height:.0f} px of the picture's {height} px with everything framed: the "
            f"still frames its {2 * half:.1f} m neighbourhood; --camera all frames everything")
    return closer, note


_NO_SIZE = DisplayOptions(point_size_m=0.0, line_width_m=0.0, arrow_scale=0.0)


def sizing_boxes(tracks: Sequence[DisplayTrack], frames: NDArray[np.int64]) -> dict[str, FloatArray]:
    """Per topic, the world box its sizes are measured at: around what it shows on ``frames``, drawn without size
    (points, lines and arrow bases), so that the size it is drawn at does not move its own distance."""
    return display_boxes([resized_track(t, _NO_SIZE) for t in tracks], frames)


def plan_scene_camera(replay: ReplayPlan, chains: Sequence[Any | None], resources: Mapping[str, Path] | None,
                      tracks: Sequence[DisplayTrack], options: DisplayOptions, replan: Replan, *,
                      camera: str = "auto", shot: tuple[int, int] | None = None, still: bool = False,
                      video: bool = False, resolution: tuple[int, int] | None = None) -> SceneCamera:
    """Frame the scene for ``camera`` (see the module docstring) and measure the display sizes from it.

    Args:
        replay: the :class:`~.replay_plan.ReplayPlan`; ``chains``, ``resources``: as for :func:`~.framing.plan_framing`.
        tracks: the display tracks, planned with ``options`` (pixel sizes not yet measured).
        replan: plans the given topics anew with other options (odometry trails, spaced by their arrows' length).
        shot: the rendered Blender frames (inclusive), None for the default (a still's last frame).
        still: the render is pictures (PNG); ``video``: it is a video.
        resolution: the figure's pixels (default :data:`~.picture.FIGURE_RESOLUTION`).
    """
    size = resolution or FIGURE_RESOLUTION
    frame_start = int(replay.frame_numbers[0]) if replay.num_frames else 1
    indices = framed_indices(camera, replay.num_frames, shot, frame_start, video)
    focus = still_index(shot, replay.num_frames, frame_start, still) if camera in ("auto", *FRAME_CAMERAS) else None
    if camera in FRAME_CAMERAS and indices is not None and len(indices) == 1:
        focus = int(indices[0])  # one frame framed: a still, whenever it is rendered
    framed_tracks = () if camera == "robot" else tracks

    def frame(shown: Sequence[DisplayTrack]) -> Framing:
        return plan_framing(replay, chains, resources, displays=shown, frame_indices=indices, focus_index=focus)

    def still_boxes(shown: Sequence[DisplayTrack]) -> FloatArray | None:
        """What the still's frame shows: the box of each display topic there (a speck robot's neighbourhood)."""
        if focus is None:
            return None
        at = np.asarray(replay.frame_numbers, np.int64)[[focus]]
        boxes: FloatArray = np.concatenate([np.zeros((0, 2, 3)), *(topic_frame_boxes(t, at) for t in shown)])
        return boxes

    framing = frame(framed_tracks)
    sampled = np.asarray(replay.frame_numbers, np.int64)[sample_frame_indices(replay.num_frames)]
    notes: list[str] = []
    kept_notes: list[str] = []
    picture = _fit(framing, size, notes, still_boxes(framed_tracks))
    if camera == "auto" and focus is not None and not replay.robots and picture is not None:
        shown = plan_framing(replay, chains, resources, displays=framed_tracks, frame_indices=[focus])
        share = picture_share(picture, shown.points)
        if 0 < share < CONTENT_MIN_SHARE:  # a robotless still whose frame is a corner of the whole replay
            indices, framing = shown.frame_numbers - frame_start, shown
            picture = _fit(framing, size, notes)
            kept_notes.append(f"what the still shows would fill {100 * share:.0f} % of the picture framed for the "
                              "whole replay: the still frames its own frame; --camera all frames everything")
    if picture is None or not tracks:
        return SceneCamera(framing, picture, list(tracks), kept_notes + notes)
    sized = _measured(tracks, options, picture, framing, replan, sampled)
    framed_tracks = () if camera == "robot" else sized
    framing = frame(framed_tracks)  # framed again with the sizes measured
    notes.clear()
    picture = _fit(framing, size, notes, still_boxes(framed_tracks)) or picture
    sized = _measured(tracks, options, picture, framing, replan, sampled)  # and measured from the camera now fitted
    return SceneCamera(framing, picture, sized, kept_notes + notes)


def _fit(framing: Framing, resolution: tuple[int, int], notes: list[str],
         nearby: FloatArray | None = None) -> PictureCamera | None:
    """The camera fitted to ``framing`` (to a speck robot's neighbourhood among the boxes ``nearby``, with its
    note), None with no points."""
    if len(framing.points) == 0:
        return None
    try:
        picture = plan_picture_camera(framing.points, resolution, azimuth_deg=framing.azimuth_deg,
                                      elevation_deg=framing.elevation_deg)
    except RenderError:
        return None
    closer = robot_neighbourhood(np.zeros((0, 2, 3)) if nearby is None else nearby, framing.robot_points, picture)
    if closer is not None:
        picture, note = closer
        notes.append(note)
    return picture


def _measured(tracks: Sequence[DisplayTrack], options: DisplayOptions, picture: PictureCamera, framing: Framing,
              replan: Replan, every_frame: NDArray[np.int64]) -> list[DisplayTrack]:
    """The tracks with their pixel sizes measured at their :func:`sizing_boxes` on the framed frames (a topic not
    shown there: over the whole replay; else at the framing's box)."""
    boxes = sizing_boxes(tracks, framing.frame_numbers)
    missing = [t for t in tracks if t.topic not in boxes]
    if missing:
        boxes = {**sizing_boxes(missing, every_frame), **boxes}
    points = framing.points
    return measured_tracks(tracks, options, picture, boxes, np.stack([points.min(axis=0), points.max(axis=0)]),
                           replan)


def measured_tracks(tracks: Sequence[DisplayTrack], options: DisplayOptions, picture: PictureCamera,
                    boxes: Mapping[str, FloatArray], fallback_box: FloatArray, replan: Replan) -> list[DisplayTrack]:
    """The display ``tracks`` (planned with ``options``) with their pixel sizes measured from ``picture`` at their
    ``boxes`` (``fallback_box`` for a topic without one): resized, or planned anew by ``replan`` where the elements
    depend on the sizes (odometry trails)."""
    sized_options = measured_options(options, [t.topic for t in tracks], picture, boxes, fallback_box)
    again = [t.topic for t in tracks if needs_replanning(t)]
    replanned = {t.topic: t for t in replan(again, sized_options)} if again else {}
    return [replanned.get(t.topic) or resized_track(t, sized_options) for t in tracks]
