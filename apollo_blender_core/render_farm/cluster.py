"""The Dask side of the farm: an embedded cluster on loopback, or a client of a scheduler started elsewhere.

Workers have one task thread each and render through a Blender process each (``render_farm.worker``). The
embedded cluster (``render_farm.local.FarmCluster``) runs its workers in this process and serves only its
dashboard, on 127.0.0.1. ``distributed`` is imported inside the functions, so the package imports (and ``--help``
runs) where Dask is not installed.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
from collections.abc import Iterator
from typing import Any

from apollo_blender_core.errors import RenderError
from apollo_blender_core.render_farm.plan import LOOPBACK

DaskClient = Any  # a distributed.Client; typed loosely because most of its methods carry no annotations

CONNECT_TIMEOUT_S = 10.0
DEFAULT_SCHEDULER_PORT = 8786
DASK_LOGGERS = ("distributed", "tornado", "bokeh")
_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://[^\s/:]+(:\d+)?$")


def require_distributed() -> None:
    """Raise :class:`RenderError` with the install line when ``dask.distributed`` is missing."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise RenderError("distributed rendering needs Dask: pip install 'apollo_blender[render]' "
                          "(dask[distributed] and imageio-ffmpeg)") from None


def check_scheduler_address(address: str) -> str:
    """``host[:port]`` or ``tcp://host[:port]`` -> ``tcp://host:port`` (port 8786 when omitted); raises
    :class:`RenderError` on anything else."""
    full = address if "://" in address else f"tcp://{address}"
    match = _ADDRESS.match(full)
    if match is None:
        raise RenderError(f"the scheduler address must look like tcp://HOST:8786, got {address!r}")
    return full if match.group(2) else f"{full}:{DEFAULT_SCHEDULER_PORT}"


@contextlib.contextmanager
def farm_client(workers: int | None = None, scheduler: str | None = None, *,
                blender_threads: int | None = None, lazy: bool = True) -> Iterator[DaskClient]:
    """A client of an embedded loopback cluster of up to ``workers`` workers, or of the cluster at ``scheduler``.

    The embedded cluster (a :class:`FarmCluster`) runs its Dask workers as threads of this process; each worker
    renders through a Blender process of its own (``render_farm.worker``). It starts one worker, and a job adds
    the others only when they pay for their start-up (``lazy``; ``lazy=False`` starts them all now).

    Args:
        workers: the most workers of the embedded cluster (default: one per core).
        scheduler: address of a running ``dask scheduler`` (``tcp://host:8786``); excludes ``workers``.
        blender_threads: threads each embedded worker's Blender (and Mesa's software GL) may use.

    Raises:
        RenderError: Dask is missing, both or bad arguments, or the scheduler cannot be reached.
    """
    if workers is not None and scheduler is not None:
        raise RenderError("give either a number of workers or a scheduler address, not both")
    if workers is not None and workers < 1:
        raise RenderError(f"the number of workers must be >= 1, got {workers}")
    address = None if scheduler is None else check_scheduler_address(scheduler)
    if address is not None:
        require_distributed()
        from distributed import Client

        try:
            client = Client(address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise RenderError(f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S:g} s "
                              f"({exc}); start one with `dask scheduler` or check the address") from None
        with client:
            yield client
        return
    from apollo_blender_core.render_farm.blender_process import discard_spare, start_spare

    spare = start_spare(blender_threads)  # Blender loads while Dask is imported and the cluster starts
    try:
        require_distributed()
        from distributed import Client

        from apollo_blender_core.render_farm.local import FarmCluster
        from apollo_blender_core.render_farm.worker import BlenderWorker

        maximum = workers or os.cpu_count() or 1
        with FarmCluster(maximum, start=1 if lazy else maximum) as cluster, \
                Client(cluster) as client:
            client.register_plugin(BlenderWorker(blender_threads))
            yield client
    finally:
        discard_spare(spare)


@contextlib.contextmanager
def quiet_dask_logs() -> Iterator[None]:
    """Keep Dask's own log lines (scheduler, workers, client) off stderr while the block runs: the farm reports
    what matters to the user itself (failed frames, a worker lost)."""
    def drop(record: logging.LogRecord) -> bool:
        return False

    with contextlib.suppress(ImportError):
        import distributed  # noqa: F401  # sets its log handlers up

    handlers = [handler for name in DASK_LOGGERS for handler in logging.getLogger(name).handlers]
    for handler in handlers:
        handler.addFilter(drop)
    try:
        yield
    finally:
        for handler in handlers:
            handler.removeFilter(drop)


def dashboard_link(client: DaskClient) -> str | None:
    """The scheduler's dashboard address, or None when it serves none (no bokeh installed)."""
    info: dict[str, Any] = client.scheduler_info()
    port = info.get("services", {}).get("dashboard")
    if port is None:
        return None
    if str(client.scheduler.address).startswith("inproc://"):  # the embedded cluster: served on loopback only
        return f"http://{LOOPBACK}:{port}/status"
    return str(client.dashboard_link)


def worker_count(client: DaskClient) -> int:
    """How many workers the scheduler has right now."""
    return len(client.nthreads())
