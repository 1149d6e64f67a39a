"""A writer process killed mid-session (SIGKILL: no cleanup, no footer), for the tests of what survives it."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def write_then_kill(script: str, path: Path, *, ready: str, wait_s: float) -> Path:
    """Run ``script`` (``python -c``, with ``path`` as ``sys.argv[1]``) until it prints ``ready``, let it go on for
    ``wait_s`` seconds, then SIGKILL it; returns ``path``."""
    proc = subprocess.Popen([sys.executable, "-c", script, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == ready
        time.sleep(wait_s)
    finally:
        proc.kill()
        proc.wait()
    return path
