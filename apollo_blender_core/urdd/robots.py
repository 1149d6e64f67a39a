"""Loading a robot from any of its descriptions: a URDF/xacro file, URDF XML text, or a URDD robot folder."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from apollo_blender_core.errors import URDFError
from apollo_blender_core.model.loading import load_urdf_robot
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.urdd.read import robot_from_urdd

__all__ = ["load_robot"]


def load_robot(
    source: str | os.PathLike[str],
    *,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    xacro_args: Mapping[str, str] | None = None,
) -> Robot:
    """Load a robot from a URDF/xacro file, URDF XML text, or a URDD robot folder.

    A folder holding ``urdf_module/module.json`` is read by :func:`~apollo_blender_core.urdd.read.robot_from_urdd`;
    any other source by :func:`~apollo_blender_core.model.loading.load_urdf_robot`, which describes the arguments.

    Raises:
        URDFError: the source cannot be read, is another folder, or describes no valid kinematic tree.
        URDDError: the folder is a URDD robot that cannot be read.
    """
    is_text = isinstance(source, str) and (not source.strip() or source.lstrip().startswith("<"))
    folder = None if is_text else Path(source).expanduser()
    if folder is not None and folder.is_dir():
        if (folder / "urdf_module" / "module.json").is_file():
            return robot_from_urdd(folder, package_paths=package_paths)
        raise URDFError(
            f"{str(folder)!r} is a folder but not a URDD robot folder (no urdf_module/module.json); "
            "pass the .urdf or .xacro file inside it"
        )
    return load_urdf_robot(source, package_paths=package_paths, xacro_args=xacro_args)
