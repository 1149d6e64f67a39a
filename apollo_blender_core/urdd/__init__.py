"""Universal Robot Description Directories (URDDs): read both generations of the original APOLLO tools, build new ones.

``ResourcesRootDirectory(path).get_subdirectory(name).to_chain_numpy()`` reads a robot; :func:`build_urdd` writes
one from a URDF. The format and every module we write are described in ``docs/urdd.md``.
"""

from __future__ import annotations

from apollo_blender_core.urdd.build import build_urdd
from apollo_blender_core.urdd.chain import Chain, DOFModule
from apollo_blender_core.urdd.read import (
    DEFAULT_ROOT,
    DEFAULT_ROOT_ENV,
    ResourcesRootDirectory,
    ResourcesSubDirectory,
    robot_from_urdd,
)
from apollo_blender_core.urdd.report import BuildReport, SkippedItem
from apollo_blender_core.urdd.schema import MESH_FORMATS, MESH_MODULE_FOLDERS, MODULE_VERSIONS

__all__ = [
    "DEFAULT_ROOT",
    "DEFAULT_ROOT_ENV",
    "MESH_FORMATS",
    "MESH_MODULE_FOLDERS",
    "MODULE_VERSIONS",
    "BuildReport",
    "Chain",
    "DOFModule",
    "ResourcesRootDirectory",
    "ResourcesSubDirectory",
    "SkippedItem",
    "build_urdd",
    "robot_from_urdd",
]
