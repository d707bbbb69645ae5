"""Shared pieces of the curation benchmarks: planted embeddings and one-process-per-measurement timing."""

from __future__ import annotations

import multiprocessing
import os
import resource
import time

import numpy as np


def planted_embeddings(num_points: int, dim: int, num_blobs: int = 100, duplicate_fraction: float = 0.05,
                       seed: int = 0) -> np.ndarray:
    """``(N, dim)`` float32 unit vectors: ``num_blobs`` clusters, with ``duplicate_fraction`` of the points
    near-copies (distance ~0.1-0.4) of other points, like re-uploads of one drawing."""
    rng = np.random.default_rng(seed)
    centers = rng.normal(size=(num_blobs, dim)).astype(np.float32)
    labels = rng.integers(num_blobs, size=num_points)
    points = centers[labels] + rng.normal(scale=0.9, size=(num_points, dim)).astype(np.float32)
    copies = rng.choice(num_points, int(num_points * duplicate_fraction), replace=False)
    sources = rng.integers(num_points, size=len(copies))
    points[copies] = points[sources] + rng.normal(scale=rng.uniform(0.5, 2.0, (len(copies), 1)) * 0.06,
                                                  size=(len(copies), dim)).astype(np.float32) * np.sqrt(dim) / 8
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    return np.ascontiguousarray(points, dtype=np.float32)


def _child(queue, function, args):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    result = function(*args)
    elapsed = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    queue.put((elapsed, max(0, peak - before) / 1024, result))


def measure(function, *args) -> tuple[float, float, object]:
    """Run ``function(*args)`` in a fresh (forked) process: seconds, peak extra resident memory in MiB (above what
    the process held when it started: the data already in memory), and the result."""
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    process = context.Process(target=_child, args=(queue, function, args))
    process.start()
    out = queue.get()
    process.join()
    return out


def machine_line(threads: int) -> str:
    load = ", ".join(f"{v:.2f}" for v in os.getloadavg())
    return f"threads {threads} (of {os.cpu_count()} CPUs); load average {load} (others share this machine)"
