"""The recorder's plain logic (no rclpy): QoS choice, topic planning, parameters, status, assets and the sink."""

from __future__ import annotations

import os
import re
import struct
import threading
import time
from pathlib import Path

import pytest
from conftest import shared_data
from mcap.reader import make_reader

from apollo_blender_core.errors import OptionError, OutputPathError, SessionError
from apollo_blender_core.session import SessionWriter
from apollo_blender_core.session.assets import AssetCollector, description_uris, file_references, resolve_reference
from apollo_blender_core.session.decode.string_msg import decode_string_cdr, encode_string_cdr, robot_name_of
from apollo_blender_ros.parameters import (
    PARAMETERS,
    check_no_user_arguments,
    config_from_parameters,
    help_requested,
    unknown_parameter_message,
    usage_text,
    user_arguments,
)
from apollo_blender_ros.qos import OfferedQos, adapt_qos, needs_new_subscription
from apollo_blender_ros.sink import SessionSink
from apollo_blender_ros.status import (
    DurationLimit,
    RecordingStats,
    format_bytes,
    format_rate,
    status_line,
    summary_lines,
)
from apollo_blender_ros.topics import (
    DISPLAY_TYPES,
    HEAVY_DISPLAY_TYPES,
    RecorderConfig,
    TopicPlan,
    check_output_writable,
    default_output_name,
    parse_package_paths,
    plan_topics,
    qualify_topic,
    split_list,
)

REL_VOL = OfferedQos("reliable", "volatile")
BE_VOL = OfferedQos("best_effort", "volatile")
REL_TL = OfferedQos("reliable", "transient_local")


def defaults(**overrides: object) -> dict[str, object]:
    values: dict[str, object] = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update(overrides)
    return values


# -- QoS ----------------------------------------------------------------------------------------------------


def test_qos_reliable_only_when_every_publisher_is_reliable() -> None:
    assert adapt_qos([REL_VOL, REL_VOL], depth=1000).reliable
    mixed = adapt_qos([REL_VOL, BE_VOL], depth=1000)
    assert not mixed.reliable and not mixed.transient_local and mixed.depth == 1000
    assert mixed.matches(REL_VOL) and mixed.matches(BE_VOL)


def test_qos_transient_local_only_when_every_publisher_latches() -> None:
    assert adapt_qos([REL_TL], depth=1).transient_local
    assert not adapt_qos([REL_TL, REL_VOL], depth=1).transient_local  # a volatile one would never match
    assert adapt_qos([], depth=10, latched=True).transient_local
    assert not adapt_qos([], depth=10).transient_local


def test_qos_detects_a_publisher_the_subscription_cannot_match() -> None:
    current = adapt_qos([REL_VOL], depth=1000)
    assert not needs_new_subscription(current, [REL_VOL])
    assert needs_new_subscription(current, [REL_VOL, BE_VOL])
    with pytest.raises(ValueError, match="depth"):
        adapt_qos([], depth=0)


def test_offered_qos_becomes_a_rosbag2_profile() -> None:
    profile = OfferedQos("best_effort", "volatile", depth=7).as_rosbag2_profile()
    assert profile == {"reliability": "best_effort", "durability": "volatile", "history": "keep_last", "depth": 7}


# -- topics ---------------------------------------------------------------------------------------------------

GRAPH = {
    "/robot_description": ["std_msgs/msg/String"],
    "/joint_states": ["sensor_msgs/msg/JointState"],
    "/arm/joint_states": ["sensor_msgs/msg/JointState"],
    "/visualization_marker": ["visualization_msgs/msg/Marker"],
    "/path_markers": ["visualization_msgs/msg/MarkerArray"],
    "/tf": ["tf2_msgs/msg/TFMessage"],
    "/tf_static": ["tf2_msgs/msg/TFMessage"],
    "/camera/image": ["sensor_msgs/msg/Image"],
    "/rosout": ["rcl_interfaces/msg/Log"],
}


def test_plan_topics_defaults_pick_roles_and_depths() -> None:
    config = RecorderConfig(output=Path("x.mcap"))
    plans = {p.topic: p for p in plan_topics(config, GRAPH).plans}
    assert set(plans) == {"/robot_description", "/joint_states", "/visualization_marker", "/path_markers", "/tf",
                          "/tf_static"}
    assert plans["/joint_states"].depth == 10_000
    assert plans["/robot_description"].latched and plans["/tf_static"].latched and not plans["/tf"].latched
    assert plans["/path_markers"].role == "marker_arrays"


def test_plan_topics_skips_what_is_subscribed_and_warns_once() -> None:
    config = RecorderConfig(output=Path("x.mcap"), joint_states_topics=("/camera/image",), record_tf=True)
    warned: set[str] = set()
    first = plan_topics(config, GRAPH, subscribed=["/tf"], warned=warned, tf_available=False)
    topics = [p.topic for p in first.plans]
    assert "/camera/image" not in topics and "/tf" not in topics and "/tf_static" not in topics
    assert any("not sensor_msgs/msg/JointState" in w for w in first.warnings)
    assert any("tf2_msgs is not importable" in w for w in first.warnings)
    again = plan_topics(config, GRAPH, warned=warned, tf_available=False)
    assert again.warnings == []


def test_plan_topics_extra_relative_and_late_topics() -> None:
    config = RecorderConfig(output=Path("x.mcap"), joint_states_topics=("joint_states",), marker_topics=(),
                            marker_array_topics=(), record_tf=False, extra_topics=("image",))
    assert plan_topics(config, GRAPH, namespace="/").plans[1].topic == "/joint_states"
    plans = plan_topics(config, GRAPH, namespace="/camera").plans
    assert [(p.topic, p.msgtype, p.role) for p in plans] == [
        ("/robot_description", "std_msgs/msg/String", "robot_description"),
        ("/camera/image", "sensor_msgs/msg/Image", "extra"),
    ]
    # a topic that is not in the graph yet is planned when it appears
    assert plan_topics(config, {}, namespace="/camera").plans == []


DISPLAY_GRAPH = {
    **GRAPH,
    "/map": ["nav_msgs/msg/OccupancyGrid"],
    "/scan": ["sensor_msgs/msg/LaserScan"],
    "/plan": ["nav_msgs/msg/Path"],
    "/odom": ["nav_msgs/msg/Odometry"],
    "/goal_pose": ["geometry_msgs/msg/PoseStamped"],
    "/particle_cloud": ["geometry_msgs/msg/PoseArray"],
    "/footprint": ["geometry_msgs/msg/PolygonStamped"],
    "/camera/camera_info": ["sensor_msgs/msg/CameraInfo"],
    "/joint_trajectory": ["trajectory_msgs/msg/JointTrajectory"],
    "/display_planned_path": ["moveit_msgs/msg/DisplayTrajectory"],
    "/camera/image/compressed": ["sensor_msgs/msg/CompressedImage"],
    "/points": ["sensor_msgs/msg/PointCloud2"],
}
LIGHT = {"/map", "/scan", "/plan", "/odom", "/goal_pose", "/particle_cloud", "/footprint", "/camera/camera_info",
         "/joint_trajectory", "/display_planned_path"}
HEAVY = {"/camera/image", "/camera/image/compressed", "/points"}


def planned(config: RecorderConfig, graph: dict[str, list[str]] = DISPLAY_GRAPH) -> dict[str, TopicPlan]:
    return {p.topic: p for p in plan_topics(config, graph, tf_available=False).plans}


def test_every_display_type_is_light_or_heavy() -> None:
    """A display type added to the decoders must be classed here: light ones are recorded by default."""
    from apollo_blender_core.session.decode.display_decoders import DISPLAY_DECODERS

    assert set(DISPLAY_DECODERS) == DISPLAY_TYPES | HEAVY_DISPLAY_TYPES
    assert {t.rsplit("/", 1)[1] for t in DISPLAY_TYPES} == {
        "OccupancyGrid", "Path", "Odometry", "PoseStamped", "PoseWithCovarianceStamped", "PoseArray", "PolygonStamped",
        "LaserScan", "MultiEchoLaserScan", "CameraInfo", "JointTrajectory", "MultiDOFJointTrajectory",
        "DisplayTrajectory", "DisplayRobotState"}
    assert {t.rsplit("/", 1)[1] for t in HEAVY_DISPLAY_TYPES} == {"PointCloud2", "Image", "CompressedImage"}


def test_light_displays_are_recorded_by_default_and_maps_latched() -> None:
    plans = planned(RecorderConfig(output=Path("x.mcap")))
    displays = {t for t, p in plans.items() if p.role == "displays"}
    assert displays == LIGHT and not HEAVY & set(plans)
    assert plans["/map"].latched and not plans["/scan"].latched and plans["/scan"].depth == 1000
    assert plans["/display_planned_path"].msgtype == "moveit_msgs/msg/DisplayTrajectory"
    assert not {t for t, p in planned(RecorderConfig(output=Path("x.mcap"), display_topics=())).items()
                if p.role == "displays"}


def test_heavy_displays_only_when_named() -> None:
    named = planned(RecorderConfig(output=Path("x.mcap"), heavy_topics=("/points",)))
    assert named["/points"].role == "heavy_displays" and named["/points"].depth == 100
    assert "/camera/image" not in named and set(named) >= LIGHT
    every = planned(RecorderConfig(output=Path("x.mcap"), heavy_topics=("*",)))
    assert {t for t, p in every.items() if p.role == "heavy_displays"} == HEAVY


def test_a_named_display_of_another_type_is_refused_with_a_word() -> None:
    config = RecorderConfig(output=Path("x.mcap"), display_topics=("/points",), heavy_topics=("/scan",))
    selection = plan_topics(config, DISPLAY_GRAPH, tf_available=False)
    assert not {"/points", "/scan"} & {p.topic for p in selection.plans}
    assert any(w.startswith("topic /scan has type sensor_msgs/msg/LaserScan, not sensor_msgs/msg/CompressedImage "
                            "or sensor_msgs/msg/Image or sensor_msgs/msg/PointCloud2") for w in selection.warnings)
    assert any("topic /points has type sensor_msgs/msg/PointCloud2" in w for w in selection.warnings)


def test_display_parameters_and_help() -> None:
    config = config_from_parameters(defaults(display_topics="/map,/odom", heavy_topics="['/points']"))
    assert config.display_topics == ("/map", "/odom") and config.heavy_topics == ("/points",)
    config = config_from_parameters(defaults(heavy_topics=["/points", "/camera/image"], display_topics=""))
    assert config.heavy_topics == ("/points", "/camera/image") and config.display_topics == ()
    assert config_from_parameters(defaults()) == RecorderConfig(output=config_from_parameters(defaults()).output)
    text = usage_text("rec", "Records.", PARAMETERS, "")
    assert re.search(r"^  display_topics +\['\*'\] +map, path, pose", text, re.M)
    assert re.search(r"^  heavy_topics +'' +point cloud and image topics", text, re.M)


def test_topic_names_and_lists() -> None:
    assert qualify_topic("joint_states", "/robot1") == "/robot1/joint_states"
    assert qualify_topic("/tf", "/robot1") == "/tf"
    with pytest.raises(SessionError, match="private"):
        qualify_topic("~/x")
    assert split_list("/a, /b /c") == ("/a", "/b", "/c")
    assert split_list(["/a", " ", "/b"]) == ("/a", "/b")
    assert split_list("") == () and split_list("[]") == ()
    assert split_list("[/a, '/b' \"/c\"]") == ("/a", "/b", "/c")
    assert default_output_name(0).startswith("apollo_session_") and default_output_name(0).endswith(".mcap")


def test_package_paths_mappings_and_roots(tmp_path: Path) -> None:
    (tmp_path / "ur_description").mkdir()
    mappings, roots = parse_package_paths([f"ur_description={tmp_path / 'ur_description'}", str(tmp_path)])
    assert mappings == (("ur_description", (tmp_path / "ur_description").resolve()),)
    assert roots == (tmp_path,)
    with pytest.raises(OptionError, match="PKG=DIR"):  # read as --package-path reads it
        parse_package_paths(["=/x"])
    with pytest.raises(OptionError, match="does not exist"):
        parse_package_paths([f"ur_description={tmp_path / 'nope'}"])


def test_output_must_be_writable_before_anything_starts(tmp_path: Path) -> None:
    assert check_output_writable(tmp_path / "a.mcap") == (tmp_path / "a.mcap").absolute()
    assert check_output_writable(tmp_path / "new" / "a.mcap") == tmp_path / "new" / "a.mcap"  # folders made
    assert (tmp_path / "new").is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputPathError, match="is a file, so no folder can be made under it"):
        check_output_writable(tmp_path / "file" / "a.mcap")
    with pytest.raises(OutputPathError, match="is a folder"):
        check_output_writable(tmp_path)


# -- parameters -----------------------------------------------------------------------------------------------


def test_parameters_accept_strings_lists_and_numbers(tmp_path: Path) -> None:
    config = config_from_parameters(defaults(
        output="run.mcap", joint_states_topics="/a,/b", extra_topics=["/c"], max_duration_s=5, record_tf="false",
        package_paths=f"ur_description={tmp_path}", embed_meshes="true",
    ))
    assert config.output == Path("run.mcap")
    assert config.joint_states_topics == ("/a", "/b") and config.extra_topics == ("/c",)
    assert config.max_duration_s == 5.0 and config.record_tf is False and config.embed_meshes is True
    assert config.package_paths == (("ur_description", tmp_path.resolve()),)
    assert config_from_parameters(defaults()).output.name.startswith("apollo_session_")


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"max_duration_s": "soon"}, "max_duration_s must be a number"),
        ({"flush_period_s": 0}, "flush_period_s must be > 0"),
        ({"record_tf": "maybe"}, "record_tf must be true or false"),
        ({"queue_size": 0}, "queue_size must be >= 1"),
        ({"executor": "multi"}, "executor must be"),
        ({"joint_states_topics": 3}, "joint_states_topics must be a list"),
    ],
)
def test_parameters_bad_values_name_the_parameter(overrides: dict[str, object], message: str) -> None:
    with pytest.raises(SessionError, match=message):
        config_from_parameters(defaults(**overrides))


def test_unknown_parameters_are_named_with_the_closest_valid_one() -> None:
    valid = [*PARAMETERS, "use_sim_time"]
    assert unknown_parameter_message(["max_duration_s", "use_sim_time"], valid, "rec") is None
    message = unknown_parameter_message(["max_duraton_s", "outptu", "zzz"], valid, "rec")
    assert message == ("unknown parameter 'max_duraton_s' (did you mean 'max_duration_s'?); "
                       "unknown parameter 'outptu' (did you mean 'output'?); unknown parameter 'zzz'; "
                       "'rec --help' lists the parameters")


def test_help_and_stray_arguments_are_found_outside_ros_args() -> None:
    ros = ["--ros-args", "-p", "output:=x.mcap", "--"]
    assert user_arguments([*ros, "-h", "--ros-args", "-r", "__node:=n"]) == ["-h"]
    assert help_requested(["--help"]) and help_requested([*ros, "-h"])
    assert not help_requested(["--ros-args", "-p", "output:=--help"]) and not help_requested([])
    check_no_user_arguments(["--ros-args", "-p", "a:=1"], "rec")
    with pytest.raises(SessionError, match="unexpected argument '-p': parameters go after --ros-args"):
        check_no_user_arguments(["-p", "max_duration_s:=1"], "rec")


def test_usage_lists_each_parameter_with_default_and_description() -> None:
    text = usage_text("rec", "Records.", {"output": ("", "the file"), "record_tf": (True, "record TF"),
                                          "max_duration_s": (0.0, "stop")}, "-p output:=a.mcap")
    assert text.splitlines()[0] == "usage: rec [--help] [--ros-args -p NAME:=VALUE [-p NAME:=VALUE ...]]"
    assert "Example: rec --ros-args -p output:=a.mcap" in text
    assert text.splitlines()[-3:] == ["  output          ''    the file", "  record_tf       true  record TF",
                                      "  max_duration_s  0.0   stop"]


def test_duration_limit_opens_at_the_first_message() -> None:
    limit = DurationLimit(limit_ns=2_000)
    assert not limit.expired(10**9)  # nothing received yet: however long discovery takes
    assert limit.admits(5_000) and limit.first_ns == 5_000
    assert limit.admits(7_000) and not limit.expired(7_000)
    assert not limit.admits(7_001) and limit.expired(7_001)
    unlimited = DurationLimit(limit_ns=0)
    assert unlimited.admits(1) and unlimited.admits(10**18) and not unlimited.expired(10**18)


# -- status ---------------------------------------------------------------------------------------------------


def test_status_line_rates_and_summary() -> None:
    stats = RecordingStats()
    js = stats.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    status_line(stats, elapsed_s=1.0, now_s=10.0, queued=0, file_bytes=0)
    js.received, js.written, js.dropped = 2000, 1990, 10
    js.first_ns, js.last_ns = 0, 1_989_000_000
    line = status_line(stats, elapsed_s=3.0, now_s=12.0, queued=5, file_bytes=3_400_000)
    assert "/joint_states 2000 @ 1.00 kHz" in line and "queue 5" in line and "lost 10" in line and "3.4 MB" in line
    lines = summary_lines(stats, path="x.mcap", elapsed_s=3.0, file_bytes=10, never_seen=["/gone"], error=None)
    assert lines[0].startswith("recording complete: x.mcap")
    assert any("1990 msgs" in ln and "1.00 kHz" in ln and "LOST 10" in ln for ln in lines)
    assert any("never published: /gone" in ln for ln in lines)
    failed = summary_lines(stats, path="x", elapsed_s=1, file_bytes=0, never_seen=[], error="disk full")
    assert failed[0].startswith("recording FAILED") and failed[-1] == "  error: disk full"
    assert format_rate(30.0) == "30 Hz" and format_rate(0.5) == "0.5 Hz"
    assert format_bytes(999) == "999 B" and format_bytes(1_500_000_000) == "1.5 GB"


# -- assets ---------------------------------------------------------------------------------------------------


def test_uri_joining_stays_inside_the_package() -> None:
    base = "package://pr2/meshes/base_v0/base.dae"
    assert resolve_reference(base, "base_color.tif") == "package://pr2/meshes/base_v0/base_color.tif"
    assert resolve_reference("package://pr2/meshes/a/b.dae", "../tex/c.png") == "package://pr2/meshes/tex/c.png"
    assert resolve_reference("package://pr2/b.dae", "../../x.png") is None
    assert resolve_reference("file:///r/m/b.obj", "b.mtl") == "file:///r/m/b.mtl"
    assert resolve_reference("package://p/a.gltf", "data:application/octet-stream;base64,AAAA") is None
    assert resolve_reference("package://p/a.dae", "/abs/t.png") == "/abs/t.png"


def test_referenced_files_of_obj_mtl_gltf_and_dae() -> None:
    assert file_references("a.obj", b"mtllib a.mtl\nv 0 0 0\n") == ["a.mtl"]
    assert file_references("a.mtl", b"newmtl m\nmap_Kd -bm 1 tex.png\nbump n.png\n") == ["tex.png", "n.png"]
    gltf = b'{"buffers": [{"uri": "a.bin"}], "images": [{"uri": "t.png"}]}'
    assert file_references("a.gltf", gltf) == ["a.bin", "t.png"]
    dae = b'<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema"><library_images><image id="i">' \
          b"<init_from>c.tif</init_from></image></library_images></COLLADA>"
    assert file_references("x.dae", dae) == ["c.tif"]


def test_ur5_meshes_resolve_from_package_paths_each_once() -> None:
    root = shared_data("urdf", "ur5")
    urdf = (root / "ur_description" / "urdf" / "ur5.urdf").read_text()
    uris = description_uris(urdf)
    assert len(uris) == 14 and all(u.startswith("package://ur_description/") for u in uris)
    embedded: dict[str, bytes] = {}
    collector = AssetCollector({"ur_description": root / "ur_description"})
    report = collector.collect(urdf, embedded.__setitem__)
    assert report.missing == [] and set(embedded) == set(uris)
    assert embedded[uris[0]] == (root / "ur_description" / uris[0].split("ur_description/", 1)[1]).read_bytes()
    again = collector.collect(urdf, embedded.__setitem__)  # the same description again: nothing new
    assert again.embedded == [] and again.already == 14
    # a bare folder holding the package works too
    assert AssetCollector(package_roots=[root]).collect(urdf, lambda u, d: None).missing == []


def test_pr2_textures_referenced_by_dae_are_embedded_and_absent_ones_reported() -> None:
    root = shared_data("urdf", "pr2")
    urdf = (root / "moveit_resources_pr2_description" / "urdf" / "robot.xml").read_text()
    embedded: dict[str, int] = {}
    collector = AssetCollector(package_roots=[root])
    report = collector.collect(urdf, lambda uri, data: embedded.__setitem__(uri, len(data)))
    textures = [u for u in embedded if u.endswith((".tif", ".png"))]
    referenced_by_dae = [u for u in textures if "/meshes/" in u]
    assert referenced_by_dae, "textures named inside the PR2's DAE files are embedded"
    assert all(u.startswith("package://moveit_resources_pr2_description/") for u in embedded)
    assert report.missing, "the data set deliberately lacks some bump maps"
    assert all(collector.resolve(u) is None for u in report.missing)


def test_missing_mesh_is_reported_not_raised(tmp_path: Path) -> None:
    urdf = '<robot name="r"><link name="a"><visual><geometry><mesh filename="package://nope/m.stl"/></geometry>' \
           "</visual></link></robot>"
    report = AssetCollector().collect(urdf, lambda u, d: None)
    assert report.missing == ["package://nope/m.stl"]
    with pytest.raises(SessionError, match="not XML"):
        AssetCollector().collect("", lambda u, d: None)


# -- sink (real SessionWriter, real threads) ------------------------------------------------------------------


def test_string_cdr_and_robot_name() -> None:
    assert decode_string_cdr(encode_string_cdr("<robot name='ur5'/>")) == "<robot name='ur5'/>"
    with pytest.raises(ValueError, match="at least 8 bytes"):
        decode_string_cdr(b"\x00\x01")
    assert robot_name_of('<?xml version="1.0"?>\n<robot name="ur5">') == "ur5"
    assert robot_name_of("<urdf/>") is None


def test_sink_writes_everything_and_embeds_meshes(tmp_path: Path) -> None:
    root = shared_data("urdf", "ur5")
    urdf = (root / "ur_description" / "urdf" / "ur5.urdf").read_text()
    stats = RecordingStats()
    out = tmp_path / "s.mcap"
    sink = SessionSink(SessionWriter(out), stats, assets=AssetCollector({"ur_description": root / "ur_description"}),
                       log=lambda text: None)
    describe = sink.add_topic("/robot_description", "std_msgs/msg/String", robot_description=True)
    chatter = sink.add_topic("/chatter", "std_msgs/msg/String")
    describe(encode_string_cdr(urdf))
    for k in range(5000):
        chatter(encode_string_cdr(f"hello {k}"))
    sink.close()
    assert stats.topics["/chatter"].written == 5000 and stats.dropped == 0 and stats.assets_embedded == 14
    with out.open("rb") as handle:
        reader = make_reader(handle)
        counts = reader.get_summary().statistics.channel_message_counts  # type: ignore[union-attr]
        assert sorted(counts.values()) == [1, 5000]
        assert len(list(reader.iter_attachments())) == 14
        meta = [m for m in reader.iter_metadata()][-1].metadata
        assert meta["robot_name"] == "ur5_robot" and '"dropped": 0' in meta["info"]


class SlowWriter(SessionWriter):
    """A real writer whose disk is slow, to overflow the sink's bounded queue."""

    gate = threading.Event()

    def write(self, channel_id: int, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        self.gate.wait(5.0)
        super().write(channel_id, data, log_time_ns, publish_time_ns)


def test_sink_counts_what_a_full_queue_drops(tmp_path: Path) -> None:
    stats = RecordingStats()
    writer = SlowWriter(tmp_path / "slow.mcap")
    sink = SessionSink(writer, stats, queue_size=100, log=lambda text: None)
    on_message = sink.add_topic("/chatter", "std_msgs/msg/String")
    for k in range(1000):
        on_message(encode_string_cdr(str(k)))
    SlowWriter.gate.set()
    sink.close()
    counter = stats.topics["/chatter"]
    assert counter.received == 1000
    assert counter.dropped >= 899 and counter.written + counter.dropped == 1000
    assert sink.loss_info()["dropped_per_topic"] == {"/chatter": counter.dropped}


def test_sink_bounds_the_queue_in_bytes_too(tmp_path: Path) -> None:
    stats = RecordingStats()
    SlowWriter.gate.clear()
    sink = SessionSink(SlowWriter(tmp_path / "bytes.mcap"), stats, queue_bytes=100_000, log=lambda text: None)
    on_message = sink.add_topic("/big", "std_msgs/msg/String")
    big = encode_string_cdr("x" * 10_000)
    for _ in range(100):
        on_message(big)
    assert 8 <= sink.queued <= 10 and sink.queued_bytes <= 100_000  # a message that would pass it is dropped
    on_message(encode_string_cdr("x" * 200_000))  # bigger than the whole bound: dropped and counted
    SlowWriter.gate.set()
    sink.close()
    counter = stats.topics["/big"]
    assert counter.dropped >= 89 and counter.written + counter.dropped == 101 and sink.queued_bytes == 0


def test_sink_stops_on_a_failed_write_and_keeps_what_was_written(tmp_path: Path) -> None:
    import resource

    stats = RecordingStats()
    out = tmp_path / "full.mcap"
    sink = SessionSink(SessionWriter(out, flush_period_s=0.05), stats, log=lambda text: None)
    on_message = sink.add_topic("/chatter", "std_msgs/msg/String")
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    noise = os.urandom(2000)  # incompressible, so the limit is reached after ~100 messages
    payload = b"\x00\x01\x00\x00" + struct.pack("<I", len(noise)) + noise
    try:
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, hard))  # "disk full" for this process's files
        deadline = time.monotonic() + 20
        while sink.failed is None and time.monotonic() < deadline:
            on_message(payload)
            time.sleep(0.0005)
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))
    assert sink.failed is not None and "cannot write session file" in sink.failed
    with pytest.raises(SessionError):
        sink.close()
    assert stats.topics["/chatter"].written > 0
    # what was flushed before the failure is still there: read the complete chunks of the truncated file
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    readable = 0
    with out.open("rb") as handle:
        try:
            for record in StreamReader(handle, skip_magic=False).records:
                readable += isinstance(record, Message)
        except Exception:  # the torn end of the file
            pass
    assert readable > 10


def test_changed_robot_description_is_recorded_with_its_new_meshes(tmp_path: Path) -> None:
    ur5 = shared_data("urdf", "ur5")
    fanuc = shared_data("urdf", "fanuc")
    fanuc_urdf = next(fanuc.rglob("*.urdf"))
    stats = RecordingStats()
    out = tmp_path / "two.mcap"
    collector = AssetCollector(package_roots=[ur5, fanuc])
    sink = SessionSink(SessionWriter(out), stats, assets=collector, log=lambda text: None)
    describe = sink.add_topic("/robot_description", "std_msgs/msg/String", robot_description=True)
    ur5_text = (ur5 / "ur_description" / "urdf" / "ur5.urdf").read_text()
    describe(encode_string_cdr(ur5_text))
    describe(encode_string_cdr(ur5_text))  # republished unchanged: nothing new to embed
    describe(encode_string_cdr(fanuc_urdf.read_text()))
    sink.close()
    fanuc_uris = description_uris(fanuc_urdf.read_text())
    assert sink.descriptions == 3 and stats.missing_assets == []
    with out.open("rb") as handle:
        names = [a.name for a in make_reader(handle).iter_attachments()]
    assert len(names) == len(set(names)) == 14 + len(fanuc_uris)
    assert set(fanuc_uris) <= set(names)


# -- message definitions of installed types -------------------------------------------------------------------


def write_msg(prefix: Path, msgtype: str, text: str) -> None:
    pkg, name = msgtype.split("/")
    folder = prefix / "share" / pkg / "msg"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.msg").write_text(text)


def test_installed_msgdef_follows_rosbag2_layout(tmp_path: Path) -> None:
    write_msg(tmp_path, "my_pkg/Custom", "# a custom type\nHeader header\ngeometry_msgs/Point[] pts\nOther o\n"
                                         "uint8 MODE_A=1\nstring<=10 label\n")
    write_msg(tmp_path, "my_pkg/Other", "float64[3] v\n")
    write_msg(tmp_path, "std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n")
    write_msg(tmp_path, "builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n")
    write_msg(tmp_path, "geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n")
    from apollo_blender_ros.msgdefs import installed_msgdef

    text = installed_msgdef("my_pkg/msg/Custom", [tmp_path])
    sections = text.split("=" * 80 + "\nMSG: ")
    assert [s.split("\n", 1)[0] for s in sections[1:]] == [
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Point", "my_pkg/Other"]
    from rosbags.typesys import get_types_from_msg

    types = get_types_from_msg(text, "my_pkg/msg/Custom")
    assert {"my_pkg/msg/Custom", "my_pkg/msg/Other", "std_msgs/msg/Header", "geometry_msgs/msg/Point"} <= set(types)
    with pytest.raises(SessionError, match="source the workspace"):
        installed_msgdef("nope_pkg/msg/Missing", [tmp_path])
    write_msg(tmp_path, "my_pkg/Broken", "my_pkg/Absent a\n")
    with pytest.raises(SessionError, match="uses my_pkg/Absent"):
        installed_msgdef("my_pkg/msg/Broken", [tmp_path])


def test_installed_msgdef_matches_rosbags_for_real_types() -> None:
    from rosbags.typesys import get_types_from_msg

    from apollo_blender_core.session.writer import msgdef_for
    from apollo_blender_ros.msgdefs import ament_prefixes, find_msg_file, installed_msgdef

    if find_msg_file("visualization_msgs/msg/MarkerArray", ament_prefixes()) is None:
        pytest.skip("needs the ROS message packages' share/ folders (the .venv with the ROS wheels)")
    for msgtype in ("visualization_msgs/msg/MarkerArray", "sensor_msgs/msg/JointState"):
        ours = get_types_from_msg(installed_msgdef(msgtype), msgtype)
        theirs = get_types_from_msg(msgdef_for(msgtype), msgtype)
        assert ours == theirs


def test_live_help_names_every_topic_kind_live_mirrors_by_default(capsys: pytest.CaptureFixture[str]) -> None:
    from apollo_blender_core.cli import main
    from apollo_blender_ros.topics import DISPLAY_TYPES, HEAVY_DISPLAY_TYPES, LIVE_TOPICS, describe_topics

    with pytest.raises(SystemExit):
        main(["live", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    for name in ("/robot_description", "/joint_states", "/tf", "/tf_static", "every Marker and MarkerArray topic"):
        assert name in help_text, name
    for msgtype in DISPLAY_TYPES | HEAVY_DISPLAY_TYPES:  # the heavy ones (clouds, images) too: a view shows them
        assert msgtype.rsplit("/", 1)[-1] in help_text, msgtype
    assert describe_topics(LIVE_TOPICS) in help_text
    named = RecorderConfig(output=Path("x.mcap"), robot_description_topic="", joint_states_topics=("/js",),
                           marker_topics=(), marker_array_topics=("/viz",), record_tf=False, display_topics=("/scan",))
    assert describe_topics(named) == "/js, /viz, /scan"
