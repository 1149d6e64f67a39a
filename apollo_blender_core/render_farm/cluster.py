"""The Dask side of the farm: an embedded cluster on loopback, or a client of a scheduler started elsewhere.

Workers are processes with one task thread each, because Blender keeps one open scene per process. The embedded
cluster (``distributed.LocalCluster``) listens on 127.0.0.1 only, its dashboard too. ``distributed`` is imported
inside the functions, so the package imports (and ``--help`` runs) where Dask is not installed.
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterator
from typing import Any

from apollo_blender_core.errors import RenderError

DaskClient = Any  # a distributed.Client; typed loosely because most of its methods carry no annotations

LOOPBACK = "127.0.0.1"
CONNECT_TIMEOUT_S = 10.0
DEFAULT_SCHEDULER_PORT = 8786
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
                blender_threads: int | None = None) -> Iterator[DaskClient]:
    """A client of an embedded loopback cluster of ``workers`` processes, or of the cluster at ``scheduler``.

    Args:
        workers: worker processes of an embedded ``LocalCluster`` (default: one per core).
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
    require_distributed()
    from distributed import Client, LocalCluster

    if address is not None:
        try:
            client = Client(address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise RenderError(f"cannot reach the Dask scheduler at {address} within {CONNECT_TIMEOUT_S:g} s "
                              f"({exc}); start one with `dask scheduler` or check the address") from None
        with client:
            yield client
        return
    count = workers or os.cpu_count() or 1
    env = {} if blender_threads is None else {"LP_NUM_THREADS": str(blender_threads)}
    with LocalCluster(n_workers=count, threads_per_worker=1, processes=True, host=LOOPBACK,
                      dashboard_address=f"{LOOPBACK}:0", env=env) as cluster, Client(cluster) as client:
        yield client



def dashboard_link(client: DaskClient) -> str | None:
    """The scheduler's dashboard address, or None when it serves none (no bokeh installed)."""
    info: dict[str, Any] = client.scheduler_info()
    return client.dashboard_link if "dashboard" in info.get("services", {}) else None


def worker_count(client: DaskClient) -> int:
    """How many workers the scheduler has right now."""
    return len(client.nthreads())
