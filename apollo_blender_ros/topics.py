"""Which topics the recorder subscribes to, with which type and history depth (pure Python, no rclpy).

The node reads its parameters into a :class:`RecorderConfig`, asks the ROS graph for ``{topic: [types]}`` every
discovery period and hands both to :func:`plan_topics`, which says what to subscribe to now. Topics that are not
in the graph yet are simply planned later: that is how late publishers get picked up.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from apollo_blender_core.cli.options import check_output_path
from apollo_blender_core.errors import SessionError
from apollo_blender_core.model.urdf import parse_package_paths as parse_package_path_entries
from apollo_blender_core.session.decode.camera import COMPRESSED_IMAGE_TYPE, IMAGE_TYPE
from apollo_blender_core.session.decode.display_decoders import DISPLAY_DECODERS
from apollo_blender_core.session.decode.occupancy import OCCUPANCY_GRID_TYPE
from apollo_blender_core.session.decode.pointcloud import POINT_CLOUD2_TYPE
from apollo_blender_core.session.decode.string_msg import STRING_TYPE

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
MARKER_TYPE = "visualization_msgs/msg/Marker"
MARKER_ARRAY_TYPE = "visualization_msgs/msg/MarkerArray"
TF_TYPE = "tf2_msgs/msg/TFMessage"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
#: Display types recorded only when named in ``heavy_topics``: megabytes per second at sensor rates.
HEAVY_DISPLAY_TYPES = frozenset({POINT_CLOUD2_TYPE, IMAGE_TYPE, COMPRESSED_IMAGE_TYPE})
#: The other types the session reader shows (maps, paths, poses, odometry, scans, camera info, planned
#: trajectories): recorded by default.
DISPLAY_TYPES = frozenset(DISPLAY_DECODERS) - HEAVY_DISPLAY_TYPES
#: Types whose publishers latch (transient-local, as RViz subscribes to maps), besides the latched roles.
LATCHED_TYPES = frozenset({OCCUPANCY_GRID_TYPE})
#: In a topic list, matches every topic of the role's type.
ANY_TOPIC = "*"

#: KEEP_LAST depth per role. ~1000 keeps a 1 kHz topic lossless on a busy 2-core machine; on an
#: oversubscribed one the executor can be starved for seconds, and a sample overwritten in the reader's history
#: is lost without any event, so 1 kHz roles get 10 s of history (JointState ~200 B: ~2 MB). Markers are often
#: published in bursts of hundreds (one per object), so they get a deep history too.
ROLE_DEPTHS = {
    "robot_description": 10,
    "joint_states": 10_000,
    "markers": 1000,
    "marker_arrays": 100,
    "tf": 10_000,
    "tf_static": 100,
    "displays": 1000,  # scans and odometry reach 100 Hz; a few kB each
    "heavy_displays": 100,  # 10 s of a 10 Hz point cloud (~16 MB/s for 100k points) if the loop is starved
    "extra": 100,
}
#: Roles whose publishers latch (transient-local): subscribe transient-local until a publisher says otherwise.
LATCHED_ROLES = frozenset({"robot_description", "tf_static"})


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, validated. See docs/recorder.md for each one."""

    output: Path
    robot_description_topic: str = "/robot_description"
    joint_states_topics: tuple[str, ...] = ("/joint_states",)
    marker_topics: tuple[str, ...] = (ANY_TOPIC,)
    marker_array_topics: tuple[str, ...] = (ANY_TOPIC,)
    record_tf: bool = True
    display_topics: tuple[str, ...] = (ANY_TOPIC,)
    heavy_topics: tuple[str, ...] = ()
    extra_topics: tuple[str, ...] = ()
    package_paths: tuple[tuple[str, Path], ...] = ()
    package_roots: tuple[Path, ...] = ()
    max_duration_s: float = 0.0
    flush_period_s: float = 1.0
    embed_meshes: bool = True
    status_period_s: float = 5.0
    discovery_period_s: float = 0.5
    queue_size: int = 200_000
    queue_bytes: int = 512_000_000


#: What ``apollo-blender live`` and the Blender panel mirror when no topic is named: the recorder's defaults and
#: the heavy displays (point clouds and images), which a view shows.
LIVE_TOPICS = RecorderConfig(output=Path("live"), heavy_topics=(ANY_TOPIC,))


def _short_type(msgtype: str) -> str:
    return msgtype.rsplit("/", 1)[-1]


def describe_topics(config: RecorderConfig) -> str:
    """The topics ``config`` subscribes to, in words (``--help`` text): named topics as they are, a ``*`` entry as
    every topic of its type."""

    def role(topics: Sequence[str], every: str) -> list[str]:
        return [every if topic == ANY_TOPIC else topic for topic in topics]

    parts = [config.robot_description_topic] if config.robot_description_topic else []
    parts += role(config.joint_states_topics, "every JointState topic")
    parts += ["/tf", "/tf_static"] if config.record_tf else []
    every_marker = ANY_TOPIC in config.marker_topics and ANY_TOPIC in config.marker_array_topics
    parts += ["every Marker and MarkerArray topic"] if every_marker else [
        *role(config.marker_topics, "every Marker topic"), *role(config.marker_array_topics, "every MarkerArray topic")]
    shown = {*(DISPLAY_TYPES if ANY_TOPIC in config.display_topics else ()),
             *(HEAVY_DISPLAY_TYPES if ANY_TOPIC in config.heavy_topics else ())}
    parts += [t for t in (*config.display_topics, *config.heavy_topics, *config.extra_topics) if t != ANY_TOPIC]
    if shown:
        parts.append(f"every topic of a display type ({', '.join(sorted({_short_type(t) for t in shown}))})")
    return ", ".join(parts)


@dataclass(frozen=True)
class TopicPlan:
    """One subscription to make: ``topic`` of ``msgtype`` for ``role`` with a KEEP_LAST ``depth``."""

    topic: str
    msgtype: str
    role: str
    depth: int
    latched: bool


@dataclass
class TopicSelection:
    """What :func:`plan_topics` decided: new subscriptions, and warnings to log once each."""

    plans: list[TopicPlan] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)


def default_output_name(now_s: float | None = None) -> str:
    """``apollo_session_<YYYYmmdd_HHMMSS>.mcap`` (local time)."""
    stamp = time.strftime("%Y%m%d_%H%M%S", time.localtime(time.time() if now_s is None else now_s))
    return f"apollo_session_{stamp}.mcap"


def qualify_topic(name: str, namespace: str = "/") -> str:
    """A fully qualified topic name: relative names are resolved against the node's ``namespace``."""
    name = name.strip()
    if not name or name == ANY_TOPIC or name.startswith("/"):
        return name
    if name.startswith("~"):
        raise SessionError(f"topic {name!r}: private topic names (~) are not supported by the recorder")
    ns = namespace.rstrip("/")
    return f"{ns}/{name}"


def split_list(value: str | Sequence[str] | None) -> tuple[str, ...]:
    """A list parameter as a tuple: accepts a string array, or one string with comma/space separated items, also
    written as a YAML list (``[/a, '/b']``, what a launch argument passes on as text)."""
    if value is None:
        return ()
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("[") and text.endswith("]"):
            text = text[1:-1]
        value = [item.strip("'\"") for item in text.replace(",", " ").split()]
    return tuple(item.strip() for item in value if isinstance(item, str) and item.strip())


def parse_package_paths(entries: Iterable[str]) -> tuple[tuple[tuple[str, Path], ...], tuple[Path, ...]]:
    """Split ``package_paths`` entries into ``pkg=/dir`` mappings and bare folders holding packages.

    ``ur_description=/robots/ur5/ur_description`` resolves ``package://ur_description/x`` to
    ``/robots/ur5/ur_description/x`` (read as ``--package-path`` reads it); a bare ``/robots/ur5`` resolves it to
    ``/robots/ur5/ur_description/x``.

    Raises:
        OptionError: a mapping that is not ``pkg=/dir`` or whose folder does not exist.
    """
    mappings: list[tuple[str, Path]] = []
    roots: list[Path] = []
    for entry in entries:
        text = entry.strip()
        if not text:
            continue
        if "=" in text:
            mappings.extend(parse_package_path_entries([text]).items())
        else:
            roots.append(Path(os.path.expanduser(text)))
    return tuple(mappings), tuple(roots)


def check_output_writable(output: Path) -> Path:
    """The absolute session path, once it is sure the recorder can write it (as ``-o`` is checked); the folders
    above it that do not exist yet are made.

    Raises:
        OutputPathError: the path is a folder, or no file can be created there.
    """
    path = check_output_path(output, option="output")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def _wanted(topic: str, patterns: Sequence[str]) -> bool:
    return any(p in (ANY_TOPIC, topic) for p in patterns)


def plan_topics(
    config: RecorderConfig,
    graph: Mapping[str, Sequence[str]],
    *,
    subscribed: Iterable[str] = (),
    warned: set[str] | None = None,
    namespace: str = "/",
    tf_available: bool = True,
) -> TopicSelection:
    """Decide which topics of ``graph`` to subscribe to now.

    Args:
        config: the recorder's parameters.
        graph: ``{topic: [type, ...]}`` as ``node.get_topic_names_and_types()`` reports it (topics with
            publishers or subscribers; the node only subscribes once a publisher exists).
        subscribed: topics already recorded (never planned twice).
        warned: keys of warnings already given; updated, so each warning is given once.
        namespace: the node's namespace, for relative names in ``config``.
        tf_available: whether ``tf2_msgs`` can be imported (else /tf is skipped, with a warning once).

    Returns:
        the new subscriptions, in a stable order (description, joint states, markers, TF, displays, heavy
        displays, extras).
    """
    done = set(subscribed)
    seen_warnings = warned if warned is not None else set()
    selection = TopicSelection()

    def warn_once(key: str, text: str) -> None:
        if key not in seen_warnings:
            seen_warnings.add(key)
            selection.warnings.append(text)

    def names(topics: Iterable[str]) -> tuple[str, ...]:
        return tuple(qualify_topic(t, namespace) for t in topics)

    roles: list[tuple[str, tuple[str, ...], frozenset[str] | None]] = []
    if config.robot_description_topic:
        roles.append(("robot_description", names([config.robot_description_topic]), frozenset({STRING_TYPE})))
    roles.append(("joint_states", names(config.joint_states_topics), frozenset({JOINT_STATE_TYPE})))
    roles.append(("markers", names(config.marker_topics), frozenset({MARKER_TYPE})))
    roles.append(("marker_arrays", names(config.marker_array_topics), frozenset({MARKER_ARRAY_TYPE})))
    if config.record_tf:
        if tf_available:
            roles.append(("tf", (TF_TOPIC,), frozenset({TF_TYPE})))
            roles.append(("tf_static", (TF_STATIC_TOPIC,), frozenset({TF_TYPE})))
        else:
            warn_once(
                "tf2_msgs",
                "tf2_msgs is not importable: /tf and /tf_static are NOT recorded "
                "(build it with 'bash tools/build_tf2_msgs.sh .venv', or source a ROS 2 install)",
            )
    roles.append(("displays", names(config.display_topics), DISPLAY_TYPES))
    roles.append(("heavy_displays", names(config.heavy_topics), HEAVY_DISPLAY_TYPES))
    roles.append(("extra", names(config.extra_topics), None))

    for role, patterns, expected_types in roles:
        for topic in sorted(graph):
            if topic in done or not _wanted(topic, patterns):
                continue
            types = list(graph[topic])
            if not types:
                continue
            if expected_types is None:
                if len(types) > 1:
                    warn_once(f"types:{topic}", f"topic {topic} has several types {types}: recording {types[0]}")
                msgtype = types[0]
            elif expected_types.intersection(types):
                msgtype = next(t for t in types if t in expected_types)
            else:
                if ANY_TOPIC not in patterns:  # an explicitly named topic of the wrong type deserves a word
                    expected = " or ".join(sorted(expected_types))
                    warn_once(
                        f"type:{topic}",
                        f"topic {topic} has type {types[0]}, not {expected}: not recorded as {role} "
                        "(add it to extra_topics to record it anyway)",
                    )
                continue
            if role == "extra" and msgtype == TF_TYPE and not tf_available:
                warn_once(f"tf2_msgs:{topic}", f"topic {topic} needs tf2_msgs, which is not importable: not recorded")
                continue
            done.add(topic)
            latched = role in LATCHED_ROLES or msgtype in LATCHED_TYPES
            selection.plans.append(TopicPlan(topic, msgtype, role, depth=ROLE_DEPTHS[role], latched=latched))
    return selection


def explicit_topics(config: RecorderConfig, namespace: str = "/") -> list[str]:
    """The topics named explicitly (not ``*``), to report those that never showed up."""
    names = [config.robot_description_topic, *config.joint_states_topics, *config.marker_topics,
             *config.marker_array_topics, *config.display_topics, *config.heavy_topics, *config.extra_topics]
    return [qualify_topic(n, namespace) for n in names if n and n != ANY_TOPIC]
