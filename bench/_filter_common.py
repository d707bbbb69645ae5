"""Shared pieces of the curation benchmarks: planted embeddings, one-process-per-measurement timing and the
synthetic upload stream a benchmark runs the curation on (its arguments, writing it, the run's config)."""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import time
from pathlib import Path

import numpy as np

STREAM_CPU_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "filter" / "stream_cpu.yaml"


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


def add_stream_arguments(parser: argparse.ArgumentParser, *, num: int, seed: int, long_side_px: int, work: str,
                         stream: str | None = None) -> None:
    """The arguments of a benchmark on one synthetic upload stream: the stream's folder (required without a
    default) and how to write it when it has none, the curation config, its overrides and the work folder."""
    parser.add_argument("--stream", default=stream, required=stream is None)
    parser.add_argument("--num", type=int, default=num)
    parser.add_argument("--seed", type=int, default=seed)
    parser.add_argument("--long-side-px", type=int, default=long_side_px)
    parser.add_argument("--profile", default="default")
    parser.add_argument("--characters", default=None)
    parser.add_argument("--config", default=str(STREAM_CPU_CONFIG))
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
    parser.add_argument("--work", default=work)


def ensure_stream(args: argparse.Namespace) -> Path:
    """The stream's folder, written first (``--num`` uploads of ``--seed``) when it has no ``truth.json``."""
    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.uploads import stream_mix, write_upload_stream

    stream = Path(args.stream)
    if not (stream / "truth.json").exists():
        synth = SynthConfig.model_validate({"photo": {"image_long_side_px": args.long_side_px}})
        write_upload_stream(stream, args.num, args.seed, synth, progress=False,
                            mix=stream_mix(args.profile, characters_dir=args.characters))
    return stream


def stream_run_config(args: argparse.Namespace, stream: Path, work: Path, extra: list[str] = ()):
    """The curation config (``--config`` with ``--set``) run on ``stream`` in ``work``."""
    return stream_config(args.config, stream, work, [*extra, *args.set])


def stream_config(config: Path, stream: Path, work: Path, overrides: list[str]):
    """The curation config file ``config`` run on the upload stream ``stream`` (its images, annotations and truth) in
    ``work``, with ``overrides`` last."""
    from amateur_drawings.config import load_config
    from filtering.config import FilterRunConfig

    overrides = [f"input.images_dir={stream}", f"input.coco_file={stream / 'annotations.json'}",
                 f"input.truth_file={stream / 'truth.json'}", f"work_dir={work}", *overrides]
    return load_config(config, FilterRunConfig, overrides=overrides).model
