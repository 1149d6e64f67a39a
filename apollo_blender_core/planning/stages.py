"""Wall time per named stage of a longer job (pure), with a callback as each stage starts (progress reporting)."""

from __future__ import annotations

import time
from collections.abc import Callable


class StageClock:
    """``begin(name)`` ends the running stage (its wall time goes to ``timings_s``) and starts ``name``, calling
    ``on_stage(name)`` first; ``end()`` ends the running stage."""

    def __init__(self, on_stage: Callable[[str], object] | None = None) -> None:
        self.on_stage = on_stage
        self.timings_s: dict[str, float] = {}
        self._name = ""
        self._started = time.perf_counter()

    def begin(self, name: str) -> None:
        self.end()
        if self.on_stage is not None:
            self.on_stage(name)
        self._name, self._started = name, time.perf_counter()

    def end(self) -> None:
        if self._name:
            self.timings_s[self._name] = time.perf_counter() - self._started
        self._name = ""
