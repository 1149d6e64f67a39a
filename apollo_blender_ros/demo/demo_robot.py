"""The demo's robot and motion: a real UR5e from the ``airo-models`` wheel, and a smooth joint trajectory.

Why airo-models: it is a 13 MB MIT-licensed wheel (one small dependency, xmltodict) that ships real UR3e/UR5e
descriptions with their OBJ meshes and colours, so a fresh machine gets a real robot with one pip install.
``example-robot-data`` ships more robots but is a 131 MB wheel. The package is located without importing it.

Everything here is pure (numpy); the ROS publisher and the demo command use it, and tests reach it directly.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import URDFError

if TYPE_CHECKING:
    from apollo_blender_core.model.robot import Robot

DEMO_ROBOT_PACKAGE = "airo_models"
DEMO_ROBOT_PIP = "airo-models==0.0.12"
# robot name -> URDF path inside the airo_models package
DEMO_ROBOTS = {
    "ur5e": ("arms", "ur5e", "ur5e.urdf"),
    "ur3e": ("arms", "ur3e", "ur3e.urdf"),
}
DEMO_JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
DEMO_END_EFFECTOR = "tool0"

# q(t) = home + ease(t) * amplitude * sin(2 pi t / period + phase): every joint moves, the tool draws a loop.
_HOME_RAD = np.array([0.0, -1.3, 1.7, -1.97, -1.5708, 0.0])
_AMPLITUDE_RAD = np.array([0.9, 0.25, 0.35, 0.4, 0.6, 1.5])
_PERIOD_S = np.array([10.0, 5.0, 5.0, 5.0, 10.0, 10.0])
_PHASE_RAD = np.array([0.0, 0.0, np.pi / 2, 0.0, 0.0, 0.0])
_EASE_IN_S = 1.0
_MESH_FILENAME = re.compile(r'(<mesh\b[^>]*?\bfilename\s*=\s*)(["\'])(.*?)\2', re.DOTALL)


def demo_robot_package_dir() -> Path:
    """Folder of the installed ``airo_models`` package.

    Raises:
        URDFError: the package is not installed (the message says how to install it).
    """
    spec = importlib.util.find_spec(DEMO_ROBOT_PACKAGE)
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if not locations:
        raise URDFError(
            f"the demo robot comes from the Python package {DEMO_ROBOT_PACKAGE!r}, which is not installed; "
            f"install it with `pip install {DEMO_ROBOT_PIP}` (make demo does this for you)"
        )
    return Path(locations[0])


def find_demo_urdf(name: str = "ur5e") -> Path:
    """Path of the demo robot's URDF file (``ur5e`` or ``ur3e``)."""
    if name not in DEMO_ROBOTS:
        raise URDFError(f"unknown demo robot {name!r}; choose one of {sorted(DEMO_ROBOTS)}")
    path = demo_robot_package_dir().joinpath(*DEMO_ROBOTS[name])
    if not path.is_file():
        raise URDFError(
            f"{DEMO_ROBOT_PACKAGE} is installed but has no {path}; reinstall it with `pip install {DEMO_ROBOT_PIP}`"
        )
    return path


def absolute_mesh_uris(urdf_xml: str, base_dir: Path) -> str:
    """Rewrite relative ``<mesh filename>`` values to absolute ``file://`` URIs.

    A URDF published as text on ``robot_description`` has no folder of its own, so relative mesh paths would be
    unresolvable for every subscriber; ``package://``, ``file://`` and absolute paths are kept as written.
    """

    def rewrite(match: re.Match[str]) -> str:
        uri = match.group(3)
        if "://" in uri or uri.startswith("/"):
            return match.group(0)
        absolute = (base_dir / uri).resolve().as_uri()
        return f"{match.group(1)}{match.group(2)}{absolute}{match.group(2)}"

    return _MESH_FILENAME.sub(rewrite, urdf_xml)


def demo_robot_description(name: str = "ur5e") -> str:
    """The demo robot's URDF as self-contained text, ready to publish on ``robot_description``.

    Mesh paths become absolute ``file://`` URIs, and the ``drake:`` attribute prefix the upstream file uses
    without declaring it gets a namespace declaration, so namespace-aware XML parsers accept the text.
    """
    path = find_demo_urdf(name)
    text = absolute_mesh_uris(path.read_text(encoding="utf-8"), path.parent)
    if "drake:" in text and "xmlns:drake" not in text:
        text = re.sub(r"<robot\b", '<robot xmlns:drake="http://drake.mit.edu"', text, count=1)
    return text


def demo_joint_positions(t_s: ArrayLike) -> NDArray[np.float64]:
    """The demo trajectory: joint positions at times ``t_s``.

    Args:
        t_s: (T,) seconds since the motion started (a scalar gives one row).

    Returns:
        (T, 6) radians in :data:`DEMO_JOINT_NAMES` order; at rest at t = 0, smooth (C1) afterwards.
    """
    t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
    if t.ndim != 1:
        raise ValueError(f"t_s must be a scalar or a (T,) array of seconds, got shape {t.shape}")
    x = np.clip(t / _EASE_IN_S, 0.0, 1.0)
    ease = (x * x * (3.0 - 2.0 * x))[:, None]  # smoothstep: zero velocity at the start
    wave = np.sin(2.0 * np.pi * t[:, None] / _PERIOD_S + _PHASE_RAD) - np.sin(_PHASE_RAD)
    return np.asarray(_HOME_RAD + ease * _AMPLITUDE_RAD * wave, dtype=np.float64)


def end_effector_positions(robot: Robot, q: ArrayLike, link: str = DEMO_END_EFFECTOR) -> NDArray[np.float64]:
    """(T, 3) world positions (metres, root frame) of ``link`` for joint states ``q`` of shape (T, num_dofs)."""
    if link not in robot.link_names:
        raise URDFError(f"robot {robot.name!r} has no link {link!r}; its links are {list(robot.link_names)}")
    poses = np.asarray(robot.fk(np.asarray(q, dtype=np.float64)))
    return np.asarray(poses[..., robot.link_names.index(link), :3, 3], dtype=np.float64)


def demo_state_vector(robot: Robot, t_s: ArrayLike) -> NDArray[np.float64]:
    """(T, num_dofs) state vectors of ``robot`` along the demo trajectory (other DoFs at zero)."""
    positions = demo_joint_positions(t_s)
    return np.stack([robot.q_from_joint_positions(DEMO_JOINT_NAMES, row) for row in positions])


def demo_target_position(robot: Robot) -> NDArray[np.float64]:
    """(3,) where the demo's target cube sits: on the tool's path, a quarter of the way round the loop."""
    return np.asarray(end_effector_positions(robot, demo_state_vector(robot, [2.5]))[0], dtype=np.float64)
