"""Constants and on-disk shapes of the apollo_blender session file (spec: docs/session-format.md).

A session is one MCAP file that follows rosbag2's MCAP conventions (profile ``ros2``, ``ros2msg`` schemas with
full definitions, ``cdr`` messages), plus MCAP attachments holding the robot's mesh and texture files (named by
their original URI) and a metadata record named :data:`METADATA_NAME`.

Version history of the metadata record's ``version`` field:

- 1: first version (Dec 2026): ``format``, ``version``, ``library``, ``created_ns``, ``robot_name``, ``topics``
  (JSON), ``start_ns``/``end_ns``, ``info`` (JSON object of free-form fields such as ``missing_meshes`` and
  ``dropped``).

A reader refuses a file whose version is newer than :data:`SESSION_VERSION`, and ignores record types, metadata
names and ``info`` fields it does not know.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any, TypedDict

#: Value of the ``format`` field: tells our sessions apart from other MCAP files.
SESSION_FORMAT = "apollo_blender.session"
#: Newest version this code writes and reads.
SESSION_VERSION = 1
#: Name of the MCAP metadata record holding :class:`SessionMetadata`. Written at start, when info changes and at
#: close; the last one in the file wins.
METADATA_NAME = "apollo_blender.session"
#: MCAP header profile and encodings (rosbag2 conventions).
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"

#: Attachment media types by file suffix; anything else is ``application/octet-stream``.
MEDIA_TYPES = {
    ".dae": "model/vnd.collada+xml",
    ".stl": "model/stl",
    ".obj": "model/obj",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".ply": "application/ply",
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".tga": "image/x-tga",
    ".tif": "image/tiff",
    ".tiff": "image/tiff",
    ".bmp": "image/bmp",
    ".mtl": "text/plain",
    ".urdf": "application/xml",
    ".xml": "application/xml",
}


class TopicSummary(TypedDict):
    """One entry of the metadata ``topics`` field."""

    type: str
    count: int


class SessionMetadata(TypedDict, total=False):
    """The decoded metadata record (MCAP metadata values are strings; numbers and JSON are decoded)."""

    format: str
    version: int
    library: str
    created_ns: int
    robot_name: str
    topics: dict[str, TopicSummary]
    start_ns: int
    end_ns: int
    info: dict[str, object]


def media_type_for(uri: str) -> str:
    """The attachment media type for a mesh/texture URI, from its suffix."""
    dot = uri.rfind(".")
    return MEDIA_TYPES.get(uri[dot:].lower(), "application/octet-stream") if dot >= 0 else "application/octet-stream"


def encode_metadata(meta: SessionMetadata) -> dict[str, str]:
    """Turn :class:`SessionMetadata` into the string map an MCAP metadata record holds."""
    record: dict[str, str] = {}
    for key, value in meta.items():
        record[key] = value if isinstance(value, str) else json.dumps(value, sort_keys=True)
    return record


def decode_metadata(record: Mapping[str, str]) -> SessionMetadata:
    """Parse an MCAP metadata record back into :class:`SessionMetadata`; unknown keys are kept as strings."""
    meta: dict[str, Any] = {}
    for key, text in record.items():
        if key in ("format", "library", "robot_name"):
            meta[key] = text
            continue
        try:
            meta[key] = json.loads(text)
        except ValueError:
            meta[key] = text
    return meta  # type: ignore[return-value]


def qos_profiles_yaml(qos: str | Mapping[str, Any] | list[Mapping[str, Any]] | None) -> str:
    """The ``offered_qos_profiles`` channel metadata value rosbag2 expects.

    Args:
        qos: ready YAML text (passed through), one profile dict or a list of them with rosbag2's keys
            (``history``, ``depth``, ``reliability``, ``durability``, ...; enum values as ints or names such as
            ``"reliable"``/``"transient_local"``), or None for none known.

    Returns:
        YAML text (JSON flow style, which both rosbags and rosbag2's yaml-cpp parse); ``[]`` (no profiles: players
        use their defaults) for None. Enum names that are not rosbag2's are stored as its "unknown" value.
    """
    if qos is None:
        return "[]"
    if isinstance(qos, str):
        return qos
    profiles = [qos] if isinstance(qos, Mapping) else list(qos)
    return json.dumps([_full_qos(profile) for profile in profiles])


_QOS_ENUMS = {
    "history": {"system_default": 0, "keep_last": 1, "keep_all": 2, "unknown": 3},
    "reliability": {"system_default": 0, "reliable": 1, "best_effort": 2, "unknown": 3, "best_available": 4},
    "durability": {"system_default": 0, "transient_local": 1, "volatile": 2, "unknown": 3, "best_available": 4},
    "liveliness": {"system_default": 0, "automatic": 1, "manual_by_topic": 3, "unknown": 4, "best_available": 5},
}


def _full_qos(profile: Mapping[str, Any]) -> dict[str, Any]:
    """Fill a partial QoS dict with rosbag2's defaults; enum names become rosbag2's integers."""
    zero = {"sec": 0, "nsec": 0}
    forever = {"sec": 2147483647, "nsec": 4294967295}
    full: dict[str, Any] = {
        "history": 1,
        "depth": 10,
        "reliability": 1,
        "durability": 2,
        "deadline": forever,
        "lifespan": forever,
        "liveliness": 1,
        "liveliness_lease_duration": forever,
        "avoid_ros_namespace_conventions": False,
    }
    for key, value in profile.items():
        if key in _QOS_ENUMS and isinstance(value, str):
            # QoS is informative here: a name we do not know is stored as rosbag2's "unknown", never refused
            value = _QOS_ENUMS[key].get(value.lower(), _QOS_ENUMS[key]["unknown"])
        full[key] = value
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        if not isinstance(full[key], Mapping):
            full[key] = zero
    return full
