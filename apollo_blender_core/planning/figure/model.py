"""What a figure is, as plain data: its options, the robot copies (ghosts) at chosen instants, the trails, the
cameras, the panels and the page they are laid out on.

Times are seconds from the start of the replay span (the origin of ``replay --start``), each snapped to the replay
frame nearest it: a ghost shows exactly the pose, and the world displays, of that frame. Poses are in the replay's
fixed frame. Colours are linear RGBA.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from apollo_blender_core.planning.scene_geometry import CameraPlacement

FloatArray = NDArray[np.float64]

DEFAULT_GHOSTS = 6
VIEWS = ("iso", "front", "side", "top")
"""Named views: ``iso`` perspective from the front right above (+x, -y, on the cube's diagonal), ``front`` /
``side`` / ``top`` orthographic along the fixed frame's -x, +y and -z axes (looking at the robot's front, its right
side, down on it)."""
PAPER_COLUMN_IN = 3.5
PAPER_PAGE_IN = 7.0
DEFAULT_DPI = 300


@dataclass(frozen=True)
class FigureOptions:
    """What to draw (the ``figure`` command's options; None: the default).

    Attributes:
        ghosts: robot copies evenly spaced over ``from_s`` .. ``to_s`` (the whole run by default).
        at_s: the ghosts' instants instead of ``ghosts``.
        gradient: the ghosts' colours from the first to the last instant (sRGB hex, ``#rrggbb`` or ``#rgb``); None:
            the paper's blue-to-orange.
        fade: older copies more transparent, in the robot's own colours, instead of the gradient.
        ghost_links: a regular expression; only links whose names match are ghosted, the rest drawn once (at the
            last instant).
        trails: links or TF frames whose origin's path is drawn; None: the tool (the base, for mobile robots).
        strip_s: one panel per instant instead of ghosts, in ``columns`` columns (None: one row).
        labels: a caption per strip panel.
        views: names of :data:`VIEWS`: the figure from each of these cameras, one panel each.
        width_in, dpi: the page's width in inches and resolution.
        legend: time colour bars (trails, gradient) and the displays' colour bars.
    """

    ghosts: int = DEFAULT_GHOSTS
    from_s: float | None = None
    to_s: float | None = None
    at_s: tuple[float, ...] | None = None
    gradient: tuple[str, str] | None = None
    fade: bool = False
    ghost_links: str | None = None
    trails: tuple[str, ...] | None = None
    strip_s: tuple[float, ...] | None = None
    columns: int | None = None
    labels: tuple[str, ...] = ()
    views: tuple[str, ...] = ()
    width_in: float = PAPER_COLUMN_IN
    dpi: int = DEFAULT_DPI
    legend: bool = True


@dataclass(frozen=True)
class Ghost:
    """One copy of one robot at one instant.

    Attributes:
        robot: index of the robot in the replay plan (``replay.robots``); ``name`` its name (``apollo_robot``).
        time_s: the instant it shows (``apollo_time_s`` on each of its objects).
        frame: the Blender frame of that instant (its displays are those of this frame).
        links: the links it draws; ``T_world_link (len(links), 4, 4)`` their poses (forward kinematics).
        color: (4,) the colour its meshes get; None keeps the robot's own materials.
        alpha: its opacity (1: solid).
        panels: indices of the panels that show it.
    """

    robot: int
    name: str
    time_s: float
    frame: int
    links: tuple[str, ...]
    T_world_link: FloatArray
    color: FloatArray | None
    alpha: float
    panels: tuple[int, ...]


@dataclass(frozen=True)
class FigureCamera:
    """A camera of the figure: ``name`` (a view name, or ``figure`` for the one shared by ghosts and strips),
    where it stands and whether it is orthographic (then ``placement.ortho_scale`` is its width in metres)."""

    name: str
    placement: CameraPlacement
    orthographic: bool
    lens_mm: float
    resolution: tuple[int, int]


@dataclass(frozen=True)
class Panel:
    """One rendered picture of the page: the scene at ``frame`` through camera ``camera`` showing the ghosts that
    list it; ``label`` its heading (``t = 2.0 s``, a view's name, or empty) and ``caption`` the user's text."""

    frame: int
    time_s: float
    camera: str
    label: str = ""
    caption: str = ""


@dataclass(frozen=True)
class LegendBar:
    """A colour bar on the page: ``title`` (``time, s``), the values at its ends and ``colors (n, 4)`` linear RGBA
    sampled evenly from ``low`` to ``high``."""

    title: str
    low: float
    high: float
    colors: FloatArray


@dataclass(frozen=True)
class PageLayout:
    """Where the panels, their labels and the legend go on the page, in pixels from the top-left corner.

    Attributes:
        size_px: ``(width, height)`` of the page; ``dpi`` its resolution (the PDF's size is ``size_px / dpi``
            inches).
        panel_px: ``(width, height)`` every panel renders at.
        columns, rows: the grid.
        panel_origins: the top-left corner of each panel.
        label_origins: where each panel's label and caption line starts (below its panel).
        legend_box: ``(x, y, width, height)`` of the legend's strip (None: no legend).
        font_px: the text height.
        margin_px, gutter_px: the space left and right of the grid, and between neighbouring panels (and rows):
            ``size_px[0] == columns * panel_px[0] + 2 * margin_px + (columns - 1) * gutter_px``.
        label_lines: lines of text under each panel (0: none).
        legend_rows: colour bars in the legend strip, one a row.
    """

    size_px: tuple[int, int]
    dpi: int
    panel_px: tuple[int, int]
    columns: int
    rows: int
    panel_origins: tuple[tuple[int, int], ...]
    label_origins: tuple[tuple[int, int], ...]
    legend_box: tuple[int, int, int, int] | None
    font_px: int
    margin_px: int = 0
    gutter_px: int = 0
    label_lines: int = 0
    legend_rows: int = 0


@dataclass(frozen=True)
class FigurePlan:
    """A figure ready to apply in Blender, render panel by panel, and lay out.

    Attributes:
        kind: ``ghosts``, ``strip`` or ``views``.
        ghosts: every robot copy (the animated robot is hidden in the figure).
        trails: names of the replay's trail tracks drawn (``apollo_trail`` on their objects).
        cameras, panels, layout: what each panel renders and where it goes.
        legend: the colour bars the page shows.
        notes: choices made for the user, to print.
        hidden_displays: display topics the figure leaves out (their ``displays/<topic>`` collections hidden).
    """

    kind: str
    ghosts: tuple[Ghost, ...]
    trails: tuple[str, ...]
    cameras: tuple[FigureCamera, ...]
    panels: tuple[Panel, ...]
    layout: PageLayout
    legend: tuple[LegendBar, ...] = ()
    notes: tuple[str, ...] = field(default_factory=tuple)
    hidden_displays: tuple[str, ...] = ()
