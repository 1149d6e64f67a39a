"""A URDD robot as a kinematic chain: the URDD's own modules drive forward kinematics, in its DoF layout.

The state vector is the URDD's (``dof_module``): in an ``apollo-resources`` URDD a mimic joint may own a DoF, which
is then ignored (the joint follows its leader, as in the original tools). :meth:`Chain.robot_q` converts a URDD
state to the :class:`~apollo_blender_core.model.robot.Robot` state vector and :meth:`Chain.urdd_q` back.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from apollo_blender_core.errors import KinematicsError, URDDError
from apollo_blender_core.model.robot import Robot
from apollo_blender_core.model.transforms import axis_angle_to_matrix, rpy_to_matrix, transform_from_xyz_rpy
from apollo_blender_core.urdd.schema import ChainModuleJSON, DOFModuleJSON, URDFModuleJSON

FloatArray = NDArray[np.float64]


class URDDModules(Protocol):
    """What a :class:`Chain` reads of a URDD robot (:class:`~apollo_blender_core.urdd.read.ResourcesSubDirectory`)."""

    @property
    def name(self) -> str: ...
    @property
    def robot(self) -> Robot: ...

    def to_urdf_module(self) -> URDFModuleJSON: ...
    def to_chain_module(self) -> ChainModuleJSON: ...
    def to_dof_module(self) -> DOFModuleJSON: ...

# DoFs each joint type takes in a URDD state vector
_DOF_COUNTS = {"Revolute": 1, "Continuous": 1, "Prismatic": 1, "Fixed": 0, "Floating": 6, "Planar": 2, "Spherical": 3}


@dataclass(frozen=True)
class DOFModule:
    """``dof_module``: which state entries drive which joint."""

    num_dofs: int
    dof_idx_to_joint_idx_mapping: tuple[int, ...]
    joint_idx_to_dof_idxs_mapping: tuple[tuple[int, ...], ...]


class Chain:
    """Forward kinematics of a URDD robot, batched in numpy.

    Attributes:
        urdd: the :class:`~apollo_blender_core.urdd.read.ResourcesSubDirectory` it was read from.
        dof_module: ``num_dofs`` and the DoF <-> joint mappings.
        urdf_module, chain_module: the parsed modules (dicts as on disk).
        link_names, joint_names: in ``urdf_module`` order (the URDF's).
    """

    def __init__(self, urdd: URDDModules) -> None:
        self.urdd = urdd
        self.urdf_module: URDFModuleJSON = urdd.to_urdf_module()
        self.chain_module: ChainModuleJSON = urdd.to_chain_module()
        dof = urdd.to_dof_module()
        try:
            self.dof_module = DOFModule(
                num_dofs=int(dof["num_dofs"]),
                dof_idx_to_joint_idx_mapping=tuple(int(i) for i in dof["dof_idx_to_joint_idx_mapping"]),
                joint_idx_to_dof_idxs_mapping=tuple(
                    tuple(int(i) for i in idxs) for idxs in dof["joint_idx_to_dof_idxs_mapping"]
                ),
            )
            self.link_names: tuple[str, ...] = tuple(str(link["name"]) for link in self.urdf_module["links"])
            self.joint_names: tuple[str, ...] = tuple(str(joint["name"]) for joint in self.urdf_module["joints"])
            self._prepare()
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise URDDError(
                f"URDD {urdd.name!r} has inconsistent urdf/dof/chain modules ({type(exc).__name__}: {exc}); "
                "rebuild it with `apollo-blender urdd build`"
            ) from None

    def __repr__(self) -> str:
        return f"Chain({self.urdd.name!r}, links={len(self.link_names)}, num_dofs={self.num_dofs})"

    @property
    def num_dofs(self) -> int:
        return self.dof_module.num_dofs

    @cached_property
    def robot(self) -> Robot:
        """The :class:`~apollo_blender_core.model.robot.Robot` of the same URDD (built on first use)."""
        return self.urdd.robot

    def _prepare(self) -> None:
        joints = self.urdf_module["joints"]
        if len(self.dof_module.joint_idx_to_dof_idxs_mapping) != len(joints):
            raise URDDError(
                f"URDD {self.urdd.name!r}: dof_module maps {len(self.dof_module.joint_idx_to_dof_idxs_mapping)} "
                f"joints but urdf_module has {len(joints)}"
            )
        joint_index = {name: i for i, name in enumerate(self.joint_names)}
        self._origins = np.stack(
            [transform_from_xyz_rpy(j["origin"]["xyz"], j["origin"]["rpy"]) for j in joints]
        ) if joints else np.zeros((0, 4, 4))
        self._axes = np.array([j["axis"]["xyz"] for j in joints], dtype=np.float64).reshape(-1, 3)
        self._types = [str(j["joint_type"]) for j in joints]
        # per joint: (the dofs that drive it, multiplier, offset); a mimic joint is driven by its leader's dofs
        self._drive: list[tuple[tuple[int, ...], float, float]] = []
        for i, joint in enumerate(joints):
            if self._types[i] not in _DOF_COUNTS:
                raise URDDError(f"joint {joint['name']!r} has an unknown joint_type {self._types[i]!r}")
            mimic = joint.get("mimic")
            if mimic:
                leader = joint_index.get(str(mimic["joint"]))
                if leader is None:
                    raise URDDError(f"joint {joint['name']!r} mimics {mimic['joint']!r}, which is not a joint")
                multiplier_value = mimic.get("multiplier")
                offset_value = mimic.get("offset")
                multiplier = 1.0 if multiplier_value is None else float(multiplier_value)
                offset = 0.0 if offset_value is None else float(offset_value)
                self._drive.append((self.dof_module.joint_idx_to_dof_idxs_mapping[leader], multiplier, offset))
            else:
                self._drive.append((self.dof_module.joint_idx_to_dof_idxs_mapping[i], 1.0, 0.0))
            expected = _DOF_COUNTS[self._types[i]]
            if self._types[i] != "Fixed" and len(self._drive[i][0]) != expected:
                raise URDDError(
                    f"joint {joint['name']!r} ({self._types[i]}) is driven by {len(self._drive[i][0])} DoFs, "
                    f"expected {expected}"
                )
        links_in_chain = self.chain_module["links_in_chain"]
        self._order: list[tuple[int, int, int]] = []  # (link, parent link, parent joint), parents first
        for layer in self.chain_module["kinematic_hierarchy"][1:]:
            for link_idx in layer:
                entry = links_in_chain[link_idx]
                if entry["parent_joint_idx"] is None or entry["parent_link_idx"] is None:
                    continue
                self._order.append((int(link_idx), int(entry["parent_link_idx"]), int(entry["parent_joint_idx"])))
        self.root_index = int(self.chain_module["root_idx"])

    def fk(self, q: ArrayLike) -> FloatArray:
        """World (root) poses ``(..., n_links, 4, 4)`` of every link, in ``link_names`` order.

        Args:
            q: ``(..., num_dofs)`` state in the URDD's DoF layout (radians, metres). A planar joint takes
                ``(x, y)`` in its joint frame; a floating joint ``(x, y, z, roll, pitch, yaw)`` as in
                :class:`~apollo_blender_core.model.robot.Robot`; a spherical joint a rotation vector.
        """
        state = np.asarray(q, dtype=np.float64)
        if state.ndim == 0 or state.shape[-1] != self.num_dofs:
            raise KinematicsError(
                f"q must have shape (..., {self.num_dofs}) for URDD {self.urdd.name!r}, got {state.shape}"
            )
        batch = state.shape[:-1]
        out = np.broadcast_to(np.eye(4), (*batch, len(self.link_names), 4, 4)).copy()
        for link_idx, parent_idx, joint_idx in self._order:
            T_parent_child = self._origins[joint_idx] @ self._joint_motion(joint_idx, state)
            out[..., link_idx, :, :] = out[..., parent_idx, :, :] @ T_parent_child
        return out

    def _joint_motion(self, joint_idx: int, state: FloatArray) -> FloatArray:
        joint_type = self._types[joint_idx]
        batch = state.shape[:-1]
        motion = np.broadcast_to(np.eye(4), (*batch, 4, 4)).copy()
        if joint_type == "Fixed":
            return motion
        dofs, multiplier, offset = self._drive[joint_idx]
        values = offset + multiplier * state[..., list(dofs)]
        axis = self._axes[joint_idx]
        if joint_type in ("Revolute", "Continuous"):
            motion[..., :3, :3] = axis_angle_to_matrix(values[..., :1] * axis)
        elif joint_type == "Prismatic":
            motion[..., :3, 3] = values[..., :1] * axis
        elif joint_type == "Planar":
            motion[..., 0, 3] = values[..., 0]
            motion[..., 1, 3] = values[..., 1]
        elif joint_type == "Spherical":
            motion[..., :3, :3] = axis_angle_to_matrix(values)
        elif joint_type == "Floating":
            motion[..., :3, 3] = values[..., :3]
            motion[..., :3, :3] = rpy_to_matrix(values[..., 3:6])
        return motion

    # --- state conversion to and from the Robot model -----------------------------------------------------------

    @cached_property
    def _robot_dof_map(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(robot dof indices, URDD dof indices) of the DoFs both own, matched by joint name."""
        robot = self.robot
        joint_index = {name: i for i, name in enumerate(self.joint_names)}
        robot_idx: list[int] = []
        urdd_idx: list[int] = []
        for joint in robot.joints:
            if not joint.dof_indices or joint.name not in joint_index:
                continue
            urdd_dofs = self.dof_module.joint_idx_to_dof_idxs_mapping[joint_index[joint.name]]
            if len(urdd_dofs) != len(joint.dof_indices):
                continue
            robot_idx.extend(joint.dof_indices)
            urdd_idx.extend(urdd_dofs)
        return np.asarray(robot_idx, dtype=np.int64), np.asarray(urdd_idx, dtype=np.int64)

    def robot_q(self, q: ArrayLike) -> FloatArray:
        """URDD state ``(..., num_dofs)`` -> :attr:`robot` state ``(..., robot.num_dofs)``."""
        state = np.asarray(q, dtype=np.float64)
        if state.ndim == 0 or state.shape[-1] != self.num_dofs:
            raise KinematicsError(f"q must have shape (..., {self.num_dofs}), got {state.shape}")
        robot_idx, urdd_idx = self._robot_dof_map
        out = np.zeros((*state.shape[:-1], self.robot.num_dofs))
        out[..., robot_idx] = state[..., urdd_idx]
        return out

    def urdd_q(self, q_robot: ArrayLike) -> FloatArray:
        """:attr:`robot` state ``(..., robot.num_dofs)`` -> URDD state ``(..., num_dofs)``.

        A DoF a mimic joint owns in the URDD gets ``offset + multiplier * leader``.
        """
        state = np.asarray(q_robot, dtype=np.float64)
        if state.ndim == 0 or state.shape[-1] != self.robot.num_dofs:
            raise KinematicsError(f"q_robot must have shape (..., {self.robot.num_dofs}), got {state.shape}")
        robot_idx, urdd_idx = self._robot_dof_map
        out = np.zeros((*state.shape[:-1], self.num_dofs))
        out[..., urdd_idx] = state[..., robot_idx]
        for joint_idx, joint in enumerate(self.urdf_module["joints"]):
            own = self.dof_module.joint_idx_to_dof_idxs_mapping[joint_idx]
            if joint.get("mimic") and own:
                dofs, multiplier, offset = self._drive[joint_idx]
                out[..., list(own)] = offset + multiplier * out[..., list(dofs)]
        return out
