"""Progress draws a live bar only on a terminal; in a log it is a few plain lines without escape codes."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import pytest

from apollo_blender_core.progress import Progress
from apollo_blender_core.session import SessionWriter

CONTROL = ("\r", "\x1b")


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_it_prints_a_line_per_tenth_and_a_last_line() -> None:
    log = io.StringIO()
    with Progress(1000, desc="bag.mcap", unit="msg", stream=log) as bar:
        for _ in range(1000):
            bar.update()
    text = log.getvalue()
    assert not any(c in text for c in CONTROL)
    lines = text.splitlines()
    assert lines[:9] == [f"bag.mcap: {100 * k}/1000 msg ({10 * k}%)" for k in range(1, 10)]
    assert lines[9].startswith("bag.mcap: done, 1000/1000 msg in ") and lines[9].endswith(" s")
    assert len(lines) == 10


def test_on_a_terminal_it_is_a_tqdm_bar() -> None:
    screen = Terminal()
    bar = Progress(10, desc="meshes", unit="link", stream=screen)
    assert bar.is_terminal_bar
    bar.update(5)
    bar.close()
    assert "\r" in screen.getvalue() and "meshes" in screen.getvalue()


def test_disabled_prints_nothing_and_stages_print_one_line_each() -> None:
    log = io.StringIO()
    quiet = Progress(3, enabled=False, stream=log)
    quiet.update(3)
    quiet.set_description("x")
    quiet.close()
    assert log.getvalue() == ""
    stages = Progress(2, desc="replay", unit="stage", stream=log)
    for name in ("read", "plan"):
        stages.set_description(name)
        stages.update()
    stages.set_postfix("w1 2.00/s")
    stages.close()
    lines = log.getvalue().splitlines()
    assert lines[:2] == ["read: 0/2 stage done", "plan: 1/2 stage done"]
    assert lines[2].startswith("plan: done, 2/2 stage in ") and lines[2].endswith(" s (w1 2.00/s)")


def test_bytes_are_scaled_and_a_count_can_be_set() -> None:
    log = io.StringIO()
    bar = Progress(2_000_000, unit="B", unit_scale=True, desc="repair s.mcap", stream=log)
    bar.set_count(1_500_000)
    bar.close()
    assert log.getvalue().splitlines()[0] == "repair s.mcap: 1.5 MB/2.0 MB (75%)"


def test_the_cli_writes_plain_progress_lines_into_a_log(tmp_path: Path) -> None:
    pytest.importorskip("rosbags")
    path = tmp_path / "s.mcap"
    with SessionWriter(path) as writer:
        topic = writer.add_topic("/chatter", "std_msgs/msg/String")
        for k in range(20):
            writer.write(topic, b"\x00\x01\x00\x00\x03\x00\x00\x00hi\x00", 1_700_000_000_000_000_000 + k)
    run = subprocess.run([sys.executable, "-m", "apollo_blender_core.cli", "info", str(path)], capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert not any(c in run.stderr for c in CONTROL), run.stderr
    assert any(line.startswith("s.mcap: done, ") for line in run.stderr.splitlines()), run.stderr
