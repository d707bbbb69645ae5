"""``eval success`` over a 500-image synthetic validation set: workers=1 (baseline) against workers=2 (one spawned
process per core).

Each run is the whole :func:`eval.success.run.evaluate_run`: per figure the detection judgement, the image-processing
segmentation of the crop, the three segmentation choices (Mask R-CNN mask, image-processing mask, selector)
judged, the pose judged, plus the pool start-up, the dataset load in every worker and the output files. Predictions
are ground truth (``--detector gt-mask28 --pose gt``: GT boxes and joints, GT masks through a 28x28 grid as a Mask
R-CNN head gives them), so no model inference is timed: this is the harness's own cost. The data set is generated
once into ``--data`` (reused when present).

    python bench/bench_eval_success.py [--data /tmp/evsucc500] [--num 500] [--size 256] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import cv2

from eval.success.run import evaluate_run


def ensure_data(folder: Path, num: int, size: int) -> Path:
    annotations = folder / "annotations.json"
    if not annotations.is_file():
        from amateur_drawings.synth import SynthConfig, write_dataset

        config = SynthConfig.model_validate({"photo": {"image_long_side_px": size}})
        write_dataset(folder, num, seed=0, config=config, workers=2, progress=False)
    return annotations


def _spin(_: int) -> float:
    total = 0
    for i in range(2_000_000):
        total += i
    return float(total)


def headroom(tasks: int = 8) -> float:
    """How much faster the same pure-Python work runs in 2 spawned processes than in 1, right now (2.0 on an idle
    2-core machine; near 1 when other people's jobs already fill the cores)."""
    import multiprocessing

    start = time.perf_counter()
    for task in range(tasks):
        _spin(task)
    serial = time.perf_counter() - start
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        pool.map(_spin, range(2))  # started
        start = time.perf_counter()
        pool.map(_spin, range(tasks), chunksize=1)
        parallel = time.perf_counter() - start
    return serial / parallel


def timed(annotations: Path, images: Path, workers: int, repeats: int, detector: str):
    best, run = float("inf"), None
    for _ in range(repeats):
        with tempfile.TemporaryDirectory(prefix="bench_eval_success_") as out:
            start = time.perf_counter()
            run = evaluate_run(out, annotations, images, detector=detector, pose="gt", workers=workers)
            best = min(best, time.perf_counter() - start)
    return best, run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("/tmp/evsucc500"), help="data folder (made if missing)")
    parser.add_argument("--num", type=int, default=500, help="images when the data is generated (default 500)")
    parser.add_argument("--size", type=int, default=256, help="image long side when generated (default 256)")
    parser.add_argument("--detector", default="gt-mask28", help="gt or gt-mask28 (default)")
    parser.add_argument("--repeats", type=int, default=1, help="best of this many runs each (default 1)")
    args = parser.parse_args()

    annotations = ensure_data(args.data, args.num, args.size)
    images = args.data / "images"
    load_before = os.getloadavg()
    headroom_before = headroom()
    serial_s, serial = timed(annotations, images, 1, args.repeats, args.detector)
    parallel_s, parallel = timed(annotations, images, 2, args.repeats, args.detector)
    headroom_after = headroom()
    load_after = os.getloadavg()
    same = json.dumps(serial.records, sort_keys=True) == json.dumps(parallel.records, sort_keys=True)
    summary = serial.summary
    figures = summary["num_figures"]
    print(f"{summary['num_images']} images, {figures} figures ({annotations}); detector {args.detector}, pose gt")
    print("rates: " + ", ".join(f"{k} {100 * v:.1f}%" for k, v in summary["rates"].items()))
    print(f"baseline workers=1: {serial_s:.2f} s  ({figures / serial_s:.1f} figures/s)")
    print(f"ours     workers=2: {parallel_s:.2f} s  ({figures / parallel_s:.1f} figures/s)")
    print(f"speed-up (workers=1 time / workers=2 time): {serial_s / parallel_s:.2f}x; identical records: {same}")
    print(f"control: the same pure-Python work runs {headroom_before:.2f}x (before) / {headroom_after:.2f}x (after) "
          "faster in 2 processes than in 1 on this machine now (2.00 = two idle cores)")
    print(f"threads: workers=1 runs OpenCV with {cv2.getNumThreads()} threads in-process; workers=2 runs 2 "
          f"processes with 1 OpenCV thread each; cpu_count={os.cpu_count()}; "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}")
    print(f"load average before: {', '.join(f'{v:.2f}' for v in load_before)}; "
          f"after: {', '.join(f'{v:.2f}' for v in load_after)} (others share this machine)")


if __name__ == "__main__":
    main()
