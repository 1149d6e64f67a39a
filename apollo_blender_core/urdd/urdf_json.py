"""The URDD ``urdf_module``: from a :class:`~apollo_blender_core.model.robot.Robot` to JSON, and back to URDF XML.

The JSON follows the Rust ``urdf-rs`` serde layout the original tools write (``schema.URDFModuleJSON``). Reading
goes through URDF XML so that a URDD robot is validated and assembled by the same code as any URDF
(:func:`apollo_blender_core.model.robot.load_robot`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from apollo_blender_core.errors import URDDError
from apollo_blender_core.model.elements import FloatArray, Geometry, Visual
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.model.transforms import matrix_to_rpy
from apollo_blender_core.urdd.schema import (
    JOINT_TYPES,
    CollisionJSON,
    ColorJSON,
    InertialJSON,
    JointJSON,
    LinkJSON,
    MaterialJSON,
    PoseJSON,
    TextureJSON,
    URDFModuleJSON,
    VisualJSON,
)

_URDF_JOINT_TYPES = {tag: name for name, tag in JOINT_TYPES.items()}


def _pose(T: FloatArray) -> PoseJSON:
    mat = np.asarray(T, dtype=np.float64)
    return {"xyz": [float(x) for x in mat[:3, 3]], "rpy": [float(x) for x in matrix_to_rpy(mat[:3, :3])]}


def _zero_pose() -> PoseJSON:
    return {"xyz": [0.0, 0.0, 0.0], "rpy": [0.0, 0.0, 0.0]}


def _geometry_json(geometry: Geometry) -> dict[str, dict[str, object]]:
    kind = geometry.kind
    if kind == "mesh":
        scale = np.asarray(geometry.scale, dtype=np.float64)
        scale_json = None if np.allclose(scale, 1.0) else [float(s) for s in scale]
        return {"Mesh": {"filename": str(geometry.uri), "scale": scale_json}}
    if kind == "box":
        return {"Box": {"size": [float(s) for s in np.asarray(geometry.size, dtype=np.float64)]}}
    if kind == "cylinder":
        return {"Cylinder": {"radius": _finite_or_zero(geometry.radius), "length": _finite_or_zero(geometry.length)}}
    if kind == "capsule":
        return {"Capsule": {"radius": _finite_or_zero(geometry.radius), "length": _finite_or_zero(geometry.length)}}
    if kind == "sphere":
        return {"Sphere": {"radius": _finite_or_zero(geometry.radius)}}
    raise URDDError(f"geometry kind {kind!r} has no URDD form; expected mesh, box, cylinder, capsule or sphere")


def _inertial_json(link_model: Any) -> InertialJSON:
    inertial = None if link_model is None else getattr(link_model, "inertial", None)
    if inertial is None:
        zero = {"ixx": 0.0, "ixy": 0.0, "ixz": 0.0, "iyy": 0.0, "iyz": 0.0, "izz": 0.0}
        return {"origin": _zero_pose(), "mass": {"value": 0.0}, "inertia": zero}  # type: ignore[typeddict-item]
    origin = inertial.origin
    pose: PoseJSON = _zero_pose()
    if origin is not None:
        pose = {
            "xyz": [float(v) for v in (origin.xyz or (0, 0, 0))],
            "rpy": [float(v) for v in (origin.rpy or (0, 0, 0))],
        }
    inertia = inertial.inertia
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    values = {n: float(getattr(inertia, n, 0.0) or 0.0) if inertia is not None else 0.0 for n in names}
    return {
        "origin": pose,
        "mass": {"value": float(inertial.mass or 0.0)},
        "inertia": values,  # type: ignore[typeddict-item]
    }


def _material_json(visual: Visual) -> MaterialJSON:
    rgba: ColorJSON | None = None if visual.rgba is None else {"rgba": [float(c) for c in visual.rgba]}
    texture: TextureJSON | None = None
    if visual.texture:
        texture = {"filename": str(visual.texture)}
    return {"name": visual.material_name or "", "color": rgba, "texture": texture}


def robot_to_urdf_module(robot: Robot) -> URDFModuleJSON:
    """The ``urdf_module`` of ``robot``: links and joints in the robot's (URDF) order.

    Inertials, dynamics, safety controllers and robot-level materials, which the robot model does not keep, are
    read from ``robot.urdf_xml``.
    """
    model = _parse_extras(robot.urdf_xml)
    link_models = {str(link.name): link for link in (model.links if model is not None else ())}
    joint_models = {str(joint.name): joint for joint in (model.joints if model is not None else ())}
    links: list[LinkJSON] = []
    for link in robot.links:
        visuals: list[VisualJSON] = [
            {
                "name": visual.name,
                "origin": _pose(visual.origin),
                "geometry": _geometry_json(visual.geometry),
                "material": _material_json(visual),
            }
            for visual in link.visuals
        ]
        collisions: list[CollisionJSON] = [
            {"name": collision.name, "origin": _pose(collision.origin), "geometry": _geometry_json(collision.geometry)}
            for collision in link.collisions
        ]
        links.append(
            {
                "name": link.name,
                "inertial": _inertial_json(link_models.get(link.name)),
                "visual": visuals,
                "collision": collisions,
            }
        )
    joints: list[JointJSON] = []
    for joint in robot.joints:
        joint_model = joint_models.get(joint.name)
        joint_type = JOINT_TYPES.get(joint.type)
        if joint_type is None:
            raise URDDError(f"joint {joint.name!r} has type {joint.type!r}, which a URDD cannot hold")
        limit = getattr(joint_model, "limit", None)
        dynamics = getattr(joint_model, "dynamics", None)
        safety = getattr(joint_model, "safety_controller", None)
        axis = [0.0, 0.0, 0.0] if joint.type == "fixed" else [float(a) for a in joint.axis]
        joints.append(
            {
                "name": joint.name,
                "joint_type": joint_type,
                "origin": _pose(joint.origin),
                "parent": {"link": joint.parent},
                "child": {"link": joint.child},
                "axis": {"xyz": axis},
                "limit": {
                    "lower": _finite_or_zero(joint.lower),
                    "upper": _finite_or_zero(joint.upper),
                    "effort": _finite_or_zero(getattr(limit, "effort", None) if limit is not None else joint.effort),
                    "velocity": _finite_or_zero(
                        getattr(limit, "velocity", None) if limit is not None else joint.velocity
                    ),
                },
                "dynamics": None
                if dynamics is None
                else {
                    "damping": _finite_or_zero(dynamics.damping),
                    "friction": _finite_or_zero(dynamics.friction),
                },
                "mimic": None
                if joint.mimic is None
                else {
                    "joint": joint.mimic.joint,
                    "multiplier": float(joint.mimic.multiplier),
                    "offset": float(joint.mimic.offset),
                },
                "safety_controller": None
                if safety is None
                else {
                    "soft_lower_limit": _finite_or_zero(safety.soft_lower_limit),
                    "soft_upper_limit": _finite_or_zero(safety.soft_upper_limit),
                    "k_position": _finite_or_zero(safety.k_position),
                    "k_velocity": _finite_or_zero(safety.k_velocity),
                },
            }
        )
    materials: list[MaterialJSON] = []
    for material in (model.materials or ()) if model is not None else ():
        color = getattr(material, "color", None)
        texture = getattr(material, "texture", None)
        materials.append(
            {
                "name": str(material.name or ""),
                "color": None if color is None or color.rgba is None else {"rgba": [float(c) for c in color.rgba]},
                "texture": None if texture is None or not texture.filename else {"filename": str(texture.filename)},
            }
        )
    return {"name": robot.name, "links": links, "joints": joints, "materials": materials}


def urdf_module_to_xml(
    module: Mapping[str, Any], *, mesh_files: Mapping[tuple[int, int], Path] | None = None, source: str = "URDD"
) -> str:
    """URDF XML text for a ``urdf_module`` dict.

    Args:
        module: the parsed ``urdf_module/module.json``.
        mesh_files: ``(link index, visual index) -> file`` to use instead of the URI written in the module (the
            URDD's own copies of the original meshes).
        source: named in error messages.

    Raises:
        URDDError: a field is missing or of the wrong type.
    """
    overrides = mesh_files or {}
    try:
        robot = etree.Element("robot", name=str(module["name"]))
        for material in module.get("materials") or ():
            _material_xml(robot, material)
        for link_index, link in enumerate(module["links"]):
            link_el = etree.SubElement(robot, "link", name=str(link["name"]))
            inertial = link.get("inertial")
            if inertial is not None:
                inertial_el = etree.SubElement(link_el, "inertial")
                _origin_xml(inertial_el, inertial.get("origin"))
                etree.SubElement(inertial_el, "mass", value=_num(inertial["mass"]["value"]))
                etree.SubElement(inertial_el, "inertia", {k: _num(v) for k, v in inertial["inertia"].items()})
            for visual_index, visual in enumerate(link.get("visual") or ()):
                visual_el = etree.SubElement(link_el, "visual")
                if visual.get("name"):
                    visual_el.set("name", str(visual["name"]))
                _origin_xml(visual_el, visual.get("origin"))
                _geometry_xml(visual_el, visual["geometry"], overrides.get((link_index, visual_index)))
                material = visual.get("material")
                if material and (material.get("name") or material.get("color") or material.get("texture")):
                    _material_xml(visual_el, material)
            for collision in link.get("collision") or ():
                collision_el = etree.SubElement(link_el, "collision")
                if collision.get("name"):
                    collision_el.set("name", str(collision["name"]))
                _origin_xml(collision_el, collision.get("origin"))
                _geometry_xml(collision_el, collision["geometry"], None)
        for joint in module["joints"]:
            _joint_xml(robot, joint)
    except (KeyError, TypeError, AttributeError) as exc:
        raise URDDError(
            f"{source}: urdf_module/module.json is malformed ({type(exc).__name__}: {exc}); "
            "rebuild the URDD with `apollo-blender urdd build`"
        ) from None
    return str(etree.tostring(robot, encoding="unicode", pretty_print=True))


def _joint_xml(robot: Any, joint: Mapping[str, Any]) -> None:
    joint_type = _URDF_JOINT_TYPES.get(str(joint["joint_type"]))
    if joint_type is None:
        raise URDDError(f"joint {joint['name']!r} has an unknown joint_type {joint['joint_type']!r}")
    if joint_type == "spherical":
        raise URDDError(f"joint {joint['name']!r} is Spherical, which URDF (and so this robot model) cannot hold")
    joint_el = etree.SubElement(robot, "joint", name=str(joint["name"]), type=joint_type)
    _origin_xml(joint_el, joint.get("origin"))
    etree.SubElement(joint_el, "parent", link=str(joint["parent"]["link"]))
    etree.SubElement(joint_el, "child", link=str(joint["child"]["link"]))
    axis = joint.get("axis")
    if axis is not None and joint_type != "fixed" and any(float(a) != 0.0 for a in axis["xyz"]):
        etree.SubElement(joint_el, "axis", xyz=" ".join(_num(a) for a in axis["xyz"]))
    limit = joint.get("limit")
    if limit is not None and joint_type in ("revolute", "prismatic", "continuous"):
        attributes = {"effort": _num(limit.get("effort", 0.0)), "velocity": _num(limit.get("velocity", 0.0))}
        if joint_type != "continuous":
            attributes.update(lower=_num(limit.get("lower", 0.0)), upper=_num(limit.get("upper", 0.0)))
        etree.SubElement(joint_el, "limit", attributes)
    dynamics = joint.get("dynamics")
    if dynamics:
        etree.SubElement(joint_el, "dynamics", damping=_num(dynamics["damping"]), friction=_num(dynamics["friction"]))
    mimic = joint.get("mimic")
    if mimic:
        mimic_el = etree.SubElement(joint_el, "mimic", joint=str(mimic["joint"]))
        if mimic.get("multiplier") is not None:
            mimic_el.set("multiplier", _num(mimic["multiplier"]))
        if mimic.get("offset") is not None:
            mimic_el.set("offset", _num(mimic["offset"]))
    safety = joint.get("safety_controller")
    if safety:
        etree.SubElement(joint_el, "safety_controller", {k: _num(v) for k, v in safety.items()})


def _origin_xml(parent: Any, origin: Mapping[str, Sequence[float]] | None) -> None:
    if origin is None:
        return
    etree.SubElement(
        parent, "origin", xyz=" ".join(_num(v) for v in origin["xyz"]), rpy=" ".join(_num(v) for v in origin["rpy"])
    )


def _geometry_xml(parent: Any, geometry: Mapping[str, Mapping[str, Any]], mesh_file: Path | None) -> None:
    if len(geometry) != 1:
        raise URDDError(f"a geometry must have exactly one tag (Mesh, Box, ...), got {sorted(geometry)}")
    (tag, fields), = geometry.items()
    geometry_el = etree.SubElement(parent, "geometry")
    if tag == "Mesh":
        filename = str(mesh_file) if mesh_file else str(fields["filename"])
        mesh_el = etree.SubElement(geometry_el, "mesh", filename=filename)
        if fields.get("scale") is not None:
            mesh_el.set("scale", " ".join(_num(s) for s in fields["scale"]))
    elif tag == "Box":
        etree.SubElement(geometry_el, "box", size=" ".join(_num(s) for s in fields["size"]))
    elif tag in ("Cylinder", "Capsule"):
        etree.SubElement(geometry_el, tag.lower(), radius=_num(fields["radius"]), length=_num(fields["length"]))
    elif tag == "Sphere":
        etree.SubElement(geometry_el, "sphere", radius=_num(fields["radius"]))
    else:
        raise URDDError(f"unknown geometry tag {tag!r}; expected Mesh, Box, Cylinder, Capsule or Sphere")


def _material_xml(parent: Any, material: Mapping[str, Any]) -> None:
    material_el = etree.SubElement(parent, "material", name=str(material.get("name") or ""))
    color = material.get("color")
    if color:
        etree.SubElement(material_el, "color", rgba=" ".join(_num(c) for c in color["rgba"]))
    texture = material.get("texture")
    if texture:
        etree.SubElement(material_el, "texture", filename=str(texture["filename"]))


def _parse_extras(xml: str) -> Any:
    """The urdf_parser_py model of a robot's sanitised XML (inertials, dynamics, materials), or None."""
    if not xml:
        return None
    from apollo_blender_core.model.urdf import parse_urdf_text

    return parse_urdf_text(xml, "robot").model


def _num(value: Any) -> str:
    return repr(float(value))


def _finite_or_zero(value: Any) -> float:
    if value is None:
        return 0.0
    number = float(value)
    return number if math.isfinite(number) else 0.0
