"""Full ``ros2msg`` definitions of installed message types, for topics whose type rosbags does not know (custom
messages in ``extra_topics``). Pure Python: reads ``share/<pkg>/msg/<Type>.msg`` from the ament prefixes.

The text has rosbag2's layout: the type's own ``.msg`` text, then for every type it uses (depth first, once each)
a line of 80 ``=``, ``MSG: pkg/Type`` and that type's text.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Iterable
from pathlib import Path

from apollo_blender_core.errors import SessionError

PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64",
    "uint64", "string", "wstring", "time", "duration",
})
_SEPARATOR = "=" * 80
_BOUND = re.compile(r"(<=\d+)?(\[[^\]]*\])?$")


def ament_prefixes() -> list[Path]:
    """``AMENT_PREFIX_PATH`` entries, then this interpreter's prefix (where the ROS wheels put ``share/``)."""
    prefixes = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(Path(sys.prefix))
    return list(dict.fromkeys(prefixes))


def find_msg_file(msgtype: str, prefixes: Iterable[Path]) -> Path | None:
    """The ``.msg`` file of ``pkg/msg/Type`` (or ``pkg/Type``) under one of ``prefixes``, or None."""
    pkg, _, name = msgtype.replace("/msg/", "/").partition("/")
    for prefix in prefixes:
        candidate = prefix / "share" / pkg / "msg" / f"{name}.msg"
        if candidate.is_file():
            return candidate
    return None


def field_types(msg_text: str, package: str) -> list[str]:
    """The non-primitive types a ``.msg`` text uses, as ``pkg/Type``, in order (constants and comments skipped)."""
    types: list[str] = []
    for raw in msg_text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        words = line.split()
        if len(words) < 2 or "=" in words[1]:
            continue  # a constant (`uint8 ADD=0`) names only primitives
        base = _BOUND.sub("", words[0])
        base = re.sub(r"<=\d+$", "", base)
        if base in PRIMITIVES:
            continue
        if base == "Header":
            full = "std_msgs/Header"
        elif "/" in base:
            full = base.replace("/msg/", "/")
        else:
            full = f"{package}/{base}"
        if full not in types:
            types.append(full)
    return types


def installed_msgdef(msgtype: str, prefixes: Iterable[Path] | None = None) -> str:
    """rosbag2's full definition text of ``msgtype`` from the installed ``.msg`` files.

    Raises:
        SessionError: the type or one of the types it uses has no ``.msg`` file under the prefixes.
    """
    search = list(prefixes) if prefixes is not None else ament_prefixes()
    own = find_msg_file(msgtype, search)
    if own is None:
        raise SessionError(
            f"no definition of {msgtype}: share/{msgtype.split('/')[0]}/msg/*.msg is not in any ament prefix "
            f"({', '.join(str(p) for p in search)}); source the workspace that builds it"
        )
    parts = [own.read_text(encoding="utf-8").rstrip("\n")]
    done = {msgtype.replace("/msg/", "/")}
    pending = field_types(parts[0], msgtype.split("/")[0])
    while pending:
        dep = pending.pop(0)
        if dep in done:
            continue
        done.add(dep)
        path = find_msg_file(dep, search)
        if path is None:
            raise SessionError(f"definition of {msgtype} uses {dep}, whose .msg file is not installed")
        text = path.read_text(encoding="utf-8").rstrip("\n")
        parts.append(f"{_SEPARATOR}\nMSG: {dep}\n{text}")
        pending = [*field_types(text, dep.split("/")[0]), *pending]
    return "\n".join(parts) + "\n"
