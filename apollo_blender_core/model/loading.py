"""Loading a :class:`Robot` from URDF: a ``.urdf``/``.xacro`` file or URDF XML text (URDDs are the urdd layer's).

The parsed ``urdf_parser_py`` model is checked element by element (finite numbers, unique names, defined links,
mimic leaders, one tree) and turned into the frozen elements of :mod:`apollo_blender_core.model.elements`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from apollo_blender_core.errors import URDFError
from apollo_blender_core.model.elements import (
    Collision,
    FloatArray,
    Geometry,
    Joint,
    Link,
    Mimic,
    Visual,
    frozen_array,
)
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.model.transforms import transform_from_xyz_rpy
from apollo_blender_core.model.urdf import parse_urdf_text, read_urdf_source, resolve_mesh_uri

__all__ = ["load_urdf_robot"]


def load_urdf_robot(
    source: str | os.PathLike[str],
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> Robot:
    """Load a robot from a URDF/xacro file or URDF XML text.

    Args:
        source: a ``.urdf``/``.xml``/``.xacro`` path, or URDF XML text.
        package_paths: ROS package name -> folder, searched first for ``package://`` URIs and ``$(find ...)``.
        xacro_args: ``$(arg name)`` values for ``.xacro`` sources.

    Raises:
        URDFError: the source cannot be read or describes no valid kinematic tree (the message names the
            element and how to fix it). Missing meshes are warnings, not errors.
    """
    if isinstance(source, str) and not source.strip():
        raise URDFError("got an empty string for a robot; pass a URDF/xacro path or URDF XML text")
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


def _finite_vector(values: npt.ArrayLike | None, length: int, what: str, default: Sequence[float]) -> FloatArray:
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
    return frozen_array(transform_from_xyz_rpy(xyz, rpy), (4, 4))


def _finite_scalar(value: float | None, what: str) -> float | None:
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
            return Geometry(kind="mesh", uri=uri, path=self._cache[uri], scale=frozen_array(scale, (3,)))
        if isinstance(shape, urdf_module.Box):
            size = _finite_vector(shape.size, 3, f"{what} <box size>", (0.0, 0.0, 0.0))
            return Geometry(kind="box", size=frozen_array(size, (3,)))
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
                    rgba=None if rgba is None else frozen_array(rgba, (4,)),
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
    parsed: list[Joint] = []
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
        parsed.append(
            Joint(
                name=joint_name, type=joint_type, parent=str(joint_model.parent), child=str(joint_model.child),
                origin=_origin(joint_model.origin, what), axis=frozen_array(axis, (3,)), lower=lower, upper=upper,
                velocity=velocity, effort=effort, mimic=mimic,
            )
        )
    types = {joint.name: joint.type for joint in parsed}
    for joint in parsed:
        if joint.mimic is None:
            continue
        leader_type = types.get(joint.mimic.joint)
        if leader_type is None:
            raise URDFError(
                f"{source_name}: joint {joint.name!r} mimics joint {joint.mimic.joint!r}, which is not defined; "
                "fix <mimic joint=...>"
            )
        if leader_type not in ("revolute", "continuous", "prismatic", "fixed"):
            raise URDFError(
                f"{source_name}: joint {joint.name!r} mimics {leader_type} joint {joint.mimic.joint!r}; "
                "a mimic leader must be a revolute, continuous or prismatic joint"
            )
        if leader_type == "fixed":
            warnings.append(
                f"{source_name}: joint {joint.name!r} mimics fixed joint {joint.mimic.joint!r}; it stays at its offset"
            )
    _check_mimic_cycles(parsed, source_name)
    joints: list[Joint] = []
    next_dof = 0
    for joint in parsed:
        count = 0
        if joint.mimic is None:
            count = {"revolute": 1, "continuous": 1, "prismatic": 1, "floating": 6, "planar": 3}.get(joint.type, 0)
        joints.append(replace(joint, dof_indices=tuple(range(next_dof, next_dof + count))))
        next_dof += count
    return joints


def _check_mimic_cycles(joints: list[Joint], source_name: str) -> None:
    leader = {joint.name: joint.mimic.joint for joint in joints if joint.mimic is not None}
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
