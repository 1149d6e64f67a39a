"""Declaring a node's parameters from a ``{name: (default, description)}`` table, the same way in every node of
this package: dynamic typing (the node converts values itself, so ``duration_s:=20`` works for a float), the
description shown by ``ros2 param describe``, and an error for any parameter passed that the node does not have.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from apollo_blender_core.errors import SessionError
from apollo_blender_ros.parameters import unknown_parameter_message


def declare_parameters(node: Node, parameters: Mapping[str, tuple[Any, str]], program: str) -> dict[str, Any]:
    """Declare every parameter of ``parameters`` on ``node`` and return their values (overrides applied).

    Raises:
        SessionError: a parameter was passed (``-p``, a params file, a launch file) that ``node`` never declared,
            naming it and the closest valid name; ROS alone would ignore it without a word.
    """
    values = {
        name: node.declare_parameter(name, default, ParameterDescriptor(description=text, dynamic_typing=True)).value
        for name, (default, text) in parameters.items()
    }
    # what the command line and params files set: rclpy keeps it in the node's overrides (no public accessor);
    # the parameters rclpy declares itself (use_sim_time, ...) are valid too
    given = node._parameter_overrides
    message = unknown_parameter_message(given, node.get_parameters_by_prefix(""), program)
    if message is not None:
        raise SessionError(message)
    return values
