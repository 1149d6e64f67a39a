"""Keep DDS traffic on loopback.

Every test, benchmark and the demo calls :func:`isolate_ros_network` before rclpy is imported: without it, DDS
discovery multicasts on every network interface. Kilted reads ``ROS_AUTOMATIC_DISCOVERY_RANGE``; older distros
read ``ROS_LOCALHOST_ONLY``; Fast DDS additionally gets a profile whose only transport is UDPv4 on 127.0.0.1.
This module never imports rclpy.
"""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from collections.abc import MutableMapping
from pathlib import Path

FASTDDS_PROFILE = Path(__file__).with_name("fastdds_localhost.xml")
SHM_PATTERNS = ("fastdds_*", "fast_datasharing*", "sem.fastdds_*")
_DOMAIN_LOCKS = Path(tempfile.gettempdir()) / "apollo_blender_ros_domains"
_held_domain_locks: list[int] = []  # file descriptors kept open for this process's lifetime


def loopback_environment(*, domain_id: int | None = None, ros_home: str | None = None) -> dict[str, str]:
    """Environment variables that confine ROS 2 to loopback, with a private domain and ROS_HOME.

    Args:
        domain_id: DDS domain (0-101); a random one when None, so parallel runs do not talk to each other.
        ros_home: folder for ROS logs; a new temporary folder when None.
    """
    if domain_id is None:
        domain_id = reserve_domain_id()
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


def reserve_domain_id() -> int:
    """A ROS domain (1-101) that no other live process on this machine has reserved through this function.

    Each domain has a lock file; the lock is held until this process exits, so parallel test runs, benchmarks and
    demos never share a domain (random picks alone collide). Falls back to a random domain when all are taken.
    """
    _DOMAIN_LOCKS.mkdir(parents=True, exist_ok=True)
    candidates = list(range(1, 102))
    random.SystemRandom().shuffle(candidates)
    for domain in candidates:
        fd = os.open(_DOMAIN_LOCKS / f"{domain}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held_domain_locks.append(fd)
        return domain
    return candidates[0]


def fastdds_shm_files() -> set[Path]:
    """Fast DDS shared-memory segments and locks currently in /dev/shm."""
    shm = Path("/dev/shm")
    return {path for pattern in SHM_PATTERNS for path in shm.glob(pattern)}


def remove_stale_fastdds_files(candidates: set[Path] | None = None) -> list[Path]:
    """Delete Fast DDS shared-memory files that no live process has open or mapped.

    Deleting a live participant's segment silently stops its traffic, so files in use by any process (another
    test run, a recorder) are kept. ``candidates`` limits the sweep (e.g. files created during a run).
    """
    files = fastdds_shm_files() if candidates is None else {p for p in candidates if p.exists()}
    if not files:
        return []
    in_use: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            for line in (proc / "maps").read_text().splitlines():
                if "/dev/shm/" in line:
                    in_use.add(line[line.index("/dev/shm/"):].removesuffix(" (deleted)"))
            for fd in (proc / "fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    in_use.add(target)
        except OSError:  # the process ended or is not ours to inspect
            continue
    removed = []
    for path in sorted(files):
        if str(path) not in in_use:
            path.unlink(missing_ok=True)
            removed.append(path)
    return removed
