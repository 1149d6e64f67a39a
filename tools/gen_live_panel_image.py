"""Draw the add-on's ROS 2 panel (View3D > Sidebar > ROS 2) into a PNG for docs/live.md.

Usage: ``.venv/bin/python tools/gen_live_panel_image.py`` (writes docs/images/live_panel.png) or
``--output FILE --scale S --state default|connected``.

The bpy module has no window, so Blender cannot take a screenshot of its own UI here
(``bpy.ops.screen.screenshot`` has no screen to read). Instead the panel's real draw code
(``live_panel.draw_panel``) fills a recording layout, which is then drawn as Blender draws widgets: rounded boxes
with the ``gpu`` module into an offscreen buffer, text with ``blf`` in Blender's own UI font, colours from the
current theme (``preferences.themes[0]``), sizes in Blender's UI units. ``--state connected`` shows the Status box
with example values (a fixed example engine status and topic list, not a live robot). Icons are simple shapes
standing in for Blender's icon images, which Python cannot draw.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from types import SimpleNamespace
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
OUTPUT = ROOT / "docs" / "images" / "live_panel.png"

# Blender's UI metrics at a UI scale of 1 (pixels)
UNIT = 20  # one widget row
SPACE = 2  # between rows and between items of a row (none when aligned)
BOX_PAD = 6  # inside a box
PANEL_PAD = 8  # panel body margins
HEADER = 26  # panel header
TAB = 24  # the sidebar's category tabs
WIDTH = 330  # the panel
FONT_PX = 11
SUPERSAMPLE = 2  # drawn larger, then averaged down: smooth edges


# -- recording the layout --------------------------------------------------------------------------------------
@dataclass
class Item:
    """One widget: ``kind`` is ``label``, ``number``, ``menu``, ``text``, ``path`` or ``button``."""

    kind: str
    text: str = ""
    value: str = ""
    icon: str = ""


@dataclass
class Group:
    """A box, row or column of the layout and what it holds."""

    kind: str  # box, row, column
    align: bool = False
    children: list[Item | Group] = field(default_factory=list)

    # the part of Blender's UILayout that draw_panel uses
    def _add(self, kind: str, align: bool = False) -> Group:
        group = Group(kind, align)
        self.children.append(group)
        return group

    def box(self) -> Group:
        return self._add("box")

    def row(self, *, align: bool = False, **_: Any) -> Group:
        return self._add("row", align)

    def column(self, *, align: bool = False, **_: Any) -> Group:
        return self._add("column", align)

    def label(self, *, text: str = "", icon: str = "") -> None:
        self.children.append(Item("label", text, icon=icon))

    def prop(self, data: Any, name: str, **_: Any) -> None:
        prop = data.bl_rna.properties[name]
        value = getattr(data, name)
        if prop.type == "ENUM":
            shown = next((e.name for e in prop.enum_items if e.identifier == value), str(value))
            self.children.append(Item("menu", prop.name, shown))
        elif prop.type == "STRING":
            kind = "path" if prop.subtype in ("FILE_PATH", "DIR_PATH") else "text"
            self.children.append(Item(kind, prop.name, str(value)))
        else:
            self.children.append(Item("number", prop.name, str(value)))

    def operator(self, idname: str, *, text: str = "", icon: str = "") -> None:
        self.children.append(Item("button", text, icon=icon))

    def items(self) -> list[Item]:
        """Every widget, in drawing order."""
        return [leaf for child in self.children
                for leaf in (child.items() if isinstance(child, Group) else [child])]


def record_panel(settings: Any) -> Group:
    """The panel's layout for ``settings`` (a scene's ``apollo_live``), filled by the real ``draw_panel``."""
    from apollo_blender_core.addon.live_panel import draw_panel

    panel = Group("column")
    draw_panel(panel, settings)
    return panel


def rows(group: Group) -> int:
    """Widget rows of ``group`` (a row counts once, whatever it holds)."""
    if group.kind == "row":
        return 1
    return sum(rows(c) if isinstance(c, Group) else 1 for c in group.children)


def gap(group: Group) -> int:
    """Space between the children of ``group`` (boxes get a little more between their rows, as in Blender)."""
    return 0 if group.align else SPACE * 2 if group.kind == "box" else SPACE


def height(group: Group) -> int:
    """Height of ``group`` in UI pixels at scale 1."""
    if group.kind == "row":
        return UNIT
    parts = [height(c) if isinstance(c, Group) else UNIT for c in group.children]
    return sum(parts) + gap(group) * max(len(parts) - 1, 0) + (2 * BOX_PAD if group.kind == "box" else 0)


def panel_size(panel: Group) -> tuple[int, int]:
    """(width, height) of the whole picture in UI pixels at scale 1: the tab strip, header and body."""
    return WIDTH + TAB, HEADER + height(panel) + 2 * PANEL_PAD


# -- the example engine of the connected picture ---------------------------------------------------------------
class ExampleEngine:
    """A fixed status and topic list in the shape of ``LiveEngine.status()`` / ``.topics()`` (for the picture)."""

    def status(self) -> Any:
        return SimpleNamespace(messages_per_s=1061.0, latency_ms=3.1, dropped=0, recording=Path("live_session.mcap"))

    def topics(self) -> list[Any]:
        return [SimpleNamespace(topic=t, msgtype=m, rate_hz=r) for t, m, r in (
            ("/joint_states", "sensor_msgs/msg/JointState", 1000.0),
            ("/robot_description", "std_msgs/msg/String", 0.0),
            ("/tf", "tf2_msgs/msg/TFMessage", 30.0),
            ("/visualization_marker_array", "visualization_msgs/msg/MarkerArray", 30.0))]


EXAMPLE_LOG = ("live: connected to ROS domain 0 (localhost discovery)",
               "live: mirroring /joint_states [sensor_msgs/msg/JointState] qos reliable/volatile/1000",
               "live: recording to /home/me/live_session.mcap")


# -- drawing ---------------------------------------------------------------------------------------------------
class Painter:
    """Draws in UI pixels (origin top left) into the bound offscreen buffer of height ``height_px``."""

    def __init__(self, scale: float, height_px: int) -> None:
        import blf
        import gpu

        self.gpu, self.blf, self.s, self.h = gpu, blf, scale, height_px
        self.shader = gpu.shader.from_builtin("UNIFORM_COLOR")
        blf.size(0, FONT_PX * scale)
        self.cap = blf.dimensions(0, "H")[1] / scale

    def _xy(self, x: float, y: float) -> tuple[float, float]:
        return x * self.s, self.h - y * self.s

    def triangles(self, points: list[tuple[float, float]], color: Any) -> None:
        from gpu_extras.batch import batch_for_shader

        batch = batch_for_shader(self.shader, "TRIS", {"pos": [self._xy(x, y) for x, y in points]})
        self.shader.uniform_float("color", tuple(color)[:4] if len(color) == 4 else (*color, 1.0))
        self.gpu.state.blend_set("ALPHA")  # again: drawing text turns blending off
        batch.draw(self.shader)

    def polygon(self, outline: list[tuple[float, float]], color: Any) -> None:
        """A convex polygon (fan triangles)."""
        first = outline[0]
        self.triangles([p for a, b in pairwise(outline[1:]) for p in (first, a, b)], color)

    def rounded(self, x: float, y: float, w: float, h: float, r: float, inner: Any, outline: Any = None) -> None:
        """A rounded box as Blender's widgets: ``inner`` fill and a one pixel ``outline``."""
        if outline is not None:
            self.polygon(_rounded_outline(x, y, w, h, r), outline)
            inset = 1 / self.s * SUPERSAMPLE
            x, y, w, h, r = x + inset, y + inset, w - 2 * inset, h - 2 * inset, max(r - inset, 0)
        self.polygon(_rounded_outline(x, y, w, h, r), inner)

    def text(self, x: float, y_mid: float, text: str, color: Any, *, align: str = "left", width: float = 0) -> None:
        blf = self.blf
        shown = text
        if width:  # clip as Blender does, with an ellipsis
            while shown and blf.dimensions(0, shown)[0] / self.s > width:
                shown = shown[:-2] + "\u2026" if len(shown) > 2 else ""
        w = blf.dimensions(0, shown)[0] / self.s
        if align == "center":
            x -= w / 2
        elif align == "right":
            x -= w
        blf.color(0, *tuple(color)[:3], 1.0)
        px, py = self._xy(x, y_mid + self.cap / 2)
        blf.position(0, round(px), round(py), 0)
        blf.draw(0, shown)

    def text_down(self, x_mid: float, y_mid: float, text: str, color: Any) -> None:
        """Text reading downwards, centred on (x_mid, y_mid), as the sidebar's tabs show their category."""
        blf = self.blf
        blf.enable(0, blf.ROTATION)
        blf.rotation(0, -math.pi / 2)
        blf.color(0, *tuple(color)[:3], 1.0)
        px, py = self._xy(x_mid - self.cap / 2, y_mid - blf.dimensions(0, text)[0] / self.s / 2)
        blf.position(0, round(px), round(py), 0)
        blf.draw(0, text)
        blf.disable(0, blf.ROTATION)

    def icon(self, name: str, x: float, y: float, color: Any) -> None:
        """A 16 x 16 icon at (x, y) (top left): simple shapes for the icons the panel uses."""
        c = (x + 8, y + 8)
        if name == "PLAY":
            self.polygon([(x + 4, y + 3), (x + 13, y + 8), (x + 4, y + 13)], color)
        elif name == "PAUSE":
            for left in (x + 4, x + 9.5):
                self.polygon([(left, y + 3), (left + 2.5, y + 3), (left + 2.5, y + 13), (left, y + 13)], color)
        elif name == "REC":
            self.polygon(_circle(c, 5), (0.89, 0.25, 0.25, 1.0))
        elif name == "SNAP_FACE":
            self.polygon([(x + 3, y + 3), (x + 13, y + 3), (x + 13, y + 13), (x + 3, y + 13)], color)
        elif name == "ERROR":
            self.polygon([(x + 8, y + 2), (x + 15, y + 14), (x + 1, y + 14)], (0.93, 0.66, 0.16, 1.0))
            self.polygon([(x + 7.2, y + 6), (x + 8.8, y + 6), (x + 8.5, y + 10.5), (x + 7.5, y + 10.5)],
                         (0.1, 0.1, 0.1, 1.0))
            self.polygon(_circle((x + 8, y + 12.3), 0.9), (0.1, 0.1, 0.1, 1.0))
        elif name == "FILE_FOLDER":
            self.polygon([(x + 2, y + 4), (x + 7, y + 4), (x + 8, y + 5.5), (x + 2, y + 5.5)], color)
            self.polygon([(x + 2, y + 5.5), (x + 14, y + 5.5), (x + 14, y + 13), (x + 2, y + 13)], color)
        elif name == "DOWN":
            self.polygon([(x + 4, y + 6), (x + 12, y + 6), (x + 8, y + 11)], color)
        elif name == "GRIP":
            for dx in (0, 4):
                for dy in (0, 4, 8):
                    self.polygon(_circle((x + 6 + dx, y + 4 + dy), 0.9), color)


def _rounded_outline(x: float, y: float, w: float, h: float, r: float, steps: int = 6) -> list[tuple[float, float]]:
    r = min(r, w / 2, h / 2)
    points = []
    for cx, cy, start in ((x + w - r, y + r, -90), (x + w - r, y + h - r, 0), (x + r, y + h - r, 90),
                          (x + r, y + r, 180)):
        for k in range(steps + 1):
            a = math.radians(start + 90 * k / steps)
            points.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    return points


def _circle(center: tuple[float, float], r: float, steps: int = 24) -> list[tuple[float, float]]:
    return [(center[0] + r * math.cos(2 * math.pi * k / steps), center[1] + r * math.sin(2 * math.pi * k / steps))
            for k in range(steps)]


class PanelDrawing:
    """Draws a recorded panel with the theme's colours."""

    def __init__(self, painter: Painter, theme: Any) -> None:
        self.p, self.ui = painter, theme.user_interface
        self.radius = self.ui.wcol_tool.roundness * UNIT / 2
        if hasattr(self.ui, "panel_back"):  # Blender 5.0: one panel theme for every editor
            self.panel_colours = {name: getattr(self.ui, f"panel_{name}")
                                  for name in ("back", "outline", "header", "title")}
        else:  # Blender 4.x: each editor's own panel colours
            space = theme.view_3d.space
            self.panel_colours = {"back": space.panelcolors.back, "outline": (1.0, 1.0, 1.0, 0.07),
                                  "header": space.panelcolors.header, "title": space.title}

    def widget(self, item: Item, x: float, y: float, w: float) -> None:
        ui, p, r = self.ui, self.p, self.radius
        mid = y + UNIT / 2
        if item.kind == "label":
            left = x
            if item.icon:
                p.icon(item.icon, x, y + 2, ui.wcol_regular.text)
                left += 18
            p.text(left + 2, mid, item.text, ui.wcol_regular.text, width=w - (left - x) - 4)
        elif item.kind == "number":
            p.rounded(x, y, w, UNIT, r, ui.wcol_num.inner, ui.wcol_num.outline)
            p.text(x + 8, mid, item.text, ui.wcol_num.text)
            p.text(x + w - 8, mid, item.value, ui.wcol_num.text, align="right")
        elif item.kind == "button":
            p.rounded(x, y, w, UNIT, r, ui.wcol_tool.inner, ui.wcol_tool.outline)
            text_w = p.blf.dimensions(0, item.text)[0] / p.s
            left = x + w / 2 - (text_w + (18 if item.icon else 0)) / 2
            if item.icon:
                p.icon(item.icon, left, y + 2, ui.wcol_tool.text)
                left += 18
            p.text(left, mid, item.text, ui.wcol_tool.text)
        else:  # a property with its name on the left, as Blender lays out menus and text fields
            split = round(w * 0.4)
            p.text(x + 2, mid, item.text, ui.wcol_regular.text, width=split - 6)
            fx, fw = x + split, w - split
            colors = ui.wcol_menu if item.kind == "menu" else ui.wcol_text
            if item.kind == "path":
                fw -= UNIT + SPACE
                p.rounded(fx + fw + SPACE, y, UNIT, UNIT, r, ui.wcol_tool.inner, ui.wcol_tool.outline)
                p.icon("FILE_FOLDER", fx + fw + SPACE + 2, y + 2, ui.wcol_tool.text)
            p.rounded(fx, y, fw, UNIT, r, colors.inner, colors.outline)
            p.text(fx + 7, mid, item.value, colors.text, width=fw - (28 if item.kind == "menu" else 12))
            if item.kind == "menu":
                p.icon("DOWN", fx + fw - 19, y + 2, colors.text)

    def group(self, group: Group, x: float, y: float, w: float) -> float:
        """Draw ``group`` at (x, y) with width ``w``; returns its height."""
        h = height(group)
        if group.kind == "box":
            self.p.rounded(x, y, w, h, self.ui.wcol_box.roundness * UNIT / 2, self.ui.wcol_box.inner,
                           self.ui.wcol_box.outline)
            x, y, w = x + BOX_PAD, y + BOX_PAD, w - 2 * BOX_PAD
        space = gap(group)
        if group.kind == "row":
            each = (w - space * (len(group.children) - 1)) / max(len(group.children), 1)
            for i, child in enumerate(group.children):
                self.place(child, x + i * (each + space), y, each)
            return h
        for child in group.children:
            y += self.place(child, x, y, w) + space
        return h

    def place(self, child: Item | Group, x: float, y: float, w: float) -> float:
        if isinstance(child, Group):
            return self.group(child, x, y, w)
        self.widget(child, x, y, w)
        return UNIT

    def panel(self, panel: Group, title: str, category: str) -> None:
        ui, p, colours = self.ui, self.p, self.panel_colours
        width, total = panel_size(panel)
        p.polygon([(WIDTH, 0), (width, 0), (width, total), (WIDTH, total)], ui.wcol_tab.inner)
        p.rounded(WIDTH + 2, 4, TAB - 4, 60, 3, ui.wcol_tab.inner_sel, ui.wcol_tab.outline)
        p.text_down(WIDTH + TAB / 2, 34, category, ui.wcol_tab.text_sel)
        p.rounded(2, 2, WIDTH - 4, total - 4, ui.panel_roundness * 8, colours["back"], colours["outline"])
        p.rounded(2, 2, WIDTH - 4, HEADER, ui.panel_roundness * 8, colours["header"])
        p.polygon([(2, HEADER - 8), (WIDTH - 2, HEADER - 8), (WIDTH - 2, HEADER + 2), (2, HEADER + 2)],
                  colours["header"])  # square lower corners: the body follows
        p.icon("DOWN", 8, (HEADER - 16) / 2 + 2, colours["title"])
        p.text(28, HEADER / 2 + 2, title, colours["title"])
        p.icon("GRIP", WIDTH - 26, (HEADER - 16) / 2 + 2, (*tuple(colours["title"])[:3], 0.4))
        self.group(panel, PANEL_PAD, HEADER + PANEL_PAD, WIDTH - 2 * PANEL_PAD)


def init_gpu() -> None:
    """Start Blender's GPU context in background mode (the ``gpu`` module refuses to draw before it exists):
    rendering one tiny Workbench frame creates it."""
    import tempfile

    import bpy

    scene = bpy.data.scenes.new("gpu init")
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x = scene.render.resolution_y = 4
    camera = bpy.data.objects.new("gpu init", bpy.data.cameras.new("gpu init"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    with tempfile.TemporaryDirectory() as folder:
        scene.render.filepath = str(Path(folder) / "init.png")
        bpy.ops.render.render(write_still=True, scene=scene.name)
    bpy.data.objects.remove(camera)
    bpy.data.scenes.remove(scene)


def draw_png(panel: Group, output: Path, scale: float, *, title: str, category: str) -> tuple[int, int]:
    """Draw ``panel`` and write it to ``output``; returns the PNG's (width, height) in pixels."""
    import bpy
    import gpu
    import numpy as np
    from mathutils import Matrix

    width, total = panel_size(panel)
    out_w, out_h = round(width * scale), round(total * scale)
    big = SUPERSAMPLE * scale
    w, h = out_w * SUPERSAMPLE, out_h * SUPERSAMPLE
    offscreen = gpu.types.GPUOffScreen(w, h)
    try:
        with offscreen.bind():
            framebuffer = gpu.state.active_framebuffer_get()
            framebuffer.clear(color=(*bpy.context.preferences.themes[0].view_3d.space.gradients.high_gradient, 1.0))
            with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
                gpu.matrix.load_matrix(Matrix.Identity(4))
                gpu.matrix.load_projection_matrix(Matrix(((2 / w, 0, 0, -1), (0, 2 / h, 0, -1), (0, 0, 1, 0),
                                                          (0, 0, 0, 1))))
                PanelDrawing(Painter(big, h), bpy.context.preferences.themes[0]).panel(panel, title, category)
            flat = gpu.types.Buffer("FLOAT", w * h * 4)  # a flat buffer: numpy reads it without copying
            framebuffer.read_color(0, 0, w, h, 4, 0, "FLOAT", data=flat)
            pixels = np.asarray(flat, dtype=np.float32)
    finally:
        offscreen.free()
    pixels = pixels.reshape(out_h, SUPERSAMPLE, out_w, SUPERSAMPLE, 4).mean(axis=(1, 3))
    pixels[..., 3] = 1.0
    image = bpy.data.images.new("live panel", out_w, out_h)
    try:
        image.pixels.foreach_set(pixels.ravel())
        output.parent.mkdir(parents=True, exist_ok=True)
        image.filepath_raw = str(output)
        image.file_format = "PNG"
        image.save()
    finally:
        bpy.data.images.remove(image)
    return out_w, out_h


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=Path, default=OUTPUT, help=f"the PNG (default: {OUTPUT.relative_to(ROOT)})")
    parser.add_argument("--scale", type=float, default=2.0, help="pixels per UI pixel (default 2: a HiDPI screen)")
    parser.add_argument("--state", choices=("connected", "default"), default="connected",
                        help="connected: the Status box with example values; default: not connected (default: "
                             "connected)")
    args = parser.parse_args(argv)

    import bpy

    from apollo_blender_core import addon
    from apollo_blender_core.addon import live_panel

    bpy.ops.wm.read_factory_settings(use_empty=True)
    addon.register()
    try:
        settings = bpy.context.scene.apollo_live
        if args.state == "connected":
            settings.package_paths = "ur_description=~/ros2_ws/src/ur_description"
            live_panel.session.engine, live_panel.session.messages = ExampleEngine(), list(EXAMPLE_LOG)
        panel = record_panel(settings)
        init_gpu()
        panel_class = bpy.types.APOLLO_PT_live
        size = draw_png(panel, args.output, args.scale, title=panel_class.bl_label,
                        category=panel_class.bl_category)
    finally:
        live_panel.session.engine, live_panel.session.messages = None, []
        addon.unregister()
    print(f"{args.output}: {size[0]} x {size[1]} px, {rows(panel)} rows")
    return 0


if __name__ == "__main__":
    sys.exit(main())
