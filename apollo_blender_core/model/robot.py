"""The :class:`Robot`: a tree of links and joints (:mod:`apollo_blender_core.model.elements`), its state vector and
its kinematics.

Degrees of freedom follow URDF joint order. Revolute, continuous and prismatic joints own one DoF named after the
joint; mimic joints own none; a floating joint ``j`` owns six, ``j/x, j/y, j/z, j/roll, j/pitch, j/yaw``
(translation in the joint frame, then fixed-axis roll-pitch-yaw as in URDF ``rpy``); a planar joint ``j`` owns
three, ``j/x, j/y, j/yaw`` (translation in the plane normal to its axis, then rotation about the axis; the plane's
x direction is the coordinate axis least aligned with the joint axis, made orthogonal to it).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from functools import cached_property
from pathlib import Path

import numpy as np
import numpy.typing as npt

from apollo_blender_core.errors import KinematicsError, URDFError
from apollo_blender_core.model.elements import FLOATING_AXES, PLANAR_AXES, FloatArray, Joint, Link, frozen_array
from apollo_blender_core.model.ik import IKResult, solve_ik
from apollo_blender_core.model.kinematics import KinematicTree

__all__ = ["Robot"]

_log = logging.getLogger(__name__)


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
        self.lower: FloatArray = frozen_array(lower, (self.num_dofs,))
        self.upper: FloatArray = frozen_array(upper, (self.num_dofs,))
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
        """Joint values that put ``link`` at ``T_target (4, 4)`` (root frame); see :func:`ik.solve_ik`."""
        return solve_ik(
            self._tree, link, T_target, q0=q0, position_only=position_only, tol=tol,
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
