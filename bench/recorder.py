"""Recorder throughput and CPU: ``.venv/bin/python bench/recorder.py [--duration 30] [--quick]``.

Runs the recorder node against the synthetic load (1 kHz JointState + 30 Hz MarkerArray of 100 LINE_STRIPs x 50
points) once per executor (SingleThreadedExecutor = the baseline, EventsExecutor, and the default polling loop),
then with the default: 1 kHz JointState alone, the heavy displays (a 10 Hz PointCloud2 of 100k points, ~16 MB/s,
named in heavy_topics, beside a 40 Hz LaserScan of 720 rays) and a max-rate JointState run. Prints sent vs
recorded (exact, from the session's summary), the recorder's CPU % of one core while the load runs (utime +
stime from /proc/<pid>/stat), the recorded MB/s (uncompressed chunk bytes) and the file size.
Aims: zero loss at 1 kHz + markers under 15 % of one core; zero loss with the heavy displays. Everything stays on
loopback (isolate_ros_network).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from apollo_blender_ros.isolation import isolate_ros_network

PY = sys.executable
TICKS_PER_S = os.sysconf("SC_CLK_TCK")


@dataclass
class Result:
    label: str
    sent: int
    recorded: int
    cpu_percent: float
    file_mb: float
    seconds: float
    queue_drops: int  # counted by the recorder: arrived, but its queue was full
    dds_lost: int  # counted by DDS (message_lost events) before reaching the recorder
    recorded_mb: float  # the recorded messages' bytes, uncompressed

    @property
    def lost(self) -> int:
        return self.sent - self.recorded


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, in seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_S  # utime, stime (fields 14, 15 of stat)


def wait_for_text(path: Path, text: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in path.read_text():
        if time.monotonic() > deadline:
            raise SystemExit(f"timed out waiting for {text!r} in {path}:\n{path.read_text()[-2000:]}")
        time.sleep(0.02)


def recorded_counts(path: Path) -> tuple[dict[str, int], int]:
    """Messages per topic, and the bytes of every chunk uncompressed (the messages and their record headers)."""
    from mcap.reader import make_reader

    with path.open("rb") as handle:
        summary = make_reader(handle).get_summary()
    if summary is None or summary.statistics is None:
        raise SystemExit(f"{path} has no summary: the recorder did not complete it")
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    return counts, sum(chunk.uncompressed_size for chunk in summary.chunk_indexes)


def run_once(label: str, workdir: Path, base_env: dict[str, str], *, executor: str, traffic: list[str],
             params: tuple[str, ...] = ()) -> Result:
    # a fresh loopback domain per run: Fast DDS leaves shared-memory port files behind, and a participant that
    # reuses a dead one's port on the same domain stops receiving after a few seconds
    env = dict(base_env)
    isolate_ros_network(env, keep_domain=False)
    out = workdir / f"{label.replace(' ', '_')}.mcap"
    rec_log, gen_log = workdir / f"{label}.rec.log", workdir / f"{label}.gen.log"
    with rec_log.open("wb") as rec_out, gen_log.open("wb") as gen_out:
        recorder = subprocess.Popen(
            [PY, "-m", "apollo_blender_ros.recorder", "--ros-args", "-p", f"output:={out}", "-p",
             f"executor:={executor}", "-p", "status_period_s:=0", "-p", "robot_description_topic:=''",
             *[arg for param in params for arg in ("-p", param)]],
            env=env, stdout=rec_out, stderr=subprocess.STDOUT,
        )
        linger = workdir / f"{label}.done"
        gen = subprocess.Popen([PY, "-m", "apollo_blender_ros.testing.synthetic_traffic", "--match-timeout", "30",
                                "--linger-file", str(linger), *traffic], env=env, stdout=gen_out,
                               stderr=subprocess.STDOUT)
        try:
            wait_for_text(gen_log, '"ready"', 40)
            cpu0, t0 = cpu_seconds(recorder.pid), time.monotonic()
            wait_for_text(gen_log, '{"sent"', 600)  # printed the moment publishing ends
            cpu1, t1 = cpu_seconds(recorder.pid), time.monotonic()
            report = json.loads([ln for ln in gen_log.read_text().splitlines() if ln.startswith('{"sent"')][-1])
            time.sleep(0.5)  # let the last messages arrive before the stop (the recorder also drains)
        finally:
            # the publishers stay until the recorder is done: a shared-memory sample dies with its publisher
            recorder.send_signal(signal.SIGINT)
            recorder.wait(timeout=60)
            linger.touch()
            gen.wait(timeout=60)
    counts, recorded_bytes = recorded_counts(out)
    sent = sum(report["sent"].values())
    recorded = sum(counts.get(topic, 0) for topic in report["sent"])
    text = rec_log.read_text()
    queue_drops = int(text.split("lost: ", 1)[1].split()[0]) if "lost: " in text else -1
    dds_lost = int(text.split("lost before the recorder: ", 1)[1].split()[0]) if "before the recorder" in text else 0
    return Result(label, sent, recorded, 100.0 * (cpu1 - cpu0) / (t1 - t0), out.stat().st_size / 1e6,
                  float(report["duration_s"]), queue_drops, dds_lost, recorded_bytes / 1e6)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=30.0, help="seconds of load per run (default 30)")
    parser.add_argument("--max-rate-duration", type=float, default=10.0, help="seconds of the max-rate run")
    parser.add_argument("--quick", action="store_true", help="5 s runs (8 s for the heavy displays)")
    args = parser.parse_args()
    duration = 5.0 if args.quick else args.duration
    heavy_duration = 8.0 if args.quick else args.duration
    max_duration = 3.0 if args.quick else args.max_rate_duration

    base_env = dict(os.environ)
    load = ["--duration", str(duration), "--joint-rate", "1000", "--marker-array-rate", "30"]
    results: list[Result] = []
    with tempfile.TemporaryDirectory(prefix="apollo_bench_recorder_") as tmp:
        workdir = Path(tmp)
        for executor in ("single_threaded", "events", "polling"):
            label = f"1kHz JS + 30Hz MA, {executor}"
            print(f"running {label} for {duration:.0f} s ...", file=sys.stderr, flush=True)
            results.append(run_once(label, workdir, base_env, executor=executor, traffic=load))
        print(f"running 1kHz JS alone for {duration:.0f} s ...", file=sys.stderr, flush=True)
        joints_only = ["--duration", str(duration), "--joint-rate", "1000", "--marker-array-rate", "0"]
        results.append(run_once("1kHz JS, polling", workdir, base_env, executor="polling", traffic=joints_only))
        print(f"running the heavy displays for {heavy_duration:.0f} s ...", file=sys.stderr, flush=True)
        heavy = ["--duration", str(heavy_duration), "--joint-rate", "0", "--marker-array-rate", "0",
                 "--display", "cloud=10", "--cloud-points", "100000", "--display", "scan=40", "--scan-rays", "720"]
        results.append(run_once("10Hz 100k cloud + 40Hz scan, polling", workdir, base_env, executor="polling",
                                traffic=heavy, params=("heavy_topics:=[/camera/depth/points]",)))
        print(f"running max-rate JointState for {max_duration:.0f} s ...", file=sys.stderr, flush=True)
        max_load = ["--duration", str(max_duration), "--joint-rate", "1000000", "--marker-array-rate", "0"]
        results.append(run_once("max-rate JS, polling", workdir, base_env, executor="polling", traffic=max_load))

    print(f"\nrecorder benchmark ({os.cpu_count()} CPUs; CPU % = share of one core while the load runs)")
    header = (f"{'run':<37} {'sent':>9} {'recorded':>9} {'lost':>6} {'q-drop':>6} {'dds-lost':>8} {'rec msg/s':>10} "
              f"{'MB/s':>6} {'CPU %':>7} {'file MB':>8}")
    print(header)
    print("-" * len(header))
    for r in results:
        print(f"{r.label:<37} {r.sent:>9} {r.recorded:>9} {r.lost:>6} {r.queue_drops:>6} {r.dds_lost:>8} "
              f"{r.recorded / r.seconds:>10.0f} {r.recorded_mb / r.seconds:>6.1f} "
              f"{r.cpu_percent:>7.1f} {r.file_mb:>8.1f}")
    baseline = results[0]
    print()
    for r in results[1:3]:
        ratio = r.cpu_percent / baseline.cpu_percent if baseline.cpu_percent else float("nan")
        print(f"CPU {r.label.rsplit(', ', 1)[1]} / single_threaded: {ratio:.2f}x")
    default = results[2]
    aim = default.lost == 0 and default.cpu_percent < 15.0
    print(f"aim with the default executor (polling): zero loss at 1 kHz + markers, < 15 % of one core: "
          f"{'met' if aim else 'NOT met'} (lost {default.lost}, {default.cpu_percent:.1f} %)")
    joints, displays = results[3], results[4]
    print(f"heavy displays: {displays.recorded_mb / displays.seconds:.1f} MB/s at {displays.cpu_percent:.1f} % of one "
          f"core ({displays.cpu_percent / max(displays.recorded_mb / displays.seconds, 1e-9):.2f} %/MB/s), lost "
          f"{displays.lost}: aim zero loss {'met' if displays.lost == 0 else 'NOT met'}; 1 kHz JointState alone: "
          f"{joints.recorded_mb / joints.seconds:.2f} MB/s at {joints.cpu_percent:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
