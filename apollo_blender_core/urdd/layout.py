"""The kinematic modules of a URDD we write: DoF layout, chain, connections and bounds, from a ``Robot``.

Each function returns the ``module.json`` content (the TypedDicts of :mod:`apollo_blender_core.urdd.schema`);
``docs/urdd.md`` describes every field.
"""

from __future__ import annotations

import numpy as np

from apollo_blender_core.model.robot import Robot
from apollo_blender_core.urdd.schema import (
    BoundsModuleJSON,
    ChainModuleJSON,
    ConnectionsModuleJSON,
    DOFModuleJSON,
    JointInChainJSON,
    LinkInChainJSON,
)

# bounds written for DoFs without finite limits (JSON has no infinity)
CONTINUOUS_BOUND_RAD = 2.0 * float(np.pi)
UNBOUNDED_TRANSLATION_M = 100.0


def dof_layout(robot: Robot) -> DOFModuleJSON:
    """The URDD DoF layout: one DoF per revolute/continuous/prismatic joint, 2 planar, 6 floating; mimic joints
    and fixed joints none (the ``apollo-rust`` convention)."""
    counts = {"revolute": 1, "continuous": 1, "prismatic": 1, "planar": 2, "floating": 6}
    dof_to_joint: list[int] = []
    joint_to_dofs: list[list[int]] = []
    for joint_index, joint in enumerate(robot.joints):
        n = 0 if joint.mimic is not None else counts.get(joint.type, 0)
        joint_to_dofs.append(list(range(len(dof_to_joint), len(dof_to_joint) + n)))
        dof_to_joint.extend([joint_index] * n)
    return {
        "num_dofs": len(dof_to_joint),
        "dof_idx_to_joint_idx_mapping": dof_to_joint,
        "joint_idx_to_dof_idxs_mapping": joint_to_dofs,
    }


def chain_layout(robot: Robot) -> ChainModuleJSON:
    """``chain_module``: parents and children per link, joints with their link indices, BFS layers from the root."""
    link_index = {name: i for i, name in enumerate(robot.link_names)}
    parent_joint: dict[int, int] = {}
    children: dict[int, list[tuple[int, int]]] = {i: [] for i in range(len(robot.links))}
    joints_in_chain: list[JointInChainJSON] = []
    for joint_index, joint in enumerate(robot.joints):
        parent, child = link_index[joint.parent], link_index[joint.child]
        parent_joint[child] = joint_index
        children[parent].append((joint_index, child))
        joints_in_chain.append(
            {
                "joint_name": joint.name,
                "joint_idx": joint_index,
                "parent_link_name": joint.parent,
                "parent_link_idx": parent,
                "child_link_name": joint.child,
                "child_link_idx": child,
            }
        )
    links_in_chain: list[LinkInChainJSON] = []
    for i, link in enumerate(robot.links):
        pj = parent_joint.get(i)
        links_in_chain.append(
            {
                "name": link.name,
                "link_idx": i,
                "parent_joint_idx": pj,
                "parent_link_idx": None if pj is None else link_index[robot.joints[pj].parent],
                "children_joint_idxs": [j for j, _ in children[i]],
                "children_link_idxs": [c for _, c in children[i]],
            }
        )
    root = link_index[robot.root_link]
    layers = [[root]]
    while True:
        below = sorted(c for parent in layers[-1] for _, c in children[parent])
        if not below:
            break
        layers.append(below)
    return {
        "links_in_chain": links_in_chain,
        "joints_in_chain": joints_in_chain,
        "kinematic_hierarchy": layers,
        "root_idx": root,
    }


def connections_layout(chain: ChainModuleJSON) -> ConnectionsModuleJSON:
    """``connections_module``: ``[i][j]`` = links from ``i`` down to ``j`` (excluding ``i``; ``[i]`` when equal)."""
    n = len(chain["links_in_chain"])
    parent = [entry["parent_link_idx"] for entry in chain["links_in_chain"]]
    paths: list[list[list[int] | None]] = [[None] * n for _ in range(n)]
    for j in range(n):
        ancestors = [j]  # j, its parent, ..., the root
        while parent[ancestors[-1]] is not None:
            ancestors.append(int(parent[ancestors[-1]]))  # type: ignore[arg-type]
        for depth, i in enumerate(ancestors):
            paths[i][j] = [j] if i == j else list(reversed(ancestors[:depth]))
    return {"link_connection_paths": paths}


def bounds_layout(robot: Robot, dof: DOFModuleJSON) -> BoundsModuleJSON:
    """``bounds_module``: ``[lower, upper]`` per DoF; infinite limits as +-2 pi (rotation) or +-100 m."""
    lower: list[float] = []
    upper: list[float] = []
    for dof_index, joint_index in enumerate(dof["dof_idx_to_joint_idx_mapping"]):
        joint = robot.joints[joint_index]
        first = dof["joint_idx_to_dof_idxs_mapping"][joint_index][0]
        if joint.type in ("revolute", "prismatic") and np.isfinite(joint.lower) and np.isfinite(joint.upper):
            lo, hi = float(joint.lower), float(joint.upper)
        elif joint.type in ("revolute", "continuous") or (joint.type == "floating" and dof_index - first >= 3):
            lo, hi = -CONTINUOUS_BOUND_RAD, CONTINUOUS_BOUND_RAD
        else:
            lo, hi = -UNBOUNDED_TRANSLATION_M, UNBOUNDED_TRANSLATION_M
        lower.append(lo)
        upper.append(hi)
    return {
        "bounds": [[lo, hi] for lo, hi in zip(lower, upper, strict=True)],
        "dof_lower_bounds": lower,
        "dof_upper_bounds": upper,
    }
