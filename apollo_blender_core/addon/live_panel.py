"""The add-on's ROS 2 panel (View3D > Sidebar > ROS 2): connect to a running robot, watch it live, record it.

The engine comes from the ``apollo_blender.live`` entry point (the ROS side of the installed apollo_blender; the
core never imports it by name), loaded when Connect is pressed, after the configured ROS Python path (a ROS 2
environment's ``site-packages``) is added to ``sys.path``. Without rclpy the panel registers all the same and says
how to install it. A ``bpy.app.timers`` callback (:func:`tick`) steps the engine and applies each frame with
:class:`~apollo_blender_core.blender.live.LiveView`; Stop keys the recorded span into the scene as a replay of the
session file would. bpy is imported only by :func:`register` and the classes it builds.
"""

# No ``from __future__ import annotations``: Blender reads operator properties from evaluated class annotations.
import sys
from pathlib import Path
from typing import Any, ClassVar

ENTRY_POINTS = "apollo_blender.live"
TICK_S = 1.0 / 60.0
INSTALL_HINT = ("rclpy not found. Install the ROS 2 Kilted wheels into Blender's Python "
                "(python -m pip install -r requirements/ros.txt) or set ROS Python path to a ROS 2 "
                "environment's site-packages (docs/live.md)")
CONNECT, DISCONNECT, RECORD, STOP = ("apollo.live_connect", "apollo.live_disconnect", "apollo.live_record",
                                     "apollo.live_stop")


class LiveSession:
    """The engine and view of this Blender session (one at a time)."""

    def __init__(self) -> None:
        self.engine: Any = None
        self.view: Any = None
        self.error = ""
        self.messages: list[str] = []

    def log(self, line: str) -> None:
        self.messages = [*self.messages[-4:], line]


session = LiveSession()


def load_engine_module(ros_python_path: str = "") -> Any:
    """The live engine module of the ROS side, found through the ``apollo_blender.live`` entry point.

    Raises:
        ImportError: no such entry point, or rclpy (or the ROS side) cannot be imported.
    """
    from importlib.metadata import entry_points

    for folder in reversed([p for p in ros_python_path.replace(";", ":").split(":") if p.strip()]):
        path = str(Path(folder.strip()).expanduser())
        if path not in sys.path:
            sys.path.insert(0, path)
    found = list(entry_points(group=ENTRY_POINTS))
    if not found:
        raise ImportError("the ROS side of apollo_blender (apollo_blender_ros) is not installed in this Python")
    return found[0].load()


def tick() -> float | None:
    """One step: take what arrived, show it. The timer runs it every :data:`TICK_S` while connected."""
    import bpy

    if session.engine is None:
        return None
    try:
        session.view.apply(session.engine.step(camera=session.view.picture_camera()), evaluate=False)
    except Exception as exc:  # the timer must not die silently: say why and stop
        session.error = f"live view stopped: {exc}"
        _disconnect()
        return None
    for window in getattr(bpy.context.window_manager, "windows", []):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()
    return TICK_S


def _disconnect() -> None:
    import bpy

    if bpy.app.timers.is_registered(tick):
        bpy.app.timers.unregister(tick)
    if session.engine is not None:
        session.engine.close()
    session.engine = None


def draw_panel(layout: Any, settings: Any) -> None:
    """The panel's contents (also what docs/live.md lists, through :func:`layout_listing`)."""
    engine = session.engine
    box = layout.box()
    box.label(text="Connection")
    box.prop(settings, "domain_id")
    box.prop(settings, "discovery_range")
    box.prop(settings, "topics")
    box.prop(settings, "package_paths")
    box.prop(settings, "style")
    box.prop(settings, "ros_python_path")
    row = box.row()
    row.operator(CONNECT, text="Connect", icon="PLAY")
    row.operator(DISCONNECT, text="Disconnect", icon="PAUSE")
    if session.error:
        for line in _wrap(session.error):
            box.label(text=line, icon="ERROR")
    box = layout.box()
    box.label(text="Record")
    box.prop(settings, "record_path")
    row = box.row()
    row.operator(RECORD, text="Record", icon="REC")
    row.operator(STOP, text="Stop", icon="SNAP_FACE")
    box = layout.box()
    box.label(text="Status")
    if engine is None:
        box.label(text="not connected")
        return
    status = engine.status()
    latency = "-" if status.latency_ms is None else f"{status.latency_ms:.1f} ms"
    box.label(text=f"{status.messages_per_s:.0f} msg/s, latency {latency}, dropped {status.dropped}")
    if status.recording is not None:
        box.label(text=f"recording {status.recording.name}", icon="REC")
    column = box.column(align=True)
    for topic in engine.topics():
        column.label(text=f"{topic.topic}  {topic.msgtype.rsplit('/', 1)[-1]}  {topic.rate_hz:.0f} Hz")
    for line in session.messages[-3:]:
        box.label(text=line[:80])


def _wrap(text: str, width: int = 48) -> list[str]:
    lines, current = [], ""
    for word in text.split():
        if current and len(current) + 1 + len(word) > width:
            lines.append(current)
            current = word
        else:
            current = f"{current} {word}".strip()
    return [*lines, current] if current else lines


_classes: tuple[Any, ...] = ()


def _make_classes() -> tuple[Any, ...]:
    import bpy
    from bpy.props import EnumProperty, IntProperty, StringProperty

    class APOLLO_PG_live(bpy.types.PropertyGroup):  # noqa: N801 (Blender naming)
        domain_id: IntProperty(name="Domain ID", default=0, min=0, max=232,
                               description="ROS_DOMAIN_ID of the robot")  # type: ignore
        discovery_range: EnumProperty(name="Discovery", default="localhost", items=[
            ("localhost", "Localhost", "Only this machine"), ("subnet", "Subnet", "The local network"),
            ("system_default", "System default", "What the middleware does by default"),
            ("off", "Off", "No discovery")])  # type: ignore
        topics: StringProperty(name="Topics", default="",
                               description="Topics to mirror, separated by commas (empty: description, "
                                           "/joint_states, markers, TF)")  # type: ignore
        package_paths: StringProperty(name="Package paths", default="",
                                      description="pkg=folder; other=folder2 for package:// meshes")  # type: ignore
        style: StringProperty(name="Style file", default="", subtype="FILE_PATH",
                              description="YAML of per-topic display colours, colour maps, sizes, decay and "
                                          "visibility (as replay --style)")  # type: ignore
        ros_python_path: StringProperty(name="ROS Python path", default="", subtype="DIR_PATH",
                                        description="site-packages of a ROS 2 environment, if rclpy is not "
                                                    "installed in Blender's Python")  # type: ignore
        record_path: StringProperty(name="Session file", default="//live_session.mcap",
                                    subtype="FILE_PATH")  # type: ignore

    class APOLLO_OT_live_connect(bpy.types.Operator):  # noqa: N801
        """Connect to the ROS 2 graph and show the robot live"""

        bl_idname = CONNECT
        bl_label = "Connect"

        def execute(self, context: Any) -> set[str]:
            from apollo_blender_core.blender.live import LiveView
            from apollo_blender_core.cli.options import topic_names
            from apollo_blender_core.errors import ApolloBlenderError
            from apollo_blender_core.model.urdf import package_paths_from_text

            settings = context.scene.apollo_live
            session.error = ""
            if session.engine is not None:
                return {"FINISHED"}
            try:
                from apollo_blender_core.planning.displays import DisplayOptions
                from apollo_blender_core.planning.displays.style import with_style

                style = bpy.path.abspath(settings.style) if settings.style else None
                display_options = with_style(DisplayOptions(), style)
                module = load_engine_module(settings.ros_python_path)
                engine = module.LiveEngine(module.LiveSettings(
                    domain_id=settings.domain_id, discovery_range=settings.discovery_range,
                    topics=tuple(topic_names(settings.topics)),
                    package_paths=package_paths_from_text(settings.package_paths),
                    display_options=display_options),
                    log=session.log)
                engine.connect()
            except ImportError as exc:
                session.error = f"{INSTALL_HINT} ({exc})"
                self.report({"ERROR"}, session.error)
                return {"CANCELLED"}
            except ApolloBlenderError as exc:
                session.error = str(exc)
                self.report({"ERROR"}, session.error)
                return {"CANCELLED"}
            session.engine, session.view = engine, LiveView(scene=context.scene)
            bpy.app.timers.register(tick, first_interval=TICK_S)
            return {"FINISHED"}

    class APOLLO_OT_live_disconnect(bpy.types.Operator):  # noqa: N801
        """Leave the ROS 2 graph (a recording in progress is finished first)"""

        bl_idname = DISCONNECT
        bl_label = "Disconnect"

        def execute(self, context: Any) -> set[str]:
            if session.engine is not None and session.engine.recording is not None:
                bpy.ops.apollo.live_stop()
            _disconnect()
            return {"FINISHED"}

    class APOLLO_OT_live_record(bpy.types.Operator):  # noqa: N801
        """Record every message into a session file, as the recorder does"""

        bl_idname = RECORD
        bl_label = "Record"

        @classmethod
        def poll(cls, context: Any) -> bool:
            return session.engine is not None and session.engine.recording is None

        def execute(self, context: Any) -> set[str]:
            from apollo_blender_core.errors import ApolloBlenderError

            path = bpy.path.abspath(context.scene.apollo_live.record_path)
            try:
                session.engine.start_recording(path)
            except ApolloBlenderError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            return {"FINISHED"}

    class APOLLO_OT_live_stop(bpy.types.Operator):  # noqa: N801
        """Finish the recording and key it into the scene, as a replay of the session file would"""

        bl_idname = STOP
        bl_label = "Stop"

        @classmethod
        def poll(cls, context: Any) -> bool:
            return session.engine is not None and session.engine.recording is not None

        def execute(self, context: Any) -> set[str]:
            from apollo_blender_core.errors import ApolloBlenderError
            from apollo_blender_core.replay import replay_to_scene

            try:
                path = session.engine.stop_recording()
                result = replay_to_scene(path, new_file=False, package_paths=session.engine.settings.package_paths)
            except ApolloBlenderError as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            self.report({"INFO"}, result.summary().splitlines()[0])
            return {"FINISHED"}

    class APOLLO_PT_live(bpy.types.Panel):  # noqa: N801
        """Live view of a running ROS 2 robot"""

        bl_label = "ROS 2 Live"
        bl_idname = "APOLLO_PT_live"
        bl_space_type = "VIEW_3D"
        bl_region_type = "UI"
        bl_category = "ROS 2"
        bl_options: ClassVar[set[str]] = set()

        def draw(self, context: Any) -> None:
            draw_panel(self.layout, context.scene.apollo_live)

    return (APOLLO_PG_live, APOLLO_OT_live_connect, APOLLO_OT_live_disconnect, APOLLO_OT_live_record,
            APOLLO_OT_live_stop, APOLLO_PT_live)


def register() -> None:
    import bpy

    global _classes
    _classes = _classes or _make_classes()
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.apollo_live = bpy.props.PointerProperty(type=_classes[0])


def unregister() -> None:
    import bpy

    _disconnect()
    del bpy.types.Scene.apollo_live
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)


class _TextLayout:
    """Records what :func:`draw_panel` puts into a layout, as indented text (for docs/live.md)."""

    def __init__(self, lines: list[str], depth: int = 0) -> None:
        self.lines, self.depth = lines, depth

    def _add(self, text: str) -> None:
        self.lines.append("  " * self.depth + text)

    def box(self) -> "_TextLayout":
        self._add("+ box")
        return _TextLayout(self.lines, self.depth + 1)

    def row(self, **_: Any) -> "_TextLayout":
        return _TextLayout(self.lines, self.depth)

    column = row

    def label(self, *, text: str = "", icon: str = "") -> None:
        self._add(f"{text}" + (f"  ({icon})" if icon else ""))

    def prop(self, data: Any, name: str, **_: Any) -> None:
        prop = data.bl_rna.properties[name]
        value = getattr(data, name)
        self._add(f"{prop.name}: [{value}]")

    def operator(self, idname: str, *, text: str = "", icon: str = "") -> None:
        self._add(f"[ {text} ]  ({idname})")


def layout_listing(settings: Any) -> list[str]:
    """The panel's layout for ``settings`` (a scene's ``apollo_live``) as text lines, drawn by the real
    :func:`draw_panel`."""
    lines = ["ROS 2 Live  (View3D > Sidebar > ROS 2)"]
    draw_panel(_TextLayout(lines, 1), settings)
    return lines
