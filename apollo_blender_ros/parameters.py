"""The recorder's parameters: names, defaults, descriptions, and their validation into a
:class:`~apollo_blender_ros.topics.RecorderConfig` (pure Python; the node and the launch file use the same names).
Also what every node of this package does with its command line: ``--help`` (:func:`help_requested`,
:func:`usage_text`) and unknown parameter names (:func:`unknown_parameter_message`).

Every parameter is declared with dynamic typing and coerced here, so ``-p max_duration_s:=5`` (an integer),
``-p extra_topics:=/a,/b`` (a string) and ``-p extra_topics:="['/a', '/b']"`` (a string array) all work, and so
do launch arguments, which are always strings.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from apollo_blender_core.errors import SessionError
from apollo_blender_ros.topics import RecorderConfig, default_output_name, parse_package_paths, split_list

#: Parameter name -> (default, description). The launch file declares the same names (tests/ros check it).
PARAMETERS: dict[str, tuple[Any, str]] = {
    "output": ("", "session file to write; '' = apollo_session_<YYYYmmdd_HHMMSS>.mcap in the current folder"),
    "robot_description_topic": ("/robot_description", "latched std_msgs/String URDF topic; '' to skip"),
    "joint_states_topics": (["/joint_states"], "sensor_msgs/JointState topics ('*' = all of that type)"),
    "marker_topics": (["*"], "visualization_msgs/Marker topics ('*' = all of that type, '' = none)"),
    "marker_array_topics": (["*"], "visualization_msgs/MarkerArray topics ('*' = all of that type, '' = none)"),
    "record_tf": (True, "record /tf and /tf_static (needs tf2_msgs)"),
    "display_topics": (["*"], "map, path, pose, odometry, scan, camera info and planned trajectory topics "
                       "('*' = all of those types, '' = none)"),
    "heavy_topics": ("", "point cloud and image topics to record too ('*' = all of those types); several MB/s "
                     "each, dropped and counted past queue_mb"),
    "extra_topics": ("", "more topics of any type, comma separated or a string array"),
    "package_paths": ("", "'pkg=/dir' entries (or folders holding packages) to find meshes, before the ament index"),
    "max_duration_s": (0.0, "stop by itself this many seconds after the first message received (0 = until Ctrl-C)"),
    "flush_period_s": (1.0, "longest time a message stays in memory before its chunk is on disk"),
    "embed_meshes": (True, "embed every mesh/texture of robot_description in the session"),
    "status_period_s": (5.0, "seconds between status lines (0 = none)"),
    "discovery_period_s": (0.5, "seconds between checks of the ROS graph for new topics and publishers"),
    "queue_size": (200_000, "most messages waiting for the disk before new ones are dropped (and counted)"),
    "queue_mb": (512.0, "most megabytes waiting for the disk before new messages are dropped (and counted)"),
    "executor": ("polling", "'polling' (batched takes, least CPU), 'events' (EventsExecutor) or 'single_threaded'"),
}


ROS_ARGS_START, ROS_ARGS_END = "--ros-args", "--"


def user_arguments(args: Sequence[str]) -> list[str]:
    """The command-line arguments outside ``--ros-args ... [--]`` sections (without the program name)."""
    result, in_ros = [], False
    for arg in args:
        if arg == ROS_ARGS_START:
            in_ros = True
        elif in_ros and arg == ROS_ARGS_END:
            in_ros = False
        elif not in_ros:
            result.append(arg)
    return result


def help_requested(args: Sequence[str]) -> bool:
    """Whether ``-h`` or ``--help`` is among the arguments that are not ROS arguments."""
    return any(arg in ("-h", "--help") for arg in user_arguments(args))


def check_no_user_arguments(args: Sequence[str], program: str) -> None:
    """Refuse arguments outside ``--ros-args``: ROS would ignore them, so ``-p x:=1`` alone would do nothing.

    Raises:
        SessionError: naming the first such argument and how parameters are passed.
    """
    extra = user_arguments(args)
    if extra:
        raise SessionError(f"unexpected argument {extra[0]!r}: parameters go after --ros-args, as in "
                           f"'{program} --ros-args -p name:=value' ('{program} --help' lists them)")


def _format_default(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if value == "":
        return "''"
    return str(value)


def usage_text(program: str, summary: str, parameters: Mapping[str, tuple[Any, str]], example: str) -> str:
    """The ``--help`` text of a node: how to pass parameters, then each one with its default and description."""
    width = max(len(name) for name in parameters)
    defaults = {name: _format_default(default) for name, (default, _) in parameters.items()}
    default_width = max(len(text) for text in defaults.values())
    lines = [
        f"usage: {program} [--help] [--ros-args -p NAME:=VALUE [-p NAME:=VALUE ...]]",
        "",
        summary,
        "",
        "Each parameter is passed as '--ros-args -p NAME:=VALUE' (or in a file: '--ros-args --params-file FILE').",
        f"Example: {program} --ros-args {example}",
        "",
        "parameters (default, meaning):",
    ]
    for name, (_, text) in parameters.items():
        lines.append(f"  {name:<{width}}  {defaults[name]:<{default_width}}  {text}")
    return "\n".join(lines)


def unknown_parameter_message(given: Iterable[str], valid: Iterable[str], program: str) -> str | None:
    """What is wrong with the names in ``given`` that are not in ``valid`` (each with the closest valid name),
    or None when every name is valid."""
    known = sorted(set(valid))
    problems = []
    for name in sorted(set(given) - set(known)):
        close = difflib.get_close_matches(name, known, n=1)
        problems.append(f"unknown parameter {name!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
    if not problems:
        return None
    return "; ".join(problems) + f"; '{program} --help' lists the parameters"


def as_float(name: str, value: Any) -> float:
    """``value`` as a float; a :class:`SessionError` naming parameter ``name`` when it is not a number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SessionError(f"parameter {name} must be a number, got {value!r}") from None


def as_bool(name: str, value: Any) -> bool:
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0", "yes", "no"):
        return value.strip().lower() in ("true", "1", "yes")
    if isinstance(value, int):
        return bool(value)
    raise SessionError(f"parameter {name} must be true or false, got {value!r}")


def config_from_parameters(values: dict[str, Any]) -> RecorderConfig:
    """A validated :class:`RecorderConfig` from raw parameter values (strings, lists, numbers or bools).

    Raises:
        SessionError: a value of the wrong kind or out of range, naming the parameter.
    """

    def topics(name: str) -> tuple[str, ...]:
        value = values[name]
        if isinstance(value, (list, tuple, str)):
            return split_list(value)
        raise SessionError(f"parameter {name} must be a list of topic names, got {value!r}")

    mappings, roots = parse_package_paths(split_list(values["package_paths"]))
    output = str(values["output"] or "").strip() or default_output_name()
    numbers = {n: as_float(n, values[n]) for n in ("max_duration_s", "flush_period_s", "status_period_s",
                                                     "discovery_period_s", "queue_size", "queue_mb")}
    for name in ("max_duration_s", "status_period_s"):
        if numbers[name] < 0:
            raise SessionError(f"parameter {name} must be >= 0 (0 disables it), got {numbers[name]}")
    for name in ("flush_period_s", "discovery_period_s"):
        if numbers[name] <= 0:
            raise SessionError(f"parameter {name} must be > 0 seconds, got {numbers[name]}")
    if numbers["queue_size"] < 1:
        raise SessionError(f"parameter queue_size must be >= 1, got {values['queue_size']!r}")
    if numbers["queue_mb"] <= 0:
        raise SessionError(f"parameter queue_mb must be > 0 megabytes, got {values['queue_mb']!r}")
    executor = str(values["executor"]).strip()
    if executor not in ("polling", "events", "single_threaded"):
        raise SessionError(
            f"parameter executor must be 'polling', 'events' or 'single_threaded', got {executor!r}"
        )
    return RecorderConfig(
        output=Path(output),
        robot_description_topic=str(values["robot_description_topic"] or "").strip(),
        joint_states_topics=topics("joint_states_topics"),
        marker_topics=topics("marker_topics"),
        marker_array_topics=topics("marker_array_topics"),
        record_tf=as_bool("record_tf", values["record_tf"]),
        display_topics=topics("display_topics"),
        heavy_topics=topics("heavy_topics"),
        extra_topics=topics("extra_topics"),
        package_paths=mappings,
        package_roots=roots,
        max_duration_s=numbers["max_duration_s"],
        flush_period_s=numbers["flush_period_s"],
        embed_meshes=as_bool("embed_meshes", values["embed_meshes"]),
        status_period_s=numbers["status_period_s"],
        discovery_period_s=numbers["discovery_period_s"],
        queue_size=int(numbers["queue_size"]),
        queue_bytes=int(numbers["queue_mb"] * 1e6),
    )


def describe_config(config: RecorderConfig) -> str:
    """``name=value`` for every parameter, as the node understood it (logged at start)."""
    packages = [f"{pkg}={folder}" for pkg, folder in config.package_paths] + [str(r) for r in config.package_roots]
    fields = {
        "output": str(config.output),
        "robot_description_topic": config.robot_description_topic,
        "joint_states_topics": list(config.joint_states_topics),
        "marker_topics": list(config.marker_topics),
        "marker_array_topics": list(config.marker_array_topics),
        "record_tf": config.record_tf,
        "display_topics": list(config.display_topics),
        "heavy_topics": list(config.heavy_topics),
        "extra_topics": list(config.extra_topics),
        "package_paths": packages,
        "max_duration_s": config.max_duration_s,
        "flush_period_s": config.flush_period_s,
        "embed_meshes": config.embed_meshes,
        "status_period_s": config.status_period_s,
        "queue_mb": config.queue_bytes / 1e6,
    }
    return ", ".join(f"{name}={value!r}" for name, value in fields.items())
