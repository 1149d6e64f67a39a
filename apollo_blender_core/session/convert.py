"""``convert_bag``: any bag -> a self-contained session (the messages as CDR + the robot's meshes attached)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from apollo_blender_core.errors import SessionError
from apollo_blender_core.progress import Progress
from apollo_blender_core.session.assets import collect_assets
from apollo_blender_core.session.decode.string_msg import (
    STRING_TYPE,
    encode_string_cdr,
    is_description_topic,
    robot_name_of,
)
from apollo_blender_core.session.reader import _decode_string, check_session_version
from apollo_blender_core.session.sources.bags import open_bag
from apollo_blender_core.session.sources.records import BagSource
from apollo_blender_core.session.writer import SessionWriter

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

ROBOT_DESCRIPTION_TOPIC = "/robot_description"
_LATCHED = {"reliability": "reliable", "durability": "transient_local", "depth": 1}


@dataclass
class ConvertReport:
    """What :func:`convert_bag` wrote.

    ``missing_meshes``: every mesh, texture or material URI not found (so not embedded); ``mesh_lines``: one
    :func:`~apollo_blender_core.urdd.report.missing_meshes_line` per robot with meshes not found;
    ``missing_textures``: the URIs of ``missing_meshes`` that are not meshes.
    """

    output: Path
    messages: int = 0
    topics: dict[str, int] = field(default_factory=dict)
    assets: int = 0
    asset_bytes: int = 0
    missing_meshes: list[str] = field(default_factory=list)
    robot_name: str | None = None
    problems: list[str] = field(default_factory=list)
    mesh_lines: list[str] = field(default_factory=list)
    missing_textures: list[str] = field(default_factory=list)


def _mesh_summary(descriptions: list[str], missing: list[str]) -> tuple[list[str], list[str]]:
    """One :func:`~apollo_blender_core.urdd.report.missing_meshes_line` per robot whose meshes were not all
    found, and the other files not found (textures, materials)."""
    from apollo_blender_core.errors import ApolloBlenderError
    from apollo_blender_core.model.loading import load_urdf_robot
    from apollo_blender_core.urdd.report import mesh_uris, missing_meshes_line

    lines: dict[str, str | None] = {}
    meshes: set[str] = set()
    not_found = set(missing)
    for text in descriptions:
        try:
            robot = load_urdf_robot(text)
        except ApolloBlenderError:  # not a URDF: replay says so
            continue
        uris = mesh_uris(robot)
        meshes.update(uris)
        lines[robot.name] = missing_meshes_line(robot.name, [uri for uri in uris if uri in not_found], len(uris))
    return [line for line in lines.values() if line is not None], [uri for uri in missing if uri not in meshes]


def _msgdef(source: BagSource, topic: str, sample: bytes, problems: list[str]) -> str | None:
    """The ros2msg definition to store for a topic: the bag's own (or its typestore's) when it decodes the topic's
    first message, else that of a standard distro store that does (some bags carry wrong definitions)."""
    from rosbags.typesys import TypesysError

    from apollo_blender_core.session.decode.typestores import ros2_store

    info = source.topics[topic]
    try:
        own = source.typestore
        if not sample or _decodes(own, sample, info.msgtype):
            return info.msgdef if info.msgdef.strip() else str(own.generate_msgdef(info.msgtype, ros_version=2)[0])
    except TypesysError:  # a bag whose definitions rosbags cannot load: try the standard ones
        pass
    for distro in dict.fromkeys((source.distro, "humble", "foxy", "jazzy", "kilted")):
        store = ros2_store(distro)
        if info.msgtype in store.fielddefs and _decodes(store, sample, info.msgtype):
            problems.append(
                f"the bag's definition of {info.msgtype} does not match its messages on {topic!r}: stored the "
                f"{distro} definition, which does"
            )
            return str(store.generate_msgdef(info.msgtype, ros_version=2)[0])
    return info.msgdef or None  # nothing decodes it: keep what the bag says (add_topic generates when None)


def _decodes(store: Typestore, data: bytes, msgtype: str) -> bool:
    from apollo_blender_core.session.decode.typestores import decode_errors

    try:
        store.deserialize_cdr(data, msgtype)
    except decode_errors():
        return False
    return True


def convert_bag(
    bag: str | os.PathLike[str],
    output: str | os.PathLike[str],
    *,
    urdf: str | os.PathLike[str] | None = None,
    package_paths: Mapping[str, str | os.PathLike[str]] | None = None,
    xacro_args: Mapping[str, str] | None = None,
    embed_meshes: bool = True,
    progress: bool = False,
) -> ConvertReport:
    """Write ``bag`` (any format :func:`read_session` reads) as a session at ``output``.

    Args:
        bag: the input bag or session.
        output: the ``.mcap`` session to write.
        urdf: a URDF/xacro file used as the robot description (written on ``/robot_description`` when the bag has
            none there, and used for the meshes); by default the bag's latest ``/robot_description``.
        package_paths: ``{pkg: folder}`` for ``package://`` mesh URIs (then ``AMENT_PREFIX_PATH``).
        xacro_args: arguments of a ``.xacro`` ``urdf``.
        embed_meshes: attach every mesh/texture file the description(s) need.
        progress: show the progress on stderr (:class:`~apollo_blender_core.progress.Progress`).

    Raises:
        SessionError: unreadable bag, output equal to the input, or an unwritable output.
        URDFError: ``urdf`` cannot be read.
    """
    bag, output = Path(bag), Path(output)
    if output.exists() and bag.exists() and output.resolve() == bag.resolve():
        raise SessionError(f"convert writes a new file: give an output path other than {bag}")
    urdf_text: str | None = None
    urdf_dir: Path | None = None
    if urdf is not None:
        from apollo_blender_core.model.urdf import read_urdf_source

        urdf_text, urdf_path = read_urdf_source(urdf, package_paths=package_paths, xacro_args=xacro_args)
        urdf_dir = Path(urdf_path).parent if urdf_path is not None else None
    source = open_bag(bag)
    source.on_metadata = lambda name, record: check_session_version(record, bag) if name.startswith("apollo") else None
    report = ConvertReport(output=output, problems=source.problems)
    descriptions: list[str] = []
    channels: dict[str, int] = {}
    bar = Progress(source.expected_messages or None, unit="msg", desc=f"convert {bag.name}") if progress else None
    with SessionWriter(output) as writer:
        first_ns: int | None = None
        for topic, log_ns, data in source.messages():
            channel = channels.get(topic)
            if channel is None:
                info = source.topics[topic]
                try:
                    msgdef = _msgdef(source, topic, data, report.problems)
                    qos = info.qos or None
                    channel = channels[topic] = writer.add_topic(topic, info.msgtype, msgdef=msgdef, qos=qos)
                except SessionError as exc:
                    report.problems.append(f"topic {topic!r} left out: {exc}")
                    channel = channels[topic] = -1
            if first_ns is None:
                first_ns = log_ns
            if channel < 0:
                continue
            writer.write(channel, data, log_ns)
            report.messages += 1
            report.topics[topic] = report.topics.get(topic, 0) + 1
            if is_description_topic(topic, source.topics[topic].msgtype):
                text = _decode_string(data)
                if text is not None and text not in descriptions:
                    descriptions.append(text)
            if bar is not None:
                bar.update(1)
        if bar is not None:
            bar.close()
        if urdf_text is not None and ROBOT_DESCRIPTION_TOPIC not in channels:
            channel = writer.add_topic(ROBOT_DESCRIPTION_TOPIC, STRING_TYPE, qos=_LATCHED)
            writer.write(channel, encode_string_cdr(urdf_text), first_ns or 0)
            report.topics[ROBOT_DESCRIPTION_TOPIC] = 1
            report.messages += 1
        for uri, data in source.attachments.items():  # a session converted again keeps its assets
            writer.add_asset(uri, data)
        if urdf_text is not None:
            descriptions = [urdf_text]
        if embed_meshes:
            for text in descriptions:
                collected = collect_assets(
                    text, package_paths=package_paths, base_dir=urdf_dir, skip=set(source.attachments)
                )
                for uri, data in collected.files.items():
                    if writer.add_asset(uri, data):
                        report.assets += 1
                        report.asset_bytes += len(data)
                report.missing_meshes.extend(m for m in collected.missing if m not in report.missing_meshes)
            report.mesh_lines, report.missing_textures = _mesh_summary(descriptions, report.missing_meshes)
        if descriptions:
            report.robot_name = robot_name_of(descriptions[-1])
        if not descriptions and embed_meshes:
            report.problems.append(
                "the bag has no /robot_description and no --urdf was given: no meshes embedded (replay will need "
                "--urdf)"
            )
        writer.update_info(
            robot_name=report.robot_name,
            missing_meshes=report.missing_meshes,
            converted_from=str(bag),
            source_kind=source.kind,
            problems=report.problems,
        )
    return report
