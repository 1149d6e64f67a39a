"""apollo_blender as a Blender extension (4.2+): File > Import > "ROS session / rosbag" and "URDF robot".

In the built extension (``apollo-blender addon build``) apollo_blender_core and its dependencies come as wheels that
Blender installs; from a source checkout the installed package is used. The operators are thin:
they call :func:`apollo_blender_core.replay.replay_to_scene` (plan the scene from the file, then apply the plan)
and ``ChainBlender.spawn``. bpy is imported only by :func:`register`, so walking the package tree (as the purity
check does) never loads Blender.
"""

# No ``from __future__ import annotations`` here: Blender reads operator properties from real (evaluated)
# class annotations, and the property types are local to _make_classes.
from pathlib import Path
from typing import Any, ClassVar


def parse_package_paths(text: str) -> dict[str, Path]:
    """``"pkg=dir; other=dir2"`` -> {pkg: Path(dir), ...}: a package path field read as ``--package-path`` reads
    each entry (``;``, commas or new lines between entries)."""
    from apollo_blender_core.model.urdf import package_paths_from_text

    return package_paths_from_text(text)


def _bag_path(filepath: str) -> Path:
    """The selected file, or its folder when it is part of a ROS 2 bag folder (metadata.yaml, .db3, split .mcap)."""
    path = Path(filepath)
    if path.is_file() and (path.name == "metadata.yaml" or (path.parent / "metadata.yaml").is_file()):
        return path.parent
    return path


ROS_SESSION_OPERATOR = "import_scene.apollo_ros_session"
URDF_OPERATOR = "import_scene.apollo_urdf"
_classes: tuple[Any, ...] = ()


def _make_classes() -> tuple[Any, ...]:
    """The operator classes (built on first registration: they need bpy)."""
    import bpy
    from bpy.props import BoolProperty, EnumProperty, FloatProperty, StringProperty
    from bpy_extras.io_utils import ImportHelper

    class APOLLO_OT_import_ros_session(bpy.types.Operator, ImportHelper):  # noqa: N801 (Blender naming)
        """Replay a ROS session or rosbag: the robot keyed per frame, its base from TF, every marker"""

        bl_idname = ROS_SESSION_OPERATOR
        bl_label = "Import ROS session / rosbag"
        bl_options: ClassVar[set[str]] = {"REGISTER", "UNDO"}

        filter_glob: StringProperty(default="*.mcap;*.bag;*.db3;metadata.yaml", options={"HIDDEN"})  # type: ignore
        fps: FloatProperty(name="FPS", default=30.0, min=0.1, description="Scene frames per second")  # type: ignore
        speed: FloatProperty(name="Speed", default=1.0, min=0.001, description="0.5 = slow motion")  # type: ignore
        start: FloatProperty(name="Start (s)", default=0.0, min=0.0, description="Seconds from the start")  # type: ignore
        end: FloatProperty(name="End (s)", default=0.0, min=0.0, description="0: to the end")  # type: ignore
        fixed_frame: StringProperty(name="Fixed frame", default="", description="Empty: the TF root")  # type: ignore
        urdf: StringProperty(name="URDF", default="", subtype="FILE_PATH",
                             description="Robot URDF/xacro when the bag has no robot_description")  # type: ignore
        package_paths: StringProperty(name="Package paths", default="",
                                      description="pkg=folder; other=folder2 for package:// URIs")  # type: ignore
        hulls: BoolProperty(name="Convex hulls", default=False)  # type: ignore
        decomposition: BoolProperty(name="Convex decompositions", default=False)  # type: ignore
        style: StringProperty(name="Style file", default="", subtype="FILE_PATH",
                              description="YAML of per-topic display colours, colour maps, sizes, decay and "
                                          "visibility (as replay --style)")  # type: ignore
        camera: BoolProperty(name="Frame a camera", default=True)  # type: ignore
        look: EnumProperty(name="Look", items=[("studio", "Studio", "Lights and a ground plane"),
                                               ("none", "None", "Leave lights and world alone")],
                           default="studio")  # type: ignore

        def execute(self, context: Any) -> set[str]:
            from apollo_blender_core.errors import ApolloBlenderError
            from apollo_blender_core.planning.displays import DisplayOptions
            from apollo_blender_core.planning.displays.style import with_style
            from apollo_blender_core.planning.replay_plan import ReplayOptions
            from apollo_blender_core.replay import replay_to_scene

            try:
                options = ReplayOptions(fps=self.fps, speed=self.speed, start_s=self.start or None,
                                        end_s=self.end or None, fixed_frame=self.fixed_frame or None)
                display_options = with_style(DisplayOptions(), bpy.path.abspath(self.style) if self.style else None)
                result = replay_to_scene(_bag_path(self.filepath), options, urdf=self.urdf or None,
                                         package_paths=parse_package_paths(self.package_paths), hulls=self.hulls,
                                         decomposition=self.decomposition, camera="auto" if self.camera else "none",
                                         look=self.look, display_options=display_options, new_file=False)
            except (ApolloBlenderError, OSError) as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            for problem in result.problems[:10]:
                self.report({"WARNING"}, problem)
            self.report({"INFO"}, result.summary().splitlines()[0])
            return {"FINISHED"}


    class APOLLO_OT_import_urdf(bpy.types.Operator, ImportHelper):  # noqa: N801 (Blender naming)
        """Spawn a URDF/xacro robot (or a URDD robot folder) at its zero pose"""

        bl_idname = URDF_OPERATOR
        bl_label = "Import URDF robot"
        bl_options: ClassVar[set[str]] = {"REGISTER", "UNDO"}

        filter_glob: StringProperty(default="*.urdf;*.xacro;*.xml", options={"HIDDEN"})  # type: ignore
        package_paths: StringProperty(name="Package paths", default="",
                                      description="pkg=folder; other=folder2 for package:// URIs")  # type: ignore

        def execute(self, context: Any) -> set[str]:
            from apollo_blender_core.blender.robot_objects import ChainBlender
            from apollo_blender_core.errors import ApolloBlenderError

            try:
                robot = ChainBlender.spawn(self.filepath, package_paths=parse_package_paths(self.package_paths))
            except (ApolloBlenderError, OSError) as exc:
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            self.report({"INFO"}, f"spawned {robot.name} ({robot.robot.num_dofs} dofs)")
            return {"FINISHED"}

    return (APOLLO_OT_import_ros_session, APOLLO_OT_import_urdf)


def _menu(self: Any, context: Any) -> None:
    self.layout.operator(ROS_SESSION_OPERATOR, text="ROS session / rosbag (.mcap, .bag)")
    self.layout.operator(URDF_OPERATOR, text="URDF robot (.urdf, .xacro)")


def register() -> None:
    import bpy

    global _classes
    _classes = _classes or _make_classes()
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.TOPBAR_MT_file_import.append(_menu)
    # the ROS 2 sidebar panel (it registers without rclpy too); absolute: the built extension ships only this file
    from apollo_blender_core.addon import live_panel

    live_panel.register()


def unregister() -> None:
    import bpy

    from apollo_blender_core.addon import live_panel

    live_panel.unregister()
    bpy.types.TOPBAR_MT_file_import.remove(_menu)
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
