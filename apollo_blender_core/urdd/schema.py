"""The on-disk shapes of URDD modules (``<module>/module.json``), as the original APOLLO tools write them.

Two generations exist (see ``docs/urdd.md``):

- ``apollo-resources`` (original_meshes / plain_meshes ``VERSION`` 0.0.1): ``original_meshes_module`` holds one
  optional path per link; mimic joints may own a DoF in ``dof_module``.
- ``apollo-rust`` (original_meshes / plain_meshes ``VERSION`` 0.0.2): ``original_meshes_module`` holds a list of
  paths per link; mimic joints own no DoF. This is the generation :func:`apollo_blender_core.urdd.build_urdd`
  writes, because ``apollo-toolbox-py`` 0.0.13 reads it.

Mesh paths are relative to the resources root (``ur5/mesh_modules/...``). The URDF module mirrors the Rust
``urdf-rs`` serde layout: geometries are externally tagged enums (``{"Mesh": {...}}``), joint types are
capitalised names (``"Revolute"``).
"""

from __future__ import annotations

from typing import TypedDict

# module folder (relative to the robot folder) -> VERSION we write
MODULE_VERSIONS: dict[str, str] = {
    "urdf_module": "0.0.3",
    "dof_module": "0.0.2",
    "chain_module": "0.0.1",
    "connections_module": "0.0.1",
    "bounds_module": "0.0.1",
    "mesh_modules/original_meshes_module": "0.0.2",
    "mesh_modules/plain_meshes_module": "0.0.2",
    "mesh_modules/convex_hull_meshes_module": "0.0.1",
    "mesh_modules/convex_decomposition_meshes_module": "0.0.1",
}

MESH_MODULE_FOLDERS: dict[str, str] = {
    "original": "mesh_modules/original_meshes_module",
    "plain": "mesh_modules/plain_meshes_module",
    "convex_hull": "mesh_modules/convex_hull_meshes_module",
    "convex_decomposition": "mesh_modules/convex_decomposition_meshes_module",
}
"""Mesh kind (as in ``sub.mesh_paths(kind, link_index)``) -> module folder."""

MESH_FORMATS = ("glb", "obj", "stl")
"""Formats of the written mesh modules, in the order :meth:`ResourcesSubDirectory.mesh_paths` prefers them."""

JOINT_TYPES: dict[str, str] = {
    "revolute": "Revolute",
    "continuous": "Continuous",
    "prismatic": "Prismatic",
    "fixed": "Fixed",
    "floating": "Floating",
    "planar": "Planar",
    "spherical": "Spherical",
}
"""URDF joint type -> the URDD's tag."""


class PoseJSON(TypedDict):
    xyz: list[float]
    rpy: list[float]


class MassJSON(TypedDict):
    value: float


class InertiaJSON(TypedDict):
    ixx: float
    ixy: float
    ixz: float
    iyy: float
    iyz: float
    izz: float


class InertialJSON(TypedDict):
    origin: PoseJSON
    mass: MassJSON
    inertia: InertiaJSON


class ColorJSON(TypedDict):
    rgba: list[float]


class TextureJSON(TypedDict):
    filename: str


class MaterialJSON(TypedDict):
    name: str
    color: ColorJSON | None
    texture: TextureJSON | None


class VisualJSON(TypedDict):
    name: str | None
    origin: PoseJSON
    geometry: dict[str, dict[str, object]]  # {"Mesh": {"filename": str, "scale": [3] | None}}, {"Box": ...}, ...
    material: MaterialJSON | None


class CollisionJSON(TypedDict):
    name: str | None
    origin: PoseJSON
    geometry: dict[str, dict[str, object]]


class LinkJSON(TypedDict):
    name: str
    inertial: InertialJSON
    visual: list[VisualJSON]
    collision: list[CollisionJSON]


class LinkRefJSON(TypedDict):
    link: str


class AxisJSON(TypedDict):
    xyz: list[float]


class LimitJSON(TypedDict):
    lower: float
    upper: float
    effort: float
    velocity: float


class DynamicsJSON(TypedDict):
    damping: float
    friction: float


class MimicJSON(TypedDict):
    joint: str
    multiplier: float | None
    offset: float | None


class SafetyControllerJSON(TypedDict):
    soft_lower_limit: float
    soft_upper_limit: float
    k_position: float
    k_velocity: float


class JointJSON(TypedDict):
    name: str
    joint_type: str
    origin: PoseJSON
    parent: LinkRefJSON
    child: LinkRefJSON
    axis: AxisJSON
    limit: LimitJSON
    dynamics: DynamicsJSON | None
    mimic: MimicJSON | None
    safety_controller: SafetyControllerJSON | None


class URDFModuleJSON(TypedDict):
    name: str
    links: list[LinkJSON]
    joints: list[JointJSON]
    materials: list[MaterialJSON]


class DOFModuleJSON(TypedDict):
    num_dofs: int
    dof_idx_to_joint_idx_mapping: list[int]
    joint_idx_to_dof_idxs_mapping: list[list[int]]


class LinkInChainJSON(TypedDict):
    name: str
    link_idx: int
    parent_joint_idx: int | None
    parent_link_idx: int | None
    children_joint_idxs: list[int]
    children_link_idxs: list[int]


class JointInChainJSON(TypedDict):
    joint_name: str
    joint_idx: int
    parent_link_name: str
    parent_link_idx: int
    child_link_name: str
    child_link_idx: int


class ChainModuleJSON(TypedDict):
    links_in_chain: list[LinkInChainJSON]
    joints_in_chain: list[JointInChainJSON]
    kinematic_hierarchy: list[list[int]]
    root_idx: int


class ConnectionsModuleJSON(TypedDict):
    # [i][j]: link indices from link i down to link j (excluding i, or [i] when i == j); None when j is not below i
    link_connection_paths: list[list[list[int] | None]]


class BoundsModuleJSON(TypedDict):
    bounds: list[list[float]]
    dof_lower_bounds: list[float]
    dof_upper_bounds: list[float]


class OriginalMeshesModuleJSON(TypedDict):
    # apollo-rust: list per link; apollo-resources: one optional path per link (str | None)
    link_mesh_relative_paths: list[list[str]]


class PlainMeshesModuleJSON(TypedDict):
    stl_link_mesh_relative_paths: list[str | None]
    obj_link_mesh_relative_paths: list[str | None]
    glb_link_mesh_relative_paths: list[str | None]


class ConvexDecompositionMeshesModuleJSON(TypedDict):
    stl_link_mesh_relative_paths: list[list[str]]
    obj_link_mesh_relative_paths: list[list[str]]
    glb_link_mesh_relative_paths: list[list[str]]
