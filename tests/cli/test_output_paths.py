"""Output paths that cannot be written are an ``error:`` before any work, for every command that writes a file.

The inputs named here do not exist, so a command that got past its output check would fail on them instead, with
another message: each test shows the output was checked first, and that nothing was created on the way.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from apollo_blender_core.cli import main
from apollo_blender_core.cli.common import check_output_path
from apollo_blender_core.errors import OutputPathError


def _commands(tmp_path: Path, out: Path) -> dict[str, list[str]]:
    """Each writing command with ``out`` as its output (file outputs get the suffix the command wants)."""
    missing = str(tmp_path / "no_such_input")
    return {
        "replay -o": ["replay", missing, "-o", str(out.with_suffix(".blend"))],
        "replay --render": ["replay", missing, "--render", str(out.with_suffix(".png"))],
        "render -o": ["render", missing + ".blend", "-o", str(out.with_suffix(".mp4"))],
        "convert -o": ["convert", missing + ".bag", "-o", str(out.with_suffix(".mcap"))],
    }


def _run(argv: list[str], capsys: Any) -> str:
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: "), err
    assert "Traceback" not in err
    return err


def _tree(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*"))


@pytest.mark.parametrize("command", ["replay -o", "replay --render", "render -o", "convert -o"])
def test_a_virtual_file_system_is_refused_before_any_work(tmp_path: Path, capsys: Any, command: str) -> None:
    out = Path("/proc/apollo_out/x")
    argv = _commands(tmp_path, out)[command]
    err = _run(argv, capsys)
    assert "/proc/apollo_out/x" in err and "cannot create files in /proc" in err
    assert "no_such_input" not in err  # the input was never looked at
    assert not Path("/proc/apollo_out").exists()


@pytest.mark.parametrize("command", ["replay -o", "replay --render", "render -o", "convert -o"])
def test_a_file_where_a_folder_must_be_is_refused(tmp_path: Path, capsys: Any, command: str) -> None:
    blocker = tmp_path / "plain_file"
    blocker.write_text("x")
    before = _tree(tmp_path)
    err = _run(_commands(tmp_path, blocker / "deeper" / "out")[command], capsys)
    assert f"{blocker} is a file, so no folder can be made under it" in err
    assert _tree(tmp_path) == before


@pytest.mark.parametrize("command", ["replay -o", "replay --render", "convert -o"])
def test_a_folder_where_a_file_must_be_is_refused(tmp_path: Path, capsys: Any, command: str) -> None:
    argv = _commands(tmp_path, tmp_path / "out")[command]
    Path(argv[-1]).mkdir()
    before = _tree(tmp_path)
    err = _run(argv, capsys)
    assert f"{argv[-1]}: is a folder; give a file name" in err
    assert _tree(tmp_path) == before


def test_unsupported_extensions_name_the_ones_that_work(tmp_path: Path, capsys: Any) -> None:
    cases = [
        (["replay", str(tmp_path / "in.mcap"), "-o", str(tmp_path / "scene.txt")], "-o", ".blend"),
        (["replay", str(tmp_path / "in.mcap"), "--render", str(tmp_path / "x.gif")], "--render", ".png or .mp4"),
        (["convert", str(tmp_path / "in.bag"), "-o", str(tmp_path / "s.db3")], "-o", ".mcap"),
    ]
    for argv, option, wanted in cases:
        err = _run(argv, capsys)
        assert f"{option} {argv[-1]}: must end in {wanted}" in err
    assert _tree(tmp_path) == []


def test_render_and_urdd_build_want_a_folder_not_a_file(tmp_path: Path, capsys: Any) -> None:
    taken = tmp_path / "frames.png"
    taken.write_text("x")
    err = _run(["render", str(tmp_path / "s.blend"), "-o", str(taken)], capsys)
    assert f"-o {taken}: is a file; give a folder" in err
    err = _run(["urdd", "build", str(tmp_path / "robot.urdf"), "-o", str(taken)], capsys)
    assert f"-o {taken}: is a file; give a folder" in err
    err = _run(["urdd", "build", str(tmp_path / "robot.urdf"), "-o", "/proc/apollo_root"], capsys)
    assert "-o /proc/apollo_root: cannot create files in /proc" in err
    assert _tree(tmp_path) == [taken]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_folder_without_write_permission_is_refused(tmp_path: Path) -> None:
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        with pytest.raises(OutputPathError, match=r"cannot create files in .*locked"):
            check_output_path(locked / "new" / "x.png", suffixes=(".png",))
    finally:
        locked.chmod(0o755)


def test_writable_paths_pass_and_create_nothing(tmp_path: Path) -> None:
    deep = tmp_path / "a" / "b" / "still.PNG"
    assert check_output_path(deep, suffixes=(".png", ".mp4")) == deep
    existing = tmp_path / "scene.blend"
    existing.write_text("old")
    assert check_output_path(existing, suffixes=(".blend",)) == existing
    assert check_output_path(tmp_path / "root", kind="folder") == tmp_path / "root"
    assert check_output_path(tmp_path, kind="folder") == tmp_path
    assert _tree(tmp_path) == [existing]
