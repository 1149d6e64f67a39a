"""The MCAP scan reads and decompresses chunks in a thread ahead of the walk: the records come in file order, and
a consumer that stops early (or a damaged file) leaves no thread behind."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest

from apollo_blender_core.session import SessionWriter
from apollo_blender_core.session.sources.mcap_records import Handlers, TornFileError
from apollo_blender_core.session.sources.mcap_scan import scan_mcap


def _read_ahead_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name == "mcap-read-ahead"]


def _write(path: Path, n: int) -> None:
    with SessionWriter(path) as writer:
        topic = writer.add_topic("/numbers", "std_msgs/msg/String")
        for k in range(n):  # ~20 kB each: many 1 MB chunks
            writer.write(topic, k.to_bytes(4, "little") + bytes(20_000), k * 1_000_000)


def _handlers() -> Handlers:
    return Handlers(on_schema=lambda record: None, on_channel=lambda record: None)


def test_records_come_in_file_order_and_an_early_stop_ends_the_thread(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    _write(path, 400)
    with open(path, "rb") as f:
        numbers = [int.from_bytes(record[4][:4], "little") for record in scan_mcap(f, _handlers())]
    assert numbers == list(range(400))
    with open(path, "rb") as f:
        records = scan_mcap(f, _handlers())
        first = [next(records) for _ in range(3)]
        assert _read_ahead_threads()  # reading ahead
        records.close()
    assert [int.from_bytes(r[4][:4], "little") for r in first] == [0, 1, 2]  # type: ignore[index]
    assert not _read_ahead_threads()


def test_a_file_cut_short_raises_in_order_and_ends_the_thread(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    _write(path, 400)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    got: list[int] = []
    with open(cut, "rb") as f, pytest.raises(TornFileError, match="ends inside the chunk"):
        for record in scan_mcap(f, _handlers()):
            got.append(int.from_bytes(record[4][:4], "little"))  # type: ignore[index]
    assert got == list(range(len(got))) and 100 < len(got) < 300
    assert not _read_ahead_threads()
