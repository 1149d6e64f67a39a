"""Keep DDS traffic on loopback.

Every test, benchmark and the demo calls :func:`isolate_ros_network` before rclpy is imported: without it, DDS
discovery multicasts on every network interface. Kilted reads ``ROS_AUTOMATIC_DISCOVERY_RANGE``; older distros
read ``ROS_LOCALHOST_ONLY``; Fast DDS additionally gets a profile whose only transport is UDPv4 on 127.0.0.1.
This module never imports rclpy.
"""

from __future__ import annotations

import os
import random
import tempfile
from collections.abc import MutableMapping
from pathlib import Path

FASTDDS_PROFILE = Path(__file__).with_name("fastdds_localhost.xml")


def loopback_environment(*, domain_id: int | None = None, ros_home: str | None = None) -> dict[str, str]:
    """Environment variables that confine ROS 2 to loopback, with a private domain and ROS_HOME.

    Args:
        domain_id: DDS domain (0-101); a random one when None, so parallel runs do not talk to each other.
        ros_home: folder for ROS logs; a new temporary folder when None.
    """
    if domain_id is None:
        domain_id = random.SystemRandom().randint(1, 101)
    if ros_home is None:
        ros_home = tempfile.mkdtemp(prefix="apollo_ros_home_")
    return {
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "ROS_LOCALHOST_ONLY": "1",
        "ROS_STATIC_PEERS": "",
        "FASTDDS_DEFAULT_PROFILES_FILE": str(FASTDDS_PROFILE),
        "FASTRTPS_DEFAULT_PROFILES_FILE": str(FASTDDS_PROFILE),
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_HOME": ros_home,
        "ROS_LOG_DIR": str(Path(ros_home) / "log"),
    }


def isolate_ros_network(env: MutableMapping[str, str] | None = None, *, keep_domain: bool = True) -> dict[str, str]:
    """Apply :func:`loopback_environment` to ``env`` (default ``os.environ``) and return what was set.

    With ``keep_domain`` an already isolated environment (set by the Makefile or a parent test) keeps its domain
    and ROS_HOME, so child processes share the parent's private domain.
    """
    target = os.environ if env is None else env
    already = target.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST" and "ROS_DOMAIN_ID" in target
    domain = int(target["ROS_DOMAIN_ID"]) if keep_domain and already else None
    home = target.get("ROS_HOME") if keep_domain and already else None
    values = loopback_environment(domain_id=domain, ros_home=home)
    target.update(values)
    return values
