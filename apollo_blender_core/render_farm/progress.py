"""One progress bar over all frames of a farm job, with each worker's throughput; tqdm gives the ETA."""

from __future__ import annotations

import sys
import time
from collections import Counter


class FrameProgress:
    """Counts frames as they arrive; the bar's postfix shows frames per second per worker (``w1 2.1/s``)."""

    def __init__(self, total: int, *, done: int = 0, enabled: bool = True) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, initial=done, unit="frame", file=sys.stderr, disable=not enabled,
                        dynamic_ncols=True)
        self.per_worker: Counter[str] = Counter()
        self._labels: dict[str, str] = {}
        self._started = time.perf_counter()

    def frame_done(self, worker: str) -> None:
        """One more frame finished (rendered or failed) by ``worker`` (its address)."""
        label = self._labels.setdefault(worker, f"w{len(self._labels) + 1}")
        self.per_worker[label] += 1
        elapsed = max(time.perf_counter() - self._started, 1e-9)
        rates = " ".join(f"{name} {count / elapsed:.2f}/s" for name, count in sorted(self.per_worker.items()))
        self.bar.set_postfix_str(rates, refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()
