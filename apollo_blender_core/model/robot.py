"""The robot model: frozen dataclasses for URDF elements, the :class:`Robot` that holds them, and
:func:`load_robot`.

Degrees of freedom follow URDF joint order. Revolute, continuous and prismatic joints own one DoF named after the
joint; mimic joints own none; a floating joint ``j`` owns six, ``j/x, j/y, j/z, j/roll, j/pitch, j/yaw``
(translation in the joint frame, then fixed-axis roll-pitch-yaw as in URDF ``rpy``); a planar joint ``j`` owns
three, ``j/x, j/y, j/yaw`` (translation in the plane normal to its axis, then rotation about the axis; the plane's
x direction is the coordinate axis least aligned with the joint axis, made orthogonal to it).
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from apollo_blender_core.errors import KinematicsError, URDFError
from apollo_blender_core.model.transforms import transform_from_xyz_rpy
from apollo_blender_core.model.urdf import parse_urdf_text, read_urdf_source, resolve_mesh_uri

if TYPE_CHECKING:
    from apollo_blender_core.model.kinematics import IKResult

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "Collision",
    "Geometry",
    "Joint",
    "Link",
    "Mimic",
    "Robot",
    "Visual",
    "load_robot",
]

_log = logging.getLogger(__name__)

FLOATING_AXES = ("x", "y", "z", "roll", "pitch", "yaw")
PLANAR_AXES = ("x", "y", "yaw")


def _frozen_array(values: Any, shape: tuple[int, ...]) -> FloatArray:
    array = np.array(values, dtype=np.float64).reshape(shape)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Geometry:
    """A visual or collision shape in its own frame (metres).

    ``kind`` is one of ``mesh, box, cylinder, sphere, capsule``. ``size (3,)`` for boxes; ``radius``/``length``
    for cylinders and capsules (cylinder axis along z, ``length`` without the caps); ``radius`` for spheres.
    Meshes have ``uri`` as written in the URDF, ``path`` (the resolved existing file, or None when missing) and a
    per-axis ``scale (3,)``.
    """

    kind: str
    size: FloatArray | None = None
    radius: float | None = None
    length: float | None = None
    uri: str | None = None
    path: Path | None = None
    scale: FloatArray = field(default_factory=lambda: _frozen_array((1.0, 1.0, 1.0), (3,)))


@dataclass(frozen=True, eq=False)
class Visual:
    """A link's visual: ``origin (4, 4)`` is ``T_link_geometry``; ``rgba (4,)`` in [0, 1] or None (mesh colours).

    ``texture`` is the material's texture URI as written, when it has one.
    """

    name: str | None
    origin: FloatArray
    geometry: Geometry
    rgba: FloatArray | None = None
    material_name: str | None = None
    texture: str | None = None


@dataclass(frozen=True, eq=False)
class Collision:
    """A link's collision shape: ``origin (4, 4)`` is ``T_link_geometry``."""

    name: str | None
    origin: FloatArray
    geometry: Geometry


@dataclass(frozen=True, eq=False)
class Link:
    name: str
    visuals: tuple[Visual, ...] = ()
    collisions: tuple[Collision, ...] = ()


@dataclass(frozen=True)
class Mimic:
    """``value = multiplier * value(joint) + offset``."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Joint:
    """A URDF joint. ``origin (4, 4)`` is ``T_parent_joint``; ``axis (3,)`` is a unit vector in the joint frame.

    ``lower``/``upper`` are position limits (radians or metres; ``-inf``/``inf`` for continuous, floating and
    planar joints and for joints without ``<limit>``). ``dof_indices`` are the state-vector entries this joint
    owns (empty for fixed and mimic joints).
    """

    name: str
    type: str
    parent: str
    child: str
    origin: FloatArray
    axis: FloatArray
    lower: float = -math.inf
    upper: float = math.inf
    velocity: float | None = None
    effort: float | None = None
    mimic: Mimic | None = None
    dof_indices: tuple[int, ...] = ()


class Robot:
    """A kinematic tree of links and joints, with batched kinematics.

    Attributes:
        name: the ``<robot name>``.
        links: in ``link_names`` (URDF) order. joints: in ``joint_names`` (URDF) order.
        dof_names, num_dofs, lower, upper: the state vector ``q`` and its limits ``(num_dofs,)``.
        root_link: the one link that is no joint's child (its pose is the identity).
        missing_meshes: mesh URIs (as written) that could not be resolved to a file.
        warnings: what was dropped, repaired or could not be found while loading.
        urdf_xml: the sanitised URDF text. source_path: the file loaded from, or None.
    """

    def __init__(
        self,
        name: str,
        links: Sequence[Link],
        joints: Sequence[Joint],
        *,
        urdf_xml: str = "",
        source_path: Path | None = None,
        missing_meshes: Sequence[str] = (),
        warnings: Sequence[str] = (),
    ) -> None:
        from apollo_blender_core.model.kinematics import KinematicTree

        self.name = name
        self.links: tuple[Link, ...] = tuple(links)
        self.joints: tuple[Joint, ...] = tuple(joints)
        self.link_names: tuple[str, ...] = tuple(link.name for link in self.links)
        self.joint_names: tuple[str, ...] = tuple(joint.name for joint in self.joints)
        self.urdf_xml = urdf_xml
        self.source_path = source_path
        self.missing_meshes: tuple[str, ...] = tuple(missing_meshes)
        self.warnings: tuple[str, ...] = tuple(warnings)
        self._link_index = {link_name: i for i, link_name in enumerate(self.link_names)}
        self._joint_index = {joint_name: i for i, joint_name in enumerate(self.joint_names)}
        self._parent_joint: dict[str, Joint] = {joint.child: joint for joint in self.joints}
        self._child_joints: dict[str, list[Joint]] = {link_name: [] for link_name in self.link_names}
        for joint in self.joints:
            for role in ("parent", "child"):
                if getattr(joint, role) not in self._link_index:
                    raise URDFError(f"robot {name!r}: joint {joint.name!r} names {role} link "
                                    f"{getattr(joint, role)!r}, which is not among its links")
            self._child_joints[joint.parent].append(joint)
        dof_names: list[str] = []
        lower: list[float] = []
        upper: list[float] = []
        for joint in self.joints:
            if len(joint.dof_indices) == 1:
                dof_names.append(joint.name)
                lower.append(joint.lower)
                upper.append(joint.upper)
            elif joint.dof_indices:
                axes = FLOATING_AXES if joint.type == "floating" else PLANAR_AXES
                dof_names.extend(f"{joint.name}/{axis}" for axis in axes)
                lower.extend([-math.inf] * len(axes))
                upper.extend([math.inf] * len(axes))
        owned = [index for joint in self.joints for index in joint.dof_indices]
        if owned != list(range(len(dof_names))):
            raise URDFError(
                f"robot {name!r}: joints' dof_indices {owned} are not 0..{len(dof_names) - 1} in joint order; "
                "give each revolute/continuous/prismatic joint 1, floating 6, planar 3, fixed and mimic 0"
            )
        self.dof_names: tuple[str, ...] = tuple(dof_names)
        self.num_dofs = len(dof_names)
        self.lower: FloatArray = _frozen_array(lower, (self.num_dofs,))
        self.upper: FloatArray = _frozen_array(upper, (self.num_dofs,))
        self._dof_index = {dof_name: i for i, dof_name in enumerate(self.dof_names)}
        roots = [link_name for link_name in self.link_names if link_name not in self._parent_joint]
        if len(roots) != 1:
            raise URDFError(f"robot {name!r} has {len(roots)} root links {roots}; a URDF tree has exactly one")
        self.root_link: str = roots[0]
        self._tree = KinematicTree(self)
        self._reported_unknown: set[tuple[str, ...]] = set()

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, {len(self.links)} links, {len(self.joints)} joints, {self.num_dofs} dofs)"

    # -- the tree -------------------------------------------------------------------------------------------
    def link_index(self, name: str) -> int:
        """Index of link ``name`` in ``link_names`` (and in the link axis of :meth:`fk`)."""
        return self._index(self._link_index, name, "link", "links", self.link_names)

    def joint_index(self, name: str) -> int:
        """Index of joint ``name`` in ``joint_names``."""
        return self._index(self._joint_index, name, "joint", "joints", self.joint_names)

    def link(self, name: str) -> Link:
        return self.links[self.link_index(name)]

    def joint(self, name: str) -> Joint:
        return self.joints[self.joint_index(name)]

    def parent_joint(self, link: str) -> Joint | None:
        """The joint whose child is ``link`` (None for the root link)."""
        self.link_index(link)
        return self._parent_joint.get(link)

    def child_joints(self, link: str) -> tuple[Joint, ...]:
        """The joints whose parent is ``link``, in URDF order."""
        self.link_index(link)
        return tuple(self._child_joints[link])

    def dof_index(self, name: str) -> int:
        """Index of degree of freedom ``name`` in ``dof_names`` (and in ``q``)."""
        return self._index(self._dof_index, name, "degree of freedom", "dofs", self.dof_names)

    def _index(self, table: Mapping[str, int], name: str, what: str, plural: str, names: Sequence[str]) -> int:
        """``table[name]``, or a :class:`KinematicsError` naming ``name`` and the ``names`` there are."""
        try:
            return table[name]
        except KeyError:
            raise KinematicsError(f"robot {self.name!r} has no {what} {name!r}; {plural}: {', '.join(names)}") from None

    @cached_property
    def mimic_joint_names(self) -> frozenset[str]:
        return frozenset(joint.name for joint in self.joints if joint.mimic is not None)

    # -- kinematics -----------------------------------------------------------------------------------------
    def fk(self, q: npt.ArrayLike, *, out: FloatArray | None = None) -> FloatArray:
        """Link poses ``T_root_link (..., n_links, 4, 4)`` in ``link_names`` order for ``q (..., num_dofs)``.

        ``out``: optional C-contiguous float64 array of that shape to reuse (see :meth:`KinematicTree.fk`).
        """
        return self._tree.fk(q, out=out)

    def joint_values(self, q: npt.ArrayLike) -> FloatArray:
        """Scalar value of every joint ``(..., n_joints)``: mimics from their leader, fixed/floating/planar 0."""
        return self._tree.joint_values(q)

    def joint_motion(self, q: npt.ArrayLike) -> FloatArray:
        """Motion of every joint ``(..., n_joints, 4, 4)``: ``T_parent_child = joint.origin @ motion``."""
        return self._tree.joint_motion(q)

    def jacobian(self, q: npt.ArrayLike, link: str | int) -> FloatArray:
        """Geometric Jacobian ``(..., 6, num_dofs)`` of ``link``'s origin in the root frame, rows (v, omega)."""
        return self._tree.jacobian(q, link)

    def ik(
        self,
        link: str | int,
        T_target: npt.ArrayLike,
        *,
        q0: npt.ArrayLike | None = None,
        position_only: bool = False,
        tol: float = 1e-6,
        max_iterations: int = 200,
        restarts: int = 20,
        seed: int | None = 0,
        parallel: int = 8,
    ) -> IKResult:
        """Joint values that put ``link`` at ``T_target (4, 4)`` (root frame); see :func:`kinematics.solve_ik`."""
        from apollo_blender_core.model.kinematics import solve_ik

        return solve_ik(
            self, link, T_target, q0=q0, position_only=position_only, tol=tol,
            max_iterations=max_iterations, restarts=restarts, seed=seed, parallel=parallel,
        )

    def zero_configuration(self) -> FloatArray:
        """``q`` of zeros, clipped into the joint limits ``(num_dofs,)``."""
        return np.clip(np.zeros(self.num_dofs), self.lower, self.upper)

    def match_joint_names(self, names: Sequence[str]) -> tuple[npt.NDArray[np.int64], list[str]]:
        """For JointState-style ``names``: the DoF index of each (-1 if none) and the names that are unknown.

        Mimic joints are known but own no DoF (index -1, not reported as unknown).
        """
        indices = np.full(len(names), -1, dtype=np.int64)
        unknown: list[str] = []
        for i, joint_name in enumerate(names):
            index = self._dof_index.get(joint_name)
            if index is not None:
                indices[i] = index
            elif joint_name not in self._joint_index:
                unknown.append(joint_name)
        return indices, unknown

    def q_from_joint_positions(
        self,
        names: Sequence[str],
        positions: npt.ArrayLike,
        *,
        default: npt.ArrayLike | None = None,
    ) -> FloatArray:
        """A state vector from JointState-style ``names`` and ``positions (..., len(names))``.

        Returns ``q (..., num_dofs)``. DoFs not named take ``default`` (a scalar or ``(num_dofs,)``; zeros clipped
        into the limits when None). Unknown names are ignored and logged once per distinct set of names; use
        :meth:`match_joint_names` to get them. Positions of mimic joints are ignored (they follow their leader).
        """
        values = np.asarray(positions, dtype=np.float64)
        if values.ndim == 0 or values.shape[-1] != len(names):
            raise KinematicsError(
                f"positions has shape {values.shape} but {len(names)} joint names were given; "
                "pass one position per name"
            )
        indices, unknown = self.match_joint_names(names)
        if unknown:
            key = tuple(unknown)
            if key not in self._reported_unknown:
                self._reported_unknown.add(key)
                _log.warning("robot %r has no joints named %s; their positions are ignored", self.name, unknown)
        if default is None:
            base = self.zero_configuration()
        else:
            base = np.broadcast_to(np.asarray(default, dtype=np.float64), (self.num_dofs,))
        q = np.empty((*values.shape[:-1], self.num_dofs))
        q[...] = base
        known = indices >= 0
        q[..., indices[known]] = values[..., known]
        return q


# -- loading ----------------------------------------------------------------------------------------------------


def load_robot(
    source: str | os.PathLike[str],
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> Robot:
    """Load a robot from a URDF/xacro file, URDF XML text, or a URDD robot folder.

    Args:
        source: a ``.urdf``/``.xml``/``.xacro`` path, URDF XML text, or a folder holding
            ``urdf_module/module.json`` (a URDD robot).
        package_paths: ROS package name -> folder, searched first for ``package://`` URIs and ``$(find ...)``.
        xacro_args: ``$(arg name)`` values for ``.xacro`` sources.

    Raises:
        URDFError: the source cannot be read or describes no valid kinematic tree (the message names the
            element and how to fix it). Missing meshes are warnings, not errors.
    """
    if isinstance(source, str) and not source.strip():
        raise URDFError("load_robot got an empty string; pass a URDF/xacro path, URDF XML text or a URDD folder")
    if not (isinstance(source, str) and source.lstrip().startswith("<")):
        path = Path(source).expanduser()
        if path.is_dir():
            if (path / "urdf_module" / "module.json").is_file():
                from apollo_blender_core import urdd

                result: Robot = urdd.robot_from_urdd(path)  # type: ignore[attr-defined]
                return result
            raise URDFError(
                f"{str(path)!r} is a folder but not a URDD robot folder (no urdf_module/module.json); "
                "pass the .urdf or .xacro file inside it"
            )
    xml_text, source_path = read_urdf_source(source, package_paths=package_paths, xacro_args=xacro_args)
    source_name = str(source_path) if source_path is not None else "URDF text"
    parsed = parse_urdf_text(xml_text, source_name)
    base_dir = source_path.parent if source_path is not None else None
    return _robot_from_model(
        parsed.model,
        xml=parsed.xml,
        warnings=parsed.warnings,
        capsules=parsed.capsules,
        source_name=source_name,
        source_path=source_path,
        base_dir=base_dir,
        package_paths=package_paths,
    )


def _finite_vector(values: Any, length: int, what: str, default: Sequence[float]) -> FloatArray:
    if values is None:
        return np.array(default, dtype=np.float64)
    array = np.asarray(values, dtype=np.float64).reshape(-1)
    if array.shape != (length,):
        raise URDFError(f"{what} has {array.size} values, expected {length}")
    if not np.all(np.isfinite(array)):
        raise URDFError(f"{what} contains NaN or inf ({array.tolist()}); write finite numbers")
    return array


def _origin(pose: Any, what: str) -> FloatArray:
    xyz = _finite_vector(getattr(pose, "xyz", None), 3, f"{what} <origin xyz>", (0.0, 0.0, 0.0))
    rpy = _finite_vector(getattr(pose, "rpy", None), 3, f"{what} <origin rpy>", (0.0, 0.0, 0.0))
    return _frozen_array(transform_from_xyz_rpy(xyz, rpy), (4, 4))


def _finite_scalar(value: Any, what: str) -> float | None:
    if value is None:
        return None
    number = float(value)
    if not math.isfinite(number):
        raise URDFError(f"{what} is {number}; write a finite number")
    return number


class _GeometryResolver:
    def __init__(
        self,
        *,
        source_name: str,
        base_dir: Path | None,
        package_paths: Mapping[str, str | os.PathLike[str]] | None,
    ) -> None:
        self.source_name = source_name
        self.base_dir = base_dir
        self.package_paths = package_paths
        self.missing: list[str] = []
        self.warnings: list[str] = []
        self._cache: dict[str, Path | None] = {}

    def geometry(self, shape: Any, what: str, capsule: bool) -> Geometry:
        from urdf_parser_py import urdf as urdf_module

        if isinstance(shape, urdf_module.Mesh):
            uri = str(shape.filename or "").strip()
            if not uri:
                raise URDFError(f"{what} <mesh> has an empty filename; give the mesh file's URI")
            scale = _finite_vector(shape.scale, 3, f"{what} <mesh scale>", (1.0, 1.0, 1.0))
            if uri not in self._cache:
                self._cache[uri] = resolve_mesh_uri(uri, package_paths=self.package_paths, base_dir=self.base_dir)
                if self._cache[uri] is None:
                    self.missing.append(uri)
                    self.warnings.append(
                        f"{self.source_name}: mesh {uri!r} ({what}) was not found; pass package_paths "
                        "(CLI: --package-path PKG=DIR) or fix the path. The link is loaded without it"
                    )
            return Geometry(kind="mesh", uri=uri, path=self._cache[uri], scale=_frozen_array(scale, (3,)))
        if isinstance(shape, urdf_module.Box):
            size = _finite_vector(shape.size, 3, f"{what} <box size>", (0.0, 0.0, 0.0))
            return Geometry(kind="box", size=_frozen_array(size, (3,)))
        if isinstance(shape, urdf_module.Cylinder):
            return Geometry(
                kind="capsule" if capsule else "cylinder",
                radius=_finite_scalar(shape.radius, f"{what} radius"),
                length=_finite_scalar(shape.length, f"{what} length"),
            )
        if isinstance(shape, urdf_module.Sphere):
            return Geometry(kind="sphere", radius=_finite_scalar(shape.radius, f"{what} radius"))
        raise URDFError(f"{what} has no geometry; add <geometry> with a box, cylinder, sphere or mesh")


def _robot_from_model(
    model: Any,
    *,
    xml: str,
    warnings: list[str],
    capsules: set[tuple[str, str, int]],
    source_name: str,
    source_path: Path | None,
    base_dir: Path | None,
    package_paths: Mapping[str, str | os.PathLike[str]] | None,
) -> Robot:
    name = str(model.name or "robot")
    resolver = _GeometryResolver(source_name=source_name, base_dir=base_dir, package_paths=package_paths)
    material_colors: dict[str, tuple[FloatArray | None, str | None]] = {}
    for material in model.materials or ():
        rgba = None
        if material.color is not None and material.color.rgba is not None:
            rgba = _finite_vector(material.color.rgba, 4, f"material {material.name!r} <color rgba>", (1, 1, 1, 1))
        texture = material.texture.filename if material.texture is not None else None
        material_colors[str(material.name)] = (rgba, texture)

    links: list[Link] = []
    seen_links: set[str] = set()
    for link_model in model.links:
        link_name = str(link_model.name or "")
        if not link_name:
            raise URDFError(f"{source_name}: a <link> has no name; give every link a unique name")
        if link_name in seen_links:
            raise URDFError(f"{source_name}: link {link_name!r} is defined twice; link names must be unique")
        seen_links.add(link_name)
        visuals: list[Visual] = []
        for index, visual in enumerate(link_model.visuals):
            what = f"link {link_name!r} visual {index}"
            geometry = resolver.geometry(visual.geometry, what, (link_name, "visual", index) in capsules)
            rgba, material_name, texture = None, None, None
            material = visual.material
            if material is not None:
                material_name = str(material.name) if material.name else None
                if material.color is not None and material.color.rgba is not None:
                    rgba = _finite_vector(material.color.rgba, 4, f"{what} <color rgba>", (1, 1, 1, 1))
                if material.texture is not None:
                    texture = material.texture.filename
                if rgba is None and texture is None and material_name:
                    if material_name in material_colors:
                        rgba, texture = material_colors[material_name]
                    else:
                        warnings.append(
                            f"{source_name}: {what} uses material {material_name!r}, which is not defined at "
                            "robot level; define <material name=...> with a <color> under <robot>"
                        )
            visuals.append(
                Visual(
                    name=visual.name,
                    origin=_origin(visual.origin, what),
                    geometry=geometry,
                    rgba=None if rgba is None else _frozen_array(rgba, (4,)),
                    material_name=material_name,
                    texture=texture,
                )
            )
        collisions = []
        for index, collision in enumerate(link_model.collisions):
            what = f"link {link_name!r} collision {index}"
            geometry = resolver.geometry(collision.geometry, what, (link_name, "collision", index) in capsules)
            collisions.append(Collision(name=collision.name, origin=_origin(collision.origin, what), geometry=geometry))
        links.append(Link(name=link_name, visuals=tuple(visuals), collisions=tuple(collisions)))
    warnings.extend(resolver.warnings)

    joints = _joints_from_model(model, seen_links, warnings, source_name)
    _check_tree(name, [link.name for link in links], joints, source_name)
    return Robot(
        name,
        links,
        joints,
        urdf_xml=xml,
        source_path=source_path,
        missing_meshes=resolver.missing,
        warnings=warnings,
    )


def _joints_from_model(model: Any, link_names: set[str], warnings: list[str], source_name: str) -> list[Joint]:
    raw: list[dict[str, Any]] = []
    seen: set[str] = set()
    for joint_model in model.joints:
        joint_name = str(joint_model.name or "")
        what = f"joint {joint_name!r}"
        if not joint_name:
            raise URDFError(f"{source_name}: a <joint> has no name; give every joint a unique name")
        if joint_name in seen:
            raise URDFError(f"{source_name}: joint {joint_name!r} is defined twice; joint names must be unique")
        seen.add(joint_name)
        for role in ("parent", "child"):
            link_name = getattr(joint_model, role)
            if not link_name:
                raise URDFError(f"{source_name}: {what} has no <{role} link=...>; name its {role} link")
            if link_name not in link_names:
                raise URDFError(
                    f"{source_name}: {what} names {role} link {link_name!r}, which is not defined; "
                    f"add <link name=\"{link_name}\"/> or fix the joint's <{role}>"
                )
        joint_type = str(joint_model.type)
        axis = _finite_vector(joint_model.axis, 3, f"{what} <axis xyz>", (1.0, 0.0, 0.0))
        norm = float(np.linalg.norm(axis))
        if joint_type != "fixed":
            if norm < 1e-12:
                raise URDFError(
                    f"{source_name}: {what} has a zero-length <axis xyz=\"{' '.join(map(str, axis))}\">; "
                    "give a non-zero direction, e.g. xyz=\"0 0 1\""
                )
            if abs(norm - 1.0) > 1e-9:
                warnings.append(f"{source_name}: {what} axis {axis.tolist()} is not unit length; normalised")
            axis = axis / norm
        lower, upper = -math.inf, math.inf
        velocity = effort = None
        limit = joint_model.limit
        if limit is not None:
            velocity = _finite_scalar(limit.velocity, f"{what} <limit velocity>")
            effort = _finite_scalar(limit.effort, f"{what} <limit effort>")
        if joint_type in ("revolute", "prismatic"):
            if limit is None:
                warnings.append(f"{source_name}: {what} ({joint_type}) has no <limit>; treated as unlimited")
            else:
                lower = _finite_scalar(limit.lower, f"{what} <limit lower>") or 0.0
                upper = _finite_scalar(limit.upper, f"{what} <limit upper>") or 0.0
                if lower > upper:
                    warnings.append(f"{source_name}: {what} has lower limit {lower} > upper {upper}; swapped them")
                    lower, upper = upper, lower
        mimic = None
        if joint_model.mimic is not None:
            if joint_type not in ("revolute", "continuous", "prismatic"):
                raise URDFError(
                    f"{source_name}: {what} is {joint_type} with <mimic>; only revolute, continuous and prismatic "
                    "joints can mimic"
                )
            multiplier = _finite_scalar(joint_model.mimic.multiplier, f"{what} <mimic multiplier>")
            offset = _finite_scalar(joint_model.mimic.offset, f"{what} <mimic offset>")
            mimic = Mimic(
                joint=str(joint_model.mimic.joint),
                multiplier=1.0 if multiplier is None else multiplier,
                offset=0.0 if offset is None else offset,
            )
        raw.append(
            {
                "name": joint_name, "type": joint_type, "parent": str(joint_model.parent),
                "child": str(joint_model.child), "origin": _origin(joint_model.origin, what),
                "axis": _frozen_array(axis, (3,)), "lower": lower, "upper": upper, "velocity": velocity,
                "effort": effort, "mimic": mimic,
            }
        )
    types = {entry["name"]: entry["type"] for entry in raw}
    for entry in raw:
        mimic = entry["mimic"]
        if mimic is None:
            continue
        leader_type = types.get(mimic.joint)
        if leader_type is None:
            raise URDFError(
                f"{source_name}: joint {entry['name']!r} mimics joint {mimic.joint!r}, which is not defined; "
                "fix <mimic joint=...>"
            )
        if leader_type not in ("revolute", "continuous", "prismatic", "fixed"):
            raise URDFError(
                f"{source_name}: joint {entry['name']!r} mimics {leader_type} joint {mimic.joint!r}; "
                "a mimic leader must be a revolute, continuous or prismatic joint"
            )
        if leader_type == "fixed":
            warnings.append(
                f"{source_name}: joint {entry['name']!r} mimics fixed joint {mimic.joint!r}; it stays at its offset"
            )
    _check_mimic_cycles(raw, source_name)
    joints: list[Joint] = []
    next_dof = 0
    for entry in raw:
        count = 0
        if entry["mimic"] is None:
            count = {"revolute": 1, "continuous": 1, "prismatic": 1, "floating": 6, "planar": 3}.get(entry["type"], 0)
        joints.append(Joint(**entry, dof_indices=tuple(range(next_dof, next_dof + count))))
        next_dof += count
    return joints


def _check_mimic_cycles(raw: list[dict[str, Any]], source_name: str) -> None:
    leader = {entry["name"]: entry["mimic"].joint for entry in raw if entry["mimic"] is not None}
    for start in leader:
        chain = [start]
        current = start
        while current in leader:
            current = leader[current]
            if current in chain:
                cycle = " -> ".join([*chain[chain.index(current):], current])
                raise URDFError(f"{source_name}: mimic joints form a cycle ({cycle}); one of them must be a real DoF")
            chain.append(current)


def _check_tree(robot_name: str, link_names: list[str], joints: list[Joint], source_name: str) -> None:
    parent_of: dict[str, str] = {}
    for joint in joints:
        if joint.child in parent_of:
            raise URDFError(
                f"{source_name}: link {joint.child!r} is the child of two joints ({parent_of[joint.child]!r} and "
                f"{joint.name!r}); a link has at most one parent joint"
            )
        parent_of[joint.child] = joint.name
    roots = [link_name for link_name in link_names if link_name not in parent_of]
    if len(roots) > 1:
        raise URDFError(
            f"{source_name}: robot {robot_name!r} has {len(roots)} root links ({', '.join(roots)}); every link but "
            "one must be a joint's child: connect the extra roots with fixed joints"
        )
    children: dict[str, list[str]] = {link_name: [] for link_name in link_names}
    for joint in joints:
        children[joint.parent].append(joint.child)
    reached: set[str] = set()
    stack = list(roots)
    while stack:
        link_name = stack.pop()
        reached.add(link_name)
        stack.extend(children[link_name])
    unreached = [link_name for link_name in link_names if link_name not in reached]
    if unreached:
        cycle_joints = [joint.name for joint in joints if joint.child in unreached]
        raise URDFError(
            f"{source_name}: joints {', '.join(cycle_joints)} form a cycle (links {', '.join(unreached)} are not "
            "reachable from a root); a URDF must be a tree: remove one joint of the loop"
        )
