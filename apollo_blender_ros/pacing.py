"""Pacing a loop at a fixed rate (the recorder's polling loop, the headless live loop)."""

from __future__ import annotations

import time


class Pacer:
    """:meth:`wait` sleeps out the rest of the current period; a loop that fell behind starts its next period now
    (it does not run a burst of steps to catch up)."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._next = time.monotonic()

    def wait(self) -> None:
        self._next += self.period_s
        delay = self._next - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        else:
            self._next = time.monotonic()
