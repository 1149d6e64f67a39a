"""The paper's pure names: ``from apollo_blender_core.prelude import *``.

Gives the listings of the APOLLO Blender paper what they use outside Blender: ``ResourcesRootDirectory``
(``.new_from_default()``, ``.get_subdirectory(name).to_chain_numpy()``), ``PathBuf``, and the vectors ``V``, ``V3``,
``V6`` that hold robot states. Blender names (``ChainBlender``, ...) come from
:mod:`apollo_blender_core.prelude_bpy`. Importing this module never imports bpy or rclpy.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path, PosixPath, WindowsPath
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import (
    ApolloBlenderError,
    KinematicsError,
    MeshError,
    RenderError,
    ReplayError,
    SessionError,
    URDDError,
    URDFError,
)
from apollo_blender_core.model.mesh_files import load_mesh
from apollo_blender_core.model.meshes import MeshData
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.urdd import (
    BuildReport,
    Chain,
    ResourcesRootDirectory,
    ResourcesSubDirectory,
    build_urdd,
    robot_from_urdd,
)
from apollo_blender_core.urdd.robots import load_robot

__all__ = [
    "V3",
    "V6",
    "ApolloBlenderError",
    "BuildReport",
    "Chain",
    "KinematicsError",
    "MeshData",
    "MeshError",
    "PathBuf",
    "RenderError",
    "ReplayError",
    "ResourcesRootDirectory",
    "ResourcesSubDirectory",
    "Robot",
    "SessionError",
    "URDDError",
    "URDFError",
    "V",
    "build_urdd",
    "load_mesh",
    "load_robot",
    "read_session",
    "robot_from_urdd",
]


def V(values: ArrayLike) -> NDArray[np.float64]:
    """A state or any vector: ``(n,)`` float64 (the original toolbox's ``V``, as a plain numpy array)."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise KinematicsError(f"V takes a flat list of numbers, got shape {array.shape}")
    return array


def V3(values: ArrayLike) -> NDArray[np.float64]:
    """A 3-vector ``(3,)`` float64."""
    array = V(values)
    if array.shape != (3,):
        raise KinematicsError(f"V3 takes 3 numbers, got {array.shape[0]}")
    return array


def V6(values: ArrayLike) -> NDArray[np.float64]:
    """A 6-vector ``(6,)`` float64."""
    array = V(values)
    if array.shape != (6,):
        raise KinematicsError(f"V6 takes 6 numbers, got {array.shape[0]}")
    return array


# the concrete Path class of this platform (Path itself cannot be subclassed before Python 3.12)
if sys.platform == "win32":
    _PlatformPath = WindowsPath
else:
    _PlatformPath = PosixPath


class PathBuf(_PlatformPath):
    """A ``pathlib.Path`` with the original toolbox's constructors, so ``ResourcesRootDirectory(PathBuf(root))``
    reads as in the paper."""

    @classmethod
    def new_from_default_apollo_robots_dir(cls) -> PathBuf:
        """``$APOLLO_ROBOTS_DIR``, else ``~/Documents/apollo-resources/robots``."""
        return cls(ResourcesRootDirectory.new_from_default().directory)

    @classmethod
    def new_from_home_dir(cls) -> PathBuf:
        return cls(Path.home())

    def append(self, segment: str | os.PathLike[str]) -> PathBuf:
        """This path joined with ``segment`` (which may hold several ``/``-separated parts)."""
        return type(self)(self / segment)

    def to_string(self) -> str:
        return str(self)


if TYPE_CHECKING:
    from apollo_blender_core.session.reader import read_session
else:

    def read_session(*args, **kwargs):
        """:func:`apollo_blender_core.session.read_session`, imported on first use (it loads rosbags' typestores)."""
        from apollo_blender_core.session.reader import read_session

        return read_session(*args, **kwargs)
