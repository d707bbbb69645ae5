"""Where curation's per-image work runs (decode, hashes, ORB key points, statistics, embedding extraction): one
task per shard, on an existing engine (Dask distributed).

``engine.address`` (:class:`filtering.config.EngineConfig`):

- ``None`` (the default): this process, one shard after the other. Nothing to start: the same command on a laptop.
- ``local:N``: a Dask ``LocalCluster`` of ``N`` worker processes, started for the stage and closed after it.
- anything else: the address of a running Dask scheduler (``tcp://HOST:8786``: ``dask scheduler`` on one machine,
  ``dask worker tcp://HOST:8786`` on each of the others), whose workers read the images at the same paths.

A task returns its shard's arrays to this process, which writes the shard (its record last, atomically): a shard is
done exactly when its record exists, so a killed run resumes at the first shard without one, and a task whose
worker dies is run again by the scheduler on another worker (Dask reschedules the tasks of a lost worker, up to
``distributed.scheduler.allowed-failures`` times). Results do not depend on where a shard ran: the tasks are
deterministic (seeded RANSAC, a fixed number of torch threads).
"""

from __future__ import annotations

import contextlib
import logging
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from amateur_drawings.errors import ConfigError

logger = logging.getLogger(__name__)

LOCAL_PREFIX = "local:"


def run_shards(address: str | None, function: Callable[..., Any], tasks: Sequence[tuple[int, tuple]],
               on_done: Callable[[int, Any], None], name: str = "shard", threads_per_worker: int = 1) -> None:
    """``on_done(shard, function(*args))`` for every ``(shard, args)`` of ``tasks``, here (``address`` None) or on
    the Dask cluster at ``address``; ``on_done`` always runs in this process, as each result arrives."""
    if not tasks:
        return
    if address is None:
        for shard, args in tasks:
            on_done(shard, function(*args))
        return
    from distributed import as_completed

    run = uuid.uuid4().hex[:12]  # two runs on one cluster never share a task key
    with dask_client(address, threads_per_worker) as client:
        futures = {client.submit(function, *args, key=f"{name}-{shard}-{run}", pure=False): shard
                   for shard, args in tasks}
        for future in as_completed(list(futures)):
            on_done(futures[future], future.result())
            future.release()


@contextlib.contextmanager
def dask_client(address: str, threads_per_worker: int = 1) -> Iterator[Any]:
    """A Dask client of the cluster at ``address`` (``local:N`` starts a local one of ``N`` worker processes)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as error:  # pragma: no cover - dask is a dependency
        raise ConfigError(f"engine.address {address!r}: Dask distributed is not installed ({error})") from None
    if address.startswith(LOCAL_PREFIX):
        count = address[len(LOCAL_PREFIX):]
        if not count.isdigit() or not 1 <= int(count) <= 256:
            raise ConfigError(f"engine.address {address!r}: expected local:N with N a number of workers, 1 to 256")
        with LocalCluster(n_workers=int(count), threads_per_worker=threads_per_worker, processes=True,
                          dashboard_address=None) as cluster, Client(cluster) as client:
            yield client
        return
    try:
        client = Client(address, timeout="30s")
    except (OSError, TimeoutError, ValueError) as error:
        raise ConfigError(f"engine.address {address!r}: no Dask scheduler answered ({error})") from None
    with client:
        yield client

