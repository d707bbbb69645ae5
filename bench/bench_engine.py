"""The cost of running curation's per-shard tasks on an engine, beside this process's plain loop (the baseline).

For each engine that imports here (Dask distributed, the one curation uses, :mod:`filtering.engine`; Ray when
installed, the alternative it was chosen against), in a fresh subprocess:

- start-up: a local cluster of ``--workers`` worker processes started and the first (empty) task answered;
- overhead per task: ``--tasks`` empty tasks submitted at once, wall time / tasks;
- a shard's result: ``--shards`` tasks each returning a ``(2048, 300, 32)`` uint8 array (a signals chunk's ORB
  descriptors, 19.7 MB) to the caller, wall time per shard;
- shutdown.

The baseline is the same calls in this process (what ``engine.address: null`` does). Prints the ratio, the threads
and the machine load.

    python bench/bench_engine.py [--workers 2] [--tasks 200] [--shards 4]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SHARD_SHAPE = (2048, 300, 32)


def empty_task(value: int) -> int:
    return value


def shard_task(seed: int):
    import numpy as np

    return np.full(SHARD_SHAPE, seed % 251, np.uint8)


def _dask(workers: int, tasks: int, shards: int) -> dict:
    from distributed import Client, LocalCluster

    start = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    client.submit(empty_task, -1, pure=False).result()
    started = time.perf_counter()
    client.gather(client.map(empty_task, range(tasks), pure=False))
    tasked = time.perf_counter()
    for future in client.map(shard_task, range(shards), pure=False):
        assert future.result().shape == SHARD_SHAPE
    sharded = time.perf_counter()
    client.close()
    cluster.close()
    import distributed

    return {"engine": f"dask distributed {distributed.__version__}", "start_s": started - start,
            "task_ms": (tasked - started) / tasks * 1e3, "shard_s": (sharded - tasked) / shards,
            "shutdown_s": time.perf_counter() - sharded}


def _ray(workers: int, tasks: int, shards: int) -> dict:
    import ray

    start = time.perf_counter()
    ray.init(num_cpus=workers, include_dashboard=False, logging_level="ERROR", log_to_driver=False)
    remote_empty = ray.remote(num_cpus=1)(empty_task)
    remote_shard = ray.remote(num_cpus=1)(shard_task)
    ray.get(remote_empty.remote(-1))
    started = time.perf_counter()
    ray.get([remote_empty.remote(i) for i in range(tasks)])
    tasked = time.perf_counter()
    for ref in [remote_shard.remote(i) for i in range(shards)]:
        assert ray.get(ref).shape == SHARD_SHAPE
    sharded = time.perf_counter()
    ray.shutdown()
    return {"engine": f"ray {ray.__version__}", "start_s": started - start, "task_ms": (tasked - started) / tasks * 1e3,
            "shard_s": (sharded - tasked) / shards, "shutdown_s": time.perf_counter() - sharded}


def _baseline(tasks: int, shards: int) -> dict:
    start = time.perf_counter()
    for i in range(tasks):
        empty_task(i)
    tasked = time.perf_counter()
    for i in range(shards):
        assert shard_task(i).shape == SHARD_SHAPE
    return {"engine": "this process (engine.address: null)", "start_s": 0.0,
            "task_ms": (tasked - start) / tasks * 1e3, "shard_s": (time.perf_counter() - tasked) / shards,
            "shutdown_s": 0.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--shards", type=int, default=4)
    parser.add_argument("--one", choices=("dask", "ray"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps((_dask if args.one == "dask" else _ray)(args.workers, args.tasks, args.shards)))
        return
    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores, {args.workers} worker processes, "
          f"1 thread each")
    rows = [_baseline(args.tasks, args.shards)]
    for engine in ("dask", "ray"):
        command = [sys.executable, __file__, "--one", engine, "--workers", str(args.workers), "--tasks",
                   str(args.tasks), "--shards", str(args.shards)]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            last = (result.stderr.strip().splitlines() or ["failed"])[-1]
            print(f"{engine}: not measured ({last})")
            continue
        rows.append(json.loads(result.stdout.strip().splitlines()[-1]))
    base = rows[0]
    print(f"{'engine':<38}{'start-up s':>11}{'ms / task':>11}{'s / shard':>11}{'shutdown s':>12}")
    for row in rows:
        print(f"{row['engine']:<38}{row['start_s']:>11.2f}{row['task_ms']:>11.3f}{row['shard_s']:>11.3f}"
              f"{row['shutdown_s']:>12.2f}")
    for row in rows[1:]:
        print(f"{row['engine']}: +{row['task_ms'] - base['task_ms']:.1f} ms a task over the loop, "
              f"+{row['shard_s'] - base['shard_s']:.3f} s a returned shard ({row['shard_s'] / base['shard_s']:.1f}x)")
    print(f"load average after: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
