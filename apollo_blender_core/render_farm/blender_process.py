"""A Blender render process as a farm worker sees it: started on demand, one request at a time, restarted when it dies.

The process runs ``python -m`` :data:`BLENDER_MODULE` (``apollo_blender_core.blender.frame_render``) and talks
through its stdin and stdout; what Blender prints is kept in a temporary file, whose last lines explain a death.
Starting one costs seconds (importing bpy), so the embedded cluster starts its first before it imports Dask
(:func:`start_spare`) and the first worker takes it over (:func:`take_spare`). Neither Dask nor Blender is
imported here.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import threading
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import apollo_blender_core
from apollo_blender_core.errors import RenderError

BLENDER_MODULE = "apollo_blender_core.blender.frame_render"
CLOSE_WAIT_S = 10.0
LOG_TAIL_LINES = 3

_spares: list[BlenderProcess] = []
_spares_lock = threading.Lock()


class BlenderExitedError(RenderError):
    """The render process ended while it had a request (its exit status and last lines are in the message)."""


class BlenderProcess:
    """One render process: started on demand, one request at a time, started again after it dies."""

    def __init__(self, threads: int | None = None) -> None:
        self.threads = threads
        self._process: subprocess.Popen[bytes] | None = None
        self._requests: Connection | None = None
        self._answers: Connection | None = None
        self._log: Any = None
        self._lock = threading.Lock()

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def start(self) -> None:
        """Start the process unless it runs (returns at once: Blender loads while the worker does other work)."""
        if self._process is not None and self._process.poll() is None:
            return
        self._discard()
        env = dict(os.environ)
        package_root = str(Path(apollo_blender_core.__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_root, env.get("PYTHONPATH")]))
        env["APOLLO_BLENDER_SKIP_PROBE"] = "1"  # this process is the probe: no OpenGL aborts it, not the worker
        if self.threads is not None:
            env["LP_NUM_THREADS"] = str(self.threads)  # Mesa's software GL (Workbench, EEVEE)
        self._log = tempfile.TemporaryFile(prefix="apollo_blender_render_")
        self._process = subprocess.Popen([sys.executable, "-m", BLENDER_MODULE], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=self._log, env=env,
                                         start_new_session=True)  # Ctrl-C reaches the client; it ends this
        assert self._process.stdin is not None and self._process.stdout is not None
        self._requests = Connection(os.dup(self._process.stdin.fileno()), readable=False)
        self._answers = Connection(os.dup(self._process.stdout.fileno()), writable=False)
        self._process.stdin.close()
        self._process.stdout.close()

    def call(self, name: str, *args: Any) -> Any:
        """Send one request and wait for its answer.

        Raises:
            RenderError: Blender answered with an error (the process goes on).
            BlenderExitedError: the process died before answering (the next call starts a new one).
        """
        with self._lock:
            self.start()
            assert self._requests is not None and self._answers is not None
            try:
                self._requests.send((name, *args))
                status, value = self._answers.recv()
            except (EOFError, OSError):
                raise BlenderExitedError(self._death()) from None
        if status == "error":
            raise RenderError(value)
        return value

    def close(self) -> None:
        """End the process: end of input, then a kill if it has not exited within :data:`CLOSE_WAIT_S`."""
        with self._lock:
            self._discard()

    def _discard(self) -> None:
        for connection in (self._requests, self._answers):
            if connection is not None:
                connection.close()
        self._requests = self._answers = None
        if self._process is not None:
            try:
                self._process.wait(timeout=CLOSE_WAIT_S)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
            self._process = None
        if self._log is not None:
            self._log.close()
            self._log = None

    def _death(self) -> str:
        """What ended the process: its exit status or signal and the last lines it printed."""
        assert self._process is not None
        try:
            code = self._process.wait(timeout=CLOSE_WAIT_S)
        except subprocess.TimeoutExpired:
            self._process.kill()
            code = self._process.wait()
        if code < 0:
            try:
                how = f"killed by signal {-code} ({signal.Signals(-code).name})"
            except ValueError:
                how = f"killed by signal {-code}"
        else:
            how = f"exit status {code}"
        self._log.seek(0)
        lines = [line.strip() for line in self._log.read().decode(errors="replace").splitlines() if line.strip()]
        tail = " | ".join(lines[-LOG_TAIL_LINES:])
        return f"Blender's render process (pid {self._process.pid}) ended, {how}" + (f": {tail}" if tail else "")


def start_spare(threads: int | None) -> BlenderProcess:
    """Start a render process now for the next worker of this process to take (:func:`take_spare`)."""
    process = BlenderProcess(threads)
    process.start()
    with _spares_lock:
        _spares.append(process)
    return process


def take_spare(threads: int | None) -> BlenderProcess | None:
    """A spare render process started with ``threads``, now the caller's; None when there is none."""
    with _spares_lock:
        for process in _spares:
            if process.threads == threads:
                _spares.remove(process)
                return process
    return None


def discard_spare(process: BlenderProcess) -> None:
    """End ``process`` if it is still a spare (no worker took it)."""
    with _spares_lock:
        if process not in _spares:
            return
        _spares.remove(process)
    process.close()
