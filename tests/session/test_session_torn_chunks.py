"""Files cut inside a chunk (a killed ``ros2 bag record``): reading, ``info`` and ``session repair`` keep every
complete record before the cut, for uncompressed, LZ4 and zstd chunks.

The expected counts come from the intact file: its records are walked here with ``struct`` (not with the code
under test) to find where each record ends, in the file or, inside a compressed chunk, in the decompressed
stream; a record counts as complete when its last byte lies before the cut (for a compressed chunk: inside what
the bytes before the cut decompress to).
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import lz4.frame
import numpy as np
import pytest
import zstandard
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_typestore

from apollo_blender_core.cli import main
from apollo_blender_core.errors import SessionError
from apollo_blender_core.session import read_session, repair_session
from apollo_blender_core.session.writer import msgdef_for

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types
URDF = '<robot name="torn"><link name="base"/></robot>'
N_STATES = 1500
COMPRESSIONS = {"none": CompressionType.NONE, "lz4": CompressionType.LZ4, "zstd": CompressionType.ZSTD}


def joint_state(k: int) -> bytes:
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id=""),
        name=[f"joint_{i}" for i in range(6)], position=np.sin(np.arange(6) + k * 0.01),
        velocity=np.zeros(6), effort=np.zeros(6))
    return bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def write_bag(path: Path, compression: str, chunk_size: int) -> None:
    """A rosbag2-style MCAP: a latched description, then joint states, in chunks of ``chunk_size`` bytes."""
    with open(path, "wb") as f:
        w = Writer(f, compression=COMPRESSIONS[compression], chunk_size=chunk_size)
        w.start(profile="ros2", library="rosbag2")
        desc = w.register_channel("/robot_description", "cdr", w.register_schema(
            "std_msgs/msg/String", "ros2msg", msgdef_for("std_msgs/msg/String").encode()))
        text = URDF.encode() + b"\x00"
        w.add_message(desc, 1, b"\x00\x01\x00\x00" + struct.pack("<I", len(text)) + text, 1, 0)
        js = w.register_channel("/joint_states", "cdr", w.register_schema(
            "sensor_msgs/msg/JointState", "ros2msg", msgdef_for("sensor_msgs/msg/JointState").encode()))
        for k in range(N_STATES):
            w.add_message(js, 10 + k * 1_000_000, joint_state(k), 10 + k * 1_000_000, k)
        w.finish()


def _records(buf: bytes, start: int, end: int) -> list[tuple[int, int, int]]:
    """(opcode, start, end) of the records in ``buf[start:end]``."""
    out, pos = [], start
    while pos + 9 <= end:
        op, length = struct.unpack_from("<BQ", buf, pos)
        out.append((op, pos, pos + 9 + length))
        pos += 9 + length
    return out


def _decompress(compression: str, data: bytes, *, part: bool) -> bytes:
    if compression == "lz4":
        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data) if part else lz4.frame.decompress(data))
    if compression == "zstd":
        if part:
            return bytes(zstandard.ZstdDecompressor().decompressobj().decompress(data))
        return bytes(zstandard.ZstdDecompressor().decompress(data, max_output_size=1 << 30))
    return data


def complete_messages(data: bytes, cut: int) -> dict[int, int]:
    """Message records per channel id that lie wholly in ``data[:cut]``, the intact file being ``data``."""
    counts: dict[int, int] = {}
    for op, start, end in _records(data, 8, len(data) - 8):
        if op == 0x05 and end <= cut:
            channel = struct.unpack_from("<H", data, start + 9)[0]
            counts[channel] = counts.get(channel, 0) + 1
        if op != 0x06 or start + 9 >= cut:
            continue
        (name_len,) = struct.unpack_from("<I", data, start + 9 + 28)
        compression = data[start + 9 + 32 : start + 9 + 32 + name_len].decode()
        stored_at = start + 9 + 32 + name_len + 8
        inner = _decompress(compression, data[stored_at:end], part=False)
        available = len(inner) if end <= cut else len(_decompress(compression, data[stored_at:cut], part=True))
        for op_in, s_in, e_in in _records(inner, 0, len(inner)):
            if op_in == 0x05 and e_in <= available:
                channel = struct.unpack_from("<H", inner, s_in + 9)[0]
                counts[channel] = counts.get(channel, 0) + 1
    return counts


def cut_offsets(data: bytes) -> list[int]:
    """Cuts inside the header, around every top-level record boundary, through each chunk's bytes and inside the
    summary."""
    offsets = {5, 12, 20}
    tops = _records(data, 8, len(data) - 8)
    for op, start, end in tops:
        offsets.update({start + 4, end - 1})
        if op == 0x06:
            offsets.update(start + (end - start) * i // 7 for i in range(1, 7))
    summary = [start for op, start, _ in tops if op == 0x0F]
    offsets.update(summary[0] + d for d in (3, 40, 200) if summary)
    return sorted(o for o in offsets if 0 < o < len(data))


@pytest.fixture(scope="module", params=sorted(COMPRESSIONS))
def intact(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, bytes]:
    path = tmp_path_factory.mktemp(request.param) / "bag.mcap"
    write_bag(path, request.param, chunk_size=150_000)
    return request.param, path, path.read_bytes()


def test_every_complete_record_before_a_cut_is_read(intact: tuple[str, Path, bytes], tmp_path: Path) -> None:
    compression, path, data = intact
    full = read_session(path)
    assert len(full.joint_states) == N_STATES
    cut_file = tmp_path / "cut.mcap"
    salvaged_in_chunk = 0
    data_end = next(end for op, _, end in _records(data, 8, len(data) - 8) if op == 0x0F)
    for cut in cut_offsets(data):
        cut_file.write_bytes(data[:cut])
        expected = complete_messages(data, cut)
        try:
            session = read_session(cut_file)
        except SessionError:
            assert not expected  # only a file too short to hold anything is refused
            continue
        n = len(session.joint_states)
        assert n == expected.get(2, 0), f"{compression} cut at {cut}"
        assert session.robot_description == (URDF if expected.get(1) else None)
        if n:
            np.testing.assert_array_equal(session.joint_states.positions, full.joint_states.positions[:n])
            np.testing.assert_array_equal(session.joint_states.stamps_ns, full.joint_states.stamps_ns[:n])
        if cut < data_end:  # the data section is cut: said, with the way to a complete file
            assert any("ends early" in p and "session repair" in p for p in session.problems)
        salvaged_in_chunk += n % 1000 != 0
    assert salvaged_in_chunk > 5  # the cuts land inside chunks, and their records are read


def test_a_cut_inside_the_first_chunk_keeps_the_description_and_states(tmp_path: Path) -> None:
    """``ros2 bag record``'s default: uncompressed chunks; one killed inside its first chunk."""
    path = tmp_path / "bag.mcap"
    write_bag(path, "none", chunk_size=10_000_000)  # everything in one chunk
    data = path.read_bytes()
    chunk_start, chunk_end = next((s, e) for op, s, e in _records(data, 8, len(data) - 8) if op == 0x06)
    cut = chunk_start + (chunk_end - chunk_start) * 2 // 3
    killed = tmp_path / "killed.mcap"
    killed.write_bytes(data[:cut])
    expected = complete_messages(data, cut)[2]
    assert 900 < expected < N_STATES
    session = read_session(killed)
    assert session.robot_description == URDF and len(session.joint_states) == expected

    fixed = tmp_path / "fixed.mcap"
    report = repair_session(killed, fixed)
    assert report.messages == expected + 1 and not report.complete
    with open(fixed, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert sum(summary.statistics.channel_message_counts.values()) == expected + 1
        kept = [bytes(m.data) for _, _, m in reader.iter_messages(topics=["/joint_states"])]
    assert kept == [joint_state(k) for k in range(expected)]  # the same bytes, nothing invented


@pytest.mark.parametrize("compression", sorted(COMPRESSIONS))
def test_repair_and_info_keep_what_reading_keeps(compression: str, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "bag.mcap"
    write_bag(path, compression, chunk_size=100_000)
    data = path.read_bytes()
    cut_file, fixed = tmp_path / "cut.mcap", tmp_path / "fixed.mcap"
    for cut in cut_offsets(data)[3::4]:
        cut_file.write_bytes(data[:cut])
        expected = complete_messages(data, cut)
        if not expected:
            continue
        assert main(["session", "repair", str(cut_file), "-o", str(fixed)]) == 0
        assert f"{sum(expected.values())} messages" in capsys.readouterr().out
        assert main(["info", "--json", str(cut_file)]) == 0
        info = json.loads(capsys.readouterr().out)
        assert info["joint_states"] == expected.get(2, 0)
        assert len(read_session(fixed).joint_states) == expected.get(2, 0)
