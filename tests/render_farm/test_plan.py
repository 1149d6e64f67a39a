"""The farm's pure parts: content-addressed names, frame ranges, chunks, outputs, the MP4 encoder and the CLI's
checks that run before any cluster exists."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from apollo_blender_core.cli import main
from apollo_blender_core.errors import OptionError, RenderError
from apollo_blender_core.planning.quality import parse_resolution
from apollo_blender_core.planning.replay_plan import parse_frame_range
from apollo_blender_core.render_farm.cluster import check_scheduler_address
from apollo_blender_core.render_farm.plan import (
    RenderSettings,
    chunk_frames,
    default_chunk_size,
    frame_name,
    output_paths,
    resolve_frame_range,
    scene_digest,
    workers_worth_adding,
)


def test_frame_names_change_with_scene_settings_and_frame_only() -> None:
    base = RenderSettings(resolution=(64, 48))
    name = frame_name("a" * 16, base, 7)
    assert name == f"{'a' * 16}-{base.digest()}-000007.png"
    assert frame_name("b" * 16, base, 7) != name
    assert frame_name("a" * 16, base, 8) != name
    for changed in (RenderSettings(resolution=(64, 50)), RenderSettings(resolution=(64, 48), samples=4),
                    RenderSettings(resolution=(64, 48), engine="cycles")):
        assert frame_name("a" * 16, changed, 7) != name
    # threads never change pixels; the device matters to Cycles only
    assert frame_name("a" * 16, RenderSettings(resolution=(64, 48), threads=1, device="auto"), 7) == name
    cycles = RenderSettings(engine="cycles", resolution=(64, 48))
    assert cycles.digest() != RenderSettings(engine="cycles", resolution=(64, 48), device="auto").digest()


def test_scene_digest_follows_the_bytes(tmp_path: Path) -> None:
    one, two, copy = tmp_path / "one.blend", tmp_path / "two.blend", tmp_path / "copy.blend"
    one.write_bytes(b"BLENDER scene one")
    two.write_bytes(b"BLENDER scene two")
    copy.write_bytes(one.read_bytes())
    assert scene_digest(one) == scene_digest(copy) != scene_digest(two)
    assert len(scene_digest(one)) == 16


def test_frame_ranges_resolve_against_the_scene() -> None:
    assert resolve_frame_range(parse_frame_range(None), 1, 12) == list(range(1, 13))
    assert resolve_frame_range(parse_frame_range("3:5"), 1, 12) == [3, 4, 5]
    assert resolve_frame_range(parse_frame_range("-2:-1"), 1, 12) == [11, 12]
    assert resolve_frame_range(parse_frame_range("10:"), 1, 12) == [10, 11, 12]
    assert resolve_frame_range(parse_frame_range("4"), 1, 12) == [4]
    for text, message in (("5:2", "ends before it starts"), ("a:b", "integers"), ("1:2:3", "must be A:B")):
        with pytest.raises(OptionError, match=message):
            parse_frame_range(text)
    with pytest.raises(RenderError, match=r"outside the scene's frames 1\.\.12"):
        resolve_frame_range(parse_frame_range("10:20"), 1, 12)
    with pytest.raises(RenderError, match="ends before it starts"):
        resolve_frame_range(parse_frame_range("10:-5"), 1, 12)


def test_chunks_cover_every_frame_once() -> None:
    frames = list(range(3, 14))
    chunks = chunk_frames(frames, 4)
    assert chunks == [[3, 4, 5, 6], [7, 8, 9, 10], [11, 12, 13]]
    assert default_chunk_size(12, 2) == 1 and default_chunk_size(400, 2) == 16 and default_chunk_size(80, 2) == 10
    with pytest.raises(RenderError, match="chunk size must be >= 1"):
        chunk_frames(frames, 0)


def test_outputs_and_settings_are_checked(tmp_path: Path) -> None:
    assert output_paths(tmp_path / "clip.mp4") == (tmp_path / "clip_frames", tmp_path / "clip.mp4")
    assert output_paths(tmp_path / "frames") == (tmp_path / "frames", None)
    with pytest.raises(RenderError, match=r"a folder for the frames or a \.mp4"):
        output_paths(tmp_path / "clip.avi")
    assert parse_resolution("64x48") == (64, 48)
    for bad, message in ((dict(engine="povray"), "unknown engine"), (dict(device="tpu"), "unknown device"),
                         (dict(samples=0), "samples must be >= 1"), (dict(resolution=(0, 4)), "positive")):
        with pytest.raises(RenderError, match=message):
            RenderSettings(**bad)  # type: ignore[arg-type]
    assert check_scheduler_address("10.0.0.5:8787") == "tcp://10.0.0.5:8787"
    assert check_scheduler_address("tcp://head") == "tcp://head:8786"
    with pytest.raises(RenderError, match="tcp://HOST:8786"):
        check_scheduler_address("http://host:8786/x")


def test_the_mp4_holds_every_frame_at_the_fps(tmp_path: Path) -> None:
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="needs the render extra (imageio-ffmpeg)")
    from apollo_blender_core.blender.video import assemble_mp4

    exe = imageio_ffmpeg.get_ffmpeg_exe()
    subprocess.run([exe, "-loglevel", "error", "-f", "lavfi", "-i", "testsrc=size=63x47:rate=1", "-frames:v", "9",
                    str(tmp_path / "f%02d.png")], check=True)
    frames = sorted(tmp_path.glob("f*.png"))
    assert len(frames) == 9
    video = assemble_mp4(frames, tmp_path / "out" / "clip.mp4", 29.97)  # odd size: padded to even
    count, seconds = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert count == 9 and seconds == pytest.approx(9 / 29.97, abs=0.02)
    (tmp_path / "broken.png").write_bytes(b"not a png")
    with pytest.raises(RenderError, match="FFmpeg could not encode"):
        assemble_mp4([tmp_path / "broken.png"], tmp_path / "bad.mp4", 24)
    assert not (tmp_path / "bad.mp4").exists()


def test_cli_rejects_bad_input_before_rendering(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene.blend"
    scene.write_bytes(b"BLENDER")
    cases = [
        (["render", str(tmp_path / "missing.blend"), "-o", str(tmp_path / "out")], "does not exist"),
        (["render", str(tmp_path), "-o", str(tmp_path / "out")], "must be a .blend file"),
        (["render", str(scene), "-o", str(tmp_path / "out"), "--frames", "9:3"], "ends before it starts"),
        (["render", str(scene), "-o", str(tmp_path / "out"), "--resolution", "64by48"], "WIDTHxHEIGHT"),
        (["render", str(scene), "-o", str(tmp_path / "out"), "--chunk", "0"], "--chunk must be >= 1"),
        (["render", str(scene), "-o", str(tmp_path / "out.gif")], "a folder for the frames or a .mp4"),
        (["render", str(scene), "-o", str(tmp_path / "out"), "--scheduler", "http://x"], "tcp://HOST:8786"),
    ]
    for argv, message in cases:
        assert main(argv) == 1, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and message in err and "Traceback" not in err, (argv, err)
    assert not (tmp_path / "out").exists()


def test_a_worker_is_added_only_when_the_work_left_outlasts_its_start_up() -> None:
    # 24 cheap frames (0.1 s) against a 2.5 s start-up: one worker does them before another would be ready
    assert workers_worth_adding(24, 0.1, 2.5, running=1, most=2, chunks_waiting=5) == 0
    # 100 frames of 0.3 s: 30 s of work, the second worker pays
    assert workers_worth_adding(100, 0.3, 2.5, running=1, most=2, chunks_waiting=5) == 1
    # the margin: 4.8 s of work left outlasts one 2.5 s start-up, but not two
    assert workers_worth_adding(16, 0.3, 2.5, running=1, most=2, chunks_waiting=5) == 0
    # never more than allowed, than the chunks nobody has started, nor any while the frame time is unknown
    assert workers_worth_adding(1000, 1.0, 2.5, running=1, most=8, chunks_waiting=3) == 3
    assert workers_worth_adding(1000, 1.0, 2.5, running=4, most=4, chunks_waiting=9) == 0
    assert workers_worth_adding(1000, 1.0, 2.5, running=1, most=4, chunks_waiting=0) == 0
    assert workers_worth_adding(1000, 0.0, 2.5, running=1, most=4, chunks_waiting=9) == 0
    # no more than the idle cores: a new worker on a busy machine only takes CPU from the running ones
    assert workers_worth_adding(1000, 1.0, 2.5, running=1, most=4, chunks_waiting=9, idle_cores=-6.5) == 0
    assert workers_worth_adding(1000, 1.0, 2.5, running=1, most=4, chunks_waiting=9, idle_cores=1.6) == 2
    # the work is shared by the running workers
    assert workers_worth_adding(60, 0.3, 2.5, running=4, most=8, chunks_waiting=9) == 0
