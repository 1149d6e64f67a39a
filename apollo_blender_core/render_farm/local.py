"""The embedded cluster: Dask workers as threads of this process, one more only when a job shows that it pays.

Each worker renders through a Blender process of its own (``render_farm.worker``), so the Dask workers need no
process of their own: they start in milliseconds, share this process's scheduler over ``inproc://`` and cannot
be lost the way a worker process can. What costs is a worker's Blender: starting it (importing bpy, opening the
scene, setting the engine up) takes seconds. The cluster therefore starts one worker, times how long that worker
took to be ready, and a job asks :meth:`FarmCluster.grow` for more only while the work left would keep the
running workers busy well beyond that start-up, and only as many as the machine has idle cores (its load
average says; other jobs count) (``plan.workers_worth_adding``).
"""

from __future__ import annotations

import os
from typing import Any

try:
    from distributed import LocalCluster
except ImportError:  # every module imports without Dask; the farm itself needs it (farm_client says so)
    LocalCluster = object  # type: ignore[misc,assignment]

from apollo_blender_core.render_farm.plan import LOOPBACK, workers_worth_adding


class FarmCluster(LocalCluster):  # type: ignore[misc]  # distributed carries no annotations
    """A ``LocalCluster`` of single-thread in-process workers that grows up to ``maximum`` on demand.

    Args:
        maximum: the most workers a job may use.
        start: workers started at once (1: the others when a job needs them).
    """

    def __init__(self, maximum: int, *, start: int = 1, **kwargs: Any) -> None:
        self.maximum = maximum
        self.start_s: float | None = None  # how long a new worker takes to be ready, measured on the first
        super().__init__(n_workers=min(start, maximum), threads_per_worker=1, processes=False,
                         dashboard_address=f"{LOOPBACK}:0", memory_limit=0, **kwargs)

    def worker_ready(self, start_s: float | None) -> None:
        """A worker's Blender took ``start_s`` from its start to describing a scene: what a new worker costs."""
        if start_s is not None and self.start_s is None:
            self.start_s = start_s

    @property
    def planned(self) -> int:
        """The workers started or starting."""
        return len(self.worker_spec)

    def grow(self, frames_left: int, frame_s: float, chunks_waiting: int, idle: float | None = None) -> int:
        """Start the workers that would finish the job sooner on the cores standing idle (``idle``, default: from
        the load average; see ``plan.workers_worth_adding``); how many."""
        if self.start_s is None:
            return 0
        more = workers_worth_adding(frames_left, frame_s, self.start_s, self.planned, self.maximum, chunks_waiting,
                                    idle_cores() if idle is None else idle)
        if more:
            self.scale(self.planned + more)
        return more


def idle_cores() -> float | None:
    """This machine's cores less its load average over the last minute (the running workers' included); None
    where the system does not tell."""
    if not hasattr(os, "getloadavg"):
        return None
    return (os.cpu_count() or 1) - os.getloadavg()[0]
