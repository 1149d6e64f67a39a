"""The elements of a robot model: frozen dataclasses for URDF geometries, visuals, collisions, links and joints.

Arrays are read-only float64; classes holding arrays compare by identity (``eq=False``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "FLOATING_AXES",
    "PLANAR_AXES",
    "Collision",
    "FloatArray",
    "Geometry",
    "Joint",
    "Link",
    "Mimic",
    "Visual",
    "frozen_array",
]

FLOATING_AXES = ("x", "y", "z", "roll", "pitch", "yaw")
"""Suffixes of a floating joint's six DoF names, in state-vector order."""
PLANAR_AXES = ("x", "y", "yaw")
"""Suffixes of a planar joint's three DoF names, in state-vector order."""


def frozen_array(values: npt.ArrayLike, shape: tuple[int, ...]) -> FloatArray:
    """``values`` as a read-only float64 array of ``shape``."""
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
    scale: FloatArray = field(default_factory=lambda: frozen_array((1.0, 1.0, 1.0), (3,)))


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
