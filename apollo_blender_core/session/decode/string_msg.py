"""``std_msgs/msg/String`` as CDR bytes (how ``/robot_description`` travels), and the robot name inside a URDF,
read without parsing the whole description (the recorder, ``convert`` and the reader all need both)."""

from __future__ import annotations

import re
import struct

STRING_TYPE = "std_msgs/msg/String"
_ROBOT_NAME = re.compile(r"<robot\b[^>]*?\bname\s*=\s*([\"'])(.*?)\1", re.DOTALL)


def encode_string_cdr(text: str) -> bytes:
    """``text`` as a little-endian CDR ``std_msgs/msg/String`` (encapsulation header, uint32 length, UTF-8, NUL)."""
    data = text.encode("utf-8") + b"\0"
    return b"\x00\x01\x00\x00" + struct.pack("<I", len(data)) + data


def decode_string_cdr(data: bytes) -> str:
    """The text of a CDR ``std_msgs/msg/String`` (little or big endian); bytes that are not UTF-8 become U+FFFD.

    Raises:
        ValueError: fewer than 8 bytes, or a length past the end of ``data``.
    """
    if len(data) < 8:
        raise ValueError(f"a serialised std_msgs/String needs at least 8 bytes, got {len(data)}")
    little = data[1] & 1  # encapsulation kind: 0x0001 CDR_LE, 0x0000 CDR_BE
    (length,) = struct.unpack_from("<I" if little else ">I", data, 4)
    if length > len(data) - 8:
        raise ValueError(f"serialised std_msgs/String claims {length} bytes but holds {len(data) - 8}")
    return data[8 : 8 + length].rstrip(b"\0").decode("utf-8", errors="replace")


def is_description_topic(topic: str, msgtype: str) -> bool:
    """Whether ``topic`` carries a robot description: a ``std_msgs/msg/String`` named ``.../robot_description``."""
    return msgtype == STRING_TYPE and topic.rstrip("/").endswith("robot_description")


def robot_name_of(urdf_xml: str) -> str | None:
    """The ``name`` attribute of the first ``<robot>`` element, or None (no such element or no name)."""
    match = _ROBOT_NAME.search(urdf_xml)
    return match.group(2) if match else None
