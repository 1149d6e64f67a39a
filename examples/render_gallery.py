"""Render every example into docs/gallery/<example>.png (Workbench, 640x400): ``make gallery``.

Each example runs in its own Python process (a fresh Blender scene), so one failing example is reported and the
others still render. ``--only 03 07`` renders a subset; ``--resolution`` and ``--engine`` override the defaults.
``docs/gallery/cycles/`` holds path-traced versions of two figures (transparent PNGs, about 100 s each here):
``python examples/render_gallery.py --engine cycles --only 03 07 -o docs/gallery/cycles``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from apollo_blender_core.cli.options import OUTPUT, add_alias

EXAMPLES = Path(__file__).resolve().parent
GALLERY = EXAMPLES.parent / "docs" / "gallery"
#: figures of world displays, path-traced (16 samples) when Workbench is asked for: Workbench shows one colour
#: source per scene, so a textured map or a cloud's colours beside a robot's colours come out grey there
PATH_TRACED = ("11_navigation_displays", "12_manipulation_displays", "13_robot_camera_view")


def example_scripts() -> list[Path]:
    """The example scripts, in figure order (files named ``NN_*.py``)."""
    return sorted(p for p in EXAMPLES.glob("[0-9][0-9]_*.py"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="example numbers or names to render")
    parser.add_argument("--resolution", default="640x400", help="WIDTHxHEIGHT (default 640x400)")
    parser.add_argument("--engine", default="workbench", help="workbench (default), eevee or cycles")
    add_alias(parser, "--out", OUTPUT.add(parser, what="the pictures into this folder", note=f"default: {GALLERY}",
                                          metavar="DIR", default=GALLERY, type=Path))
    parser.add_argument("--timeout", type=float, default=600.0, help="seconds allowed per example")
    args = parser.parse_args(argv)
    scripts = example_scripts()
    if args.only:
        scripts = [s for s in scripts if any(s.stem.startswith(key) or s.stem == key for key in args.only)]
        if not scripts:
            print(f"error: no example matches {args.only}", file=sys.stderr)
            return 2
    args.output.mkdir(parents=True, exist_ok=True)
    failures = 0
    print(f"{'example':<32} {'seconds':>8}  result")
    for script in scripts:
        out = args.output / f"{script.stem}.png"
        start = time.perf_counter()
        try:
            result = subprocess.run(
                [sys.executable, str(script), "--render", str(out), "--resolution", args.resolution,
                 *(["--engine", "cycles", "--samples", "16"] if script.stem in PATH_TRACED and
                   args.engine == "workbench" else ["--engine", args.engine])],
                capture_output=True, text=True, timeout=args.timeout, check=False,
            )
            ok = result.returncode == 0 and out.exists()
            detail = str(out.relative_to(Path.cwd())) if ok and out.is_relative_to(Path.cwd()) else str(out)
            if not ok:
                detail = "FAILED: " + " | ".join((result.stderr or result.stdout).strip().splitlines()[-3:])
        except subprocess.TimeoutExpired:
            ok, detail = False, f"FAILED: timed out after {args.timeout:.0f} s"
        failures += not ok
        print(f"{script.stem:<32} {time.perf_counter() - start:8.1f}  {detail}", flush=True)
    print(f"{len(scripts) - failures}/{len(scripts)} rendered into {args.output}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
