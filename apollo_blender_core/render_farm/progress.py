"""One progress bar over all frames of a farm job, with each worker's throughput (a live bar with an ETA on a
terminal, plain lines elsewhere: :class:`apollo_blender_core.progress.Progress`)."""

from __future__ import annotations

import time
from collections import Counter

from apollo_blender_core.progress import Progress


class FrameProgress:
    """Counts frames as they arrive; the bar's postfix shows frames per second per worker (``w1 2.1/s``)."""

    def __init__(self, total: int, *, done: int = 0, enabled: bool = True) -> None:
        self.bar = Progress(total, initial=done, desc="render", unit="frame", enabled=enabled, leave=True)
        self.per_worker: Counter[str] = Counter()
        self._labels: dict[str, str] = {}
        self._started = time.perf_counter()

    def frame_done(self, worker: str) -> None:
        """One more frame finished (rendered or failed) by ``worker`` (its address)."""
        label = self._labels.setdefault(worker, f"w{len(self._labels) + 1}")
        self.per_worker[label] += 1
        elapsed = max(time.perf_counter() - self._started, 1e-9)
        rates = " ".join(f"{name} {count / elapsed:.2f}/s" for name, count in sorted(self.per_worker.items()))
        self.bar.set_postfix(rates)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
