"""``ChainBlender``: spawn, pose, keyframe and style a robot in Blender (the paper's API, exact and bulk).

Scene graph of one instance (all objects in the collection ``<instance>``)::

    <instance>                      root empty: the base pose (location + quaternion)
      <instance>:<root link>        link empty (matrix_world = the link frame)
        <instance>:<joint>:origin   static: joint origin, rotated so the joint axis is local +Z
          <instance>:<joint>        motion: one F-curve per DoF on one local axis
            <instance>:<child link> link empty (fixed joints: directly below the parent link)
              <instance>:<link>:plain[.k]  mesh objects, identity local transform; also :convex_hull,
                                           :convex_decomposition.<piece>, :collision (built on first use)

Mimic joints are baked (their motion empty is keyed with ``multiplier * leader + offset``); continuous joints are
unwrapped; floating joints key location + quaternion with hemisphere continuity. The layout maths is pure
(:mod:`apollo_blender_core.planning.joint_channels`). Meshes come from the URDD (``Chain``) or the robot model and are
shared by every copy of the robot; colour and alpha live on each object (:mod:`.materials`).

This module spawns the scene graph, builds the meshes and selects them; posing and keyframing are in
:mod:`.robot_motion`, the paper's per-style setters in :mod:`.robot_style`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from mathutils import Matrix
from numpy.typing import ArrayLike

from apollo_blender_core.blender import animation, compat, materials
from apollo_blender_core.blender.mesh import (
    MESH_RGBA_PROPERTY,
    cache_root,
    cached_mesh,
    has_color_attribute,
    mean_color,
)
from apollo_blender_core.blender.robot_motion import MotionSetters
from apollo_blender_core.blender.robot_style import StyleSetters
from apollo_blender_core.errors import ApolloBlenderError, KinematicsError, ReplayError, URDDError
from apollo_blender_core.planning import joint_channels

ROBOT_PROPERTY = "apollo_robot"
LINK_PROPERTY = "apollo_link"
STYLE_PROPERTY = "apollo_style"
PIECE_PROPERTY = "apollo_piece"

STYLES = ("plain", "convex_hull", "convex_decomposition", "collision")
_URDD_KIND = {"plain": "plain", "convex_hull": "convex_hull", "convex_decomposition": "convex_decomposition"}
DEFAULT_COLOR = (0.7, 0.7, 0.7, 1.0)
EMPTY_SIZE_M = 0.05

_URDD_FAILURES = (ApolloBlenderError, OSError)  # user-side problems: a missing or unreadable URDD, a full disk
LinkRef = int | str
MeshSource = tuple[str, Callable[[], Any], str]  # cache key, builder, datablock name


def _matrix(T: np.ndarray) -> Matrix:
    return Matrix(np.asarray(T, dtype=np.float64).tolist())


def _robot_digest(robot: Any) -> str:
    text = f"{robot.name}\n{robot.source_path}\n{robot.urdf_xml}"
    return hashlib.sha1(text.encode("utf-8")).hexdigest()[:12]


def _unique_collection_name(base: str) -> str:
    if bpy.data.collections.get(base) is None:
        return base
    k = 1
    while bpy.data.collections.get(f"{base}.{k:03d}") is not None:
        k += 1
    return f"{base}.{k:03d}"


def urdd_cache_dir() -> Path:
    """Where URDDs built on demand for hull/decomposition meshes go: ``<cache root>/urdd`` (see
    :func:`.mesh.cache_root`; with the disk cache turned off, a folder in the system's temporary directory)."""
    root = cache_root()
    return (root if root is not None else Path(tempfile.gettempdir()) / "apollo_blender") / "urdd"


class ChainBlender(MotionSetters, StyleSetters):
    """One robot instance in the current Blender scene. Create it with :meth:`spawn`."""

    persistent_mesh_cache = True
    """Keep parsed mesh files on disk (see :func:`.mesh.mesh_cache_dir`) so later processes skip parsing."""

    def __init__(self, robot: Any, *, urdd: Any | None, name: str, collection: Any, resources_root: Any | None,
                 package_paths: Any | None = None) -> None:
        self.robot = robot
        self.urdd = urdd
        self.name = name
        self.collection = collection
        self._resources_root = resources_root
        self._package_paths = package_paths
        self._digest = _robot_digest(robot)
        self._layouts = joint_channels.joint_layouts(robot)
        self._q = np.asarray(robot.zero_configuration(), dtype=np.float64)
        self.root_object: Any = None
        self._link_objects: list[Any] = []
        self._motion_objects: dict[int, Any] = {}
        self._style_objects: dict[str, dict[int, list[Any]]] = {style: {} for style in STYLES}
        self._build_problems: list[str] = []
        self._chain_state: Any = None  # the Chain whose state vector differs from the robot's, if any
        self._own_urdd: str | None = None  # "hull" or "decomposition" when built on demand

    # -- spawning ----------------------------------------------------------------------------------------------
    @classmethod
    def spawn(
        cls,
        chain_or_robot: Any,
        resources_root: Any | None = None,
        *,
        name: str | None = None,
        collection: Any | None = None,
        package_paths: Any | None = None,
        base_pose: ArrayLike | None = None,
    ) -> ChainBlender:
        """Spawn a robot into the current scene and return its handle.

        Args:
            chain_or_robot: a URDD ``Chain`` (meshes from its URDD), a ``Robot`` (meshes from the robot model),
                or a path to a URDF/xacro/URDD folder (loaded with ``load_robot``).
            resources_root: optional ``ResourcesRootDirectory`` (or path) holding the robot's URDD, used for
                convex hull/decomposition meshes when a ``Robot`` is given.
            name: instance name (default: the robot's name, made unique: ``ur5``, ``ur5.001``, ...).
            collection: parent collection (default: the scene's).
            package_paths: ``package://`` mapping when a path is given.
            base_pose: optional (4, 4) ``T_world_base``.
        """
        robot, urdd = _robot_and_urdd(chain_or_robot, package_paths)
        chain = chain_or_robot if urdd is not None else None
        coll = bpy.data.collections.new(_unique_collection_name(name or robot.name))
        instance = coll.name  # Blender may shorten a long name
        (collection or bpy.context.scene.collection).children.link(coll)
        blender_robot = cls(robot, urdd=urdd, name=instance, collection=coll, resources_root=resources_root,
                            package_paths=package_paths)
        if chain is not None and int(chain.num_dofs) != robot.num_dofs and hasattr(chain, "robot_q"):
            blender_robot._chain_state = chain  # an older URDD where mimic joints own DoFs
        blender_robot._build_hierarchy()
        blender_robot._ensure_style("plain", visible=True)
        blender_robot.set_state(blender_robot._q)
        if base_pose is not None:
            blender_robot.set_base_pose(base_pose)
        return blender_robot

    def _new_object(self, name: str, data: Any, parent: Any, T_parent_child: np.ndarray | None) -> Any:
        obj = bpy.data.objects.new(name, data)
        self.collection.objects.link(obj)
        if data is None:
            obj.empty_display_size = EMPTY_SIZE_M
            obj.empty_display_type = "PLAIN_AXES"
        if parent is not None:
            obj.parent = parent
        if T_parent_child is not None:
            obj.matrix_basis = _matrix(T_parent_child)
        obj[ROBOT_PROPERTY] = self.name
        return obj

    def _build_hierarchy(self) -> None:
        robot = self.robot
        root = self._new_object(self.name, None, None, None)
        root.rotation_mode = "QUATERNION"
        root.empty_display_size = 2 * EMPTY_SIZE_M
        self.root_object = root
        links: list[Any] = [None] * len(robot.links)
        root_index = robot.link_index(robot.root_link)
        links[root_index] = self._link_empty(root_index, root, None)
        children: dict[str, list[joint_channels.JointLayout]] = {}
        for layout in self._layouts:
            children.setdefault(robot.joints[layout.joint_index].parent, []).append(layout)
        pending = [robot.root_link]
        while pending:  # breadth-first from the root: every parent exists before its children
            parent_link = pending.pop(0)
            parent_obj = links[robot.link_index(parent_link)]
            for layout in children.get(parent_link, []):
                joint = robot.joints[layout.joint_index]
                child_index = robot.link_index(joint.child)
                if layout.mode == "fixed":
                    links[child_index] = self._link_empty(child_index, parent_obj, layout.T_parent_origin)
                else:
                    origin = self._new_object(f"{self.name}:{joint.name}:origin", None, parent_obj,
                                              layout.T_parent_origin)
                    origin.empty_display_size = 0.4 * EMPTY_SIZE_M
                    motion = self._new_object(f"{self.name}:{joint.name}", None, origin, None)
                    motion.empty_display_size = 0.4 * EMPTY_SIZE_M
                    motion.rotation_mode = "QUATERNION" if layout.mode == "pose" else "XYZ"
                    motion["apollo_joint"] = joint.name
                    self._motion_objects[layout.joint_index] = motion
                    links[child_index] = self._link_empty(child_index, motion, layout.T_motion_child)
                pending.append(joint.child)
        self._link_objects = links

    def _link_empty(self, link_index: int, parent: Any, T_parent_link: np.ndarray | None) -> Any:
        link_name = self.robot.link_names[link_index]
        obj = self._new_object(f"{self.name}:{link_name}", None, parent, T_parent_link)
        obj[LINK_PROPERTY] = link_name
        return obj

    # -- meshes ------------------------------------------------------------------------------------------------
    def _mesh_sources(self, style: str, link_index: int) -> list[MeshSource]:
        from apollo_blender_core.model import link_meshes

        robot = self.robot
        link_name = robot.link_names[link_index]
        if style == "collision":
            return [(f"collision:{self._digest}:{link_name}:{_files_stamp(robot, link_name, 'collisions')}",
                     lambda: link_meshes.link_collision_mesh(robot, link_name), f"{robot.name}:{link_name}:collision")]
        urdd = self.urdd
        wants_decomposition = style == "convex_decomposition"
        if style != "plain" and (urdd is None or (wants_decomposition and self._own_urdd == "hull")):
            urdd = self._urdd_on_demand(decomposition=wants_decomposition)
        if urdd is not None:
            paths = [Path(p) for p in urdd.mesh_paths(_URDD_KIND[style], self._urdd_link_index(urdd, link_name))]
            if paths or style != "plain":
                return [(_file_key(path), _loader(path), f"{robot.name}:{link_name}:{style}.{k}")
                        for k, path in enumerate(paths)]
        return [(f"visual:{self._digest}:{link_name}:{_files_stamp(robot, link_name, 'visuals')}",
                 lambda: link_meshes.link_visual_mesh(robot, link_name),
                 f"{robot.name}:{link_name}:plain")]

    def _urdd_link_index(self, urdd: Any, link_name: str) -> int:
        urdd_robot = getattr(urdd, "robot", None)
        if urdd_robot is not None and hasattr(urdd_robot, "link_index"):
            return int(urdd_robot.link_index(link_name))
        return int(self.robot.link_index(link_name))

    def _urdd_on_demand(self, *, decomposition: bool) -> Any:
        """The URDD subdirectory with hull (and decomposition) meshes for a robot spawned without one: from
        ``resources_root`` when given, else built once with ``build_urdd`` into :func:`urdd_cache_dir`."""
        from apollo_blender_core import urdd as urdd_module

        if self._resources_root is not None:
            root = self._resources_root
            if isinstance(root, str | os.PathLike):
                root = urdd_module.ResourcesRootDirectory(root)
            try:
                self.urdd = root.get_subdirectory(self.robot.name)
            except _URDD_FAILURES as exc:
                raise URDDError(f"robot {self.robot.name!r} has no URDD in resources root {root!r} ({exc}); "
                                f"build one with `apollo-blender urdd build`, or spawn without resources_root "
                                f"to build it on demand") from None
            return self.urdd
        cache = urdd_cache_dir() / f"{self.robot.name}-{self._digest}{'-decomposition' if decomposition else ''}"
        try:
            report = urdd_module.build_urdd(self.robot, cache, decomposition=decomposition)
            self.urdd = urdd_module.ResourcesRootDirectory(cache).get_subdirectory(report.name)
            self._own_urdd = "decomposition" if decomposition else "hull"
            self._build_problems = [f"{item.what} of {item.link}: {item.reason}" for item in report.skipped]
        except _URDD_FAILURES as exc:
            raise URDDError(
                f"convex meshes of robot {self.robot.name!r} need a URDD, and building one into {cache} failed "
                f"({exc}); spawn from a URDD chain or pass resources_root"
            ) from None
        return self.urdd

    def _ensure_style(self, style: str, *, visible: bool | None = None,
                      links: Iterable[int] | None = None) -> dict[int, list[Any]]:
        if style not in STYLES:
            raise ReplayError(f"unknown mesh style {style!r}; use one of {list(STYLES)}")
        objects = self._style_objects[style]
        wanted = range(len(self.robot.links)) if links is None else links
        for link_index in wanted:
            if link_index in objects:
                continue
            objects[link_index] = self._build_style_objects(style, link_index, visible=style == "plain")
        if visible is not None:
            for link_index in wanted:
                for obj in objects[link_index]:
                    obj.hide_render = obj.hide_viewport = not visible
        return objects

    def _build_style_objects(self, style: str, link_index: int, *, visible: bool) -> list[Any]:
        link_name = self.robot.link_names[link_index]
        parent = self._link_objects[link_index]
        created: list[Any] = []
        for piece, (key, build, mesh_name) in enumerate(self._mesh_sources(style, link_index)):
            mesh = cached_mesh(key, build, mesh_name, persistent=self.persistent_mesh_cache)
            if mesh is None or len(mesh.vertices) == 0:
                continue
            suffix = f"{style}.{piece}" if style == "convex_decomposition" else style
            obj = self._new_object(f"{self.name}:{link_name}:{suffix}", mesh, parent, None)
            obj[LINK_PROPERTY] = link_name
            obj[STYLE_PROPERTY] = style
            obj[PIECE_PROPERTY] = piece
            _apply_default_look(obj, mesh)
            obj.hide_render = obj.hide_viewport = not visible
            created.append(obj)
        return created

    # -- lookups -----------------------------------------------------------------------------------------------
    def link_index(self, link: LinkRef) -> int:
        """Index of a link given by index or name (``KinematicsError`` when unknown)."""
        if isinstance(link, int | np.integer):
            index = int(link)
            if not 0 <= index < len(self.robot.links):
                raise KinematicsError(f"robot {self.name!r} has {len(self.robot.links)} links; link index {index} "
                                      f"is outside 0..{len(self.robot.links) - 1}")
            return index
        return int(self.robot.link_index(str(link)))

    def link_object(self, link: LinkRef) -> Any:
        """The empty whose ``matrix_world`` is ``link``'s frame (link given by index or name)."""
        return self._link_objects[self.link_index(link)]

    @property
    def link_objects(self) -> tuple[Any, ...]:
        """Every link empty, in ``robot.link_names`` order."""
        return tuple(self._link_objects)

    def motion_object(self, joint: str) -> Any:
        """The motion empty of a moving joint (``KinematicsError`` for fixed or unknown joints)."""
        j = self.robot.joint_index(joint)
        if j not in self._motion_objects:
            raise KinematicsError(f"joint {joint!r} of robot {self.name!r} is fixed: it has no motion object")
        return self._motion_objects[j]

    def mesh_objects(self, style: str = "plain", link: LinkRef | None = None) -> list[Any]:
        """The mesh objects of ``style`` (built on demand), of one link or all."""
        links = None if link is None else [self.link_index(link)]
        objects = self._ensure_style(style, links=links)
        chosen = range(len(self.robot.links)) if links is None else links
        return [obj for i in chosen for obj in objects[i]]

    # -- styling -----------------------------------------------------------------------------------------------
    def _select(self, style: str, links: LinkRef | Sequence[LinkRef] | None,
                pieces: int | Sequence[int] | None = None, *, strict: bool = True) -> list[Any]:
        """The mesh objects of ``style`` for the links/pieces asked for; ``strict``: a style of which the robot has
        no mesh at all is an error (hiding nothing is not)."""
        if links is None:
            link_indices = list(range(len(self.robot.links)))
        elif isinstance(links, int | str | np.integer):
            link_indices = [self.link_index(links)]
        else:
            link_indices = [self.link_index(link) for link in links]
        objects = self._ensure_style(style, links=link_indices)
        chosen = [obj for i in link_indices for obj in objects[i]]
        has_geometry = any(link.visuals for link in self.robot.links)
        if strict and not chosen and links is None and style != "plain" and has_geometry:
            problems = "; ".join(p for p in self._build_problems if p.startswith(style)) or "none listed"
            raise URDDError(f"robot {self.name!r} has no {style.replace('_', ' ')} meshes (its URDD "
                            f"{getattr(self.urdd, 'name', self.urdd)!r} holds none; build problems: {problems}); "
                            f"rebuild the URDD with them")
        if pieces is None:
            return chosen
        wanted = {int(pieces)} if isinstance(pieces, int | np.integer) else {int(p) for p in pieces}
        return [obj for obj in chosen if int(obj[PIECE_PROPERTY]) in wanted]

    def set_visibility(self, style: str, visible: bool, *, links: LinkRef | Sequence[LinkRef] | None = None,
                       pieces: int | Sequence[int] | None = None, frame: float | None = None) -> None:
        """Show or hide the ``style`` meshes of some links (default all); with ``frame`` key it (CONSTANT)."""
        for obj in self._select(style, links, pieces, strict=visible):
            was_visible = not obj.hide_render
            obj.hide_render = obj.hide_viewport = not visible
            if frame is not None:
                _key_visibility_from(obj, frame, visible, was_visible)

    def set_color(self, style: str, color: ArrayLike, *, links: LinkRef | Sequence[LinkRef] | None = None,
                  pieces: int | Sequence[int] | None = None, frame: float | None = None) -> None:
        """Colour (linear RGB or RGBA, 0..1) the ``style`` meshes of some links; with ``frame`` key it."""
        for obj in self._select(style, links, pieces):
            materials.set_object_color(obj, color, frame=frame)

    def set_alpha(self, style: str, alpha: float, *, links: LinkRef | Sequence[LinkRef] | None = None,
                  pieces: int | Sequence[int] | None = None, frame: float | None = None) -> None:
        """Set the alpha (0..1) of the ``style`` meshes of some links; with ``frame`` key it."""
        for obj in self._select(style, links, pieces):
            materials.set_object_alpha(obj, alpha, frame=frame)

    # -- housekeeping ------------------------------------------------------------------------------------------
    def clear_animation(self) -> None:
        """Remove every key of this instance (joints, base, colours, visibility); the current pose stays."""
        for obj in self.collection.objects:
            anim = obj.animation_data
            if anim is not None and anim.action is not None:
                action = anim.action
                obj.animation_data_clear()
                if action.users == 0:
                    bpy.data.actions.remove(action)

    def remove(self) -> None:
        """Delete this instance's objects, actions and collection; mesh datablocks other copies use stay."""
        self.clear_animation()
        meshes = {obj.data for obj in self.collection.objects if obj.type == "MESH"}
        for obj in list(self.collection.objects):
            bpy.data.objects.remove(obj, do_unlink=True)
        bpy.data.collections.remove(self.collection)
        for mesh in meshes:
            if mesh.users == 0:
                bpy.data.meshes.remove(mesh)
        self._link_objects, self._motion_objects = [], {}
        self._style_objects = {style: {} for style in STYLES}

    def __repr__(self) -> str:
        return f"ChainBlender({self.name!r}, robot={self.robot.name!r}, {len(self._link_objects)} links)"


def _key_visibility_from(obj: Any, frame: float, visible: bool, was_visible: bool) -> None:
    """Key "visible (or hidden) from ``frame`` on": without an earlier key, the state before is kept up to the
    frame before (one CONSTANT key alone would hold for the whole timeline)."""
    fcurve = compat.find_fcurve(obj, "hide_render", 0)
    earlier = fcurve is not None and len(fcurve.keyframe_points) and animation.fcurve_keys(fcurve)[0][0] < frame
    if earlier or was_visible == visible:
        animation.keyframe_visibility(obj, [frame], [visible])
    else:
        animation.keyframe_visibility(obj, [frame - 1, frame], [was_visible, visible])


def _files_stamp(robot: Any, link_name: str, elements: str) -> str:
    """Modification stamps of the mesh files a link's visuals (or collisions) use, so cache keys change with them."""
    stamps = []
    for element in getattr(robot.link(link_name), elements):
        path = getattr(element.geometry, "path", None)
        if path is not None:
            try:
                stat = Path(path).stat()
                stamps.append(f"{stat.st_mtime_ns}-{stat.st_size}")
            except OSError:
                stamps.append("missing")
    return hashlib.sha1(",".join(stamps).encode()).hexdigest()[:10]


def _file_key(path: Path) -> str:
    """Cache key of a mesh file: its path and modification stamp (an edited file is loaded again)."""
    stat = path.stat()
    return f"file:{path.resolve()}:{stat.st_mtime_ns}:{stat.st_size}"


def _loader(path: Path) -> Callable[[], Any]:
    def load() -> Any:
        from apollo_blender_core.model.mesh_files import load_mesh

        return load_mesh(path)

    return load


def _apply_default_look(obj: Any, mesh: Any) -> None:
    """URDF/mesh colours by default: the mesh's one colour on the object, or its per-vertex colours."""
    rgba = mesh.get(MESH_RGBA_PROPERTY)
    if rgba is not None:
        obj.color = [float(v) for v in rgba]
        obj[materials.MESH_COLORS_PROPERTY] = 0.0
    elif has_color_attribute(mesh):
        obj.color = (*(mean_color(mesh) or (1.0, 1.0, 1.0)), 1.0)  # the material divides the attribute by it
        obj[materials.MESH_COLORS_PROPERTY] = 1.0
    else:
        obj.color = DEFAULT_COLOR
        obj[materials.MESH_COLORS_PROPERTY] = 0.0


def _robot_and_urdd(source: Any, package_paths: Any | None) -> tuple[Any, Any | None]:
    """(robot, URDD subdirectory or None) from a Chain, a Robot or a path."""
    if hasattr(source, "robot") and hasattr(source, "urdd"):
        return source.robot, source.urdd
    if hasattr(source, "link_names") and hasattr(source, "joint_values"):
        return source, None
    if isinstance(source, str | os.PathLike):
        from apollo_blender_core.urdd.robots import load_robot

        return load_robot(source, package_paths=package_paths), None
    raise ReplayError(f"ChainBlender.spawn needs a URDD Chain, a Robot or a URDF path; got {type(source).__name__}")
