"""``eval segmentation`` throughput for the image-processing baseline: workers=1 (the baseline) against
workers=2 (ours: one spawned process per core), on one synthetic set generated first.

Each run scores every figure (GT-box crop -> ``segment`` -> IoU, boundary F, criteria), including pool start-up
and the dataset load in every worker, but not the report writing. Prints figures/s of both, the ratio, whether the
two runs agree, thread counts and machine load.

    python bench/bench_eval_segmentation.py [--num 48] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import cv2

from amateur_drawings.synth import write_dataset
from eval.segmentation_scoring import score_segmentation


def timed(annotations: Path, images: Path, workers: int, repeats: int) -> tuple[float, object]:
    best, scores = float("inf"), None
    for _ in range(repeats):
        start = time.perf_counter()
        scores = score_segmentation(annotations, images, workers=workers)
        best = min(best, time.perf_counter() - start)
    return best, scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=48, help="synthetic images (default 48)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--repeats", type=int, default=1, help="best of this many runs each (default 1)")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory(prefix="bench_eval_segmentation_") as tmp:
        annotations = write_dataset(tmp, args.num, seed=args.seed, workers=2, progress=False)
        images = Path(tmp) / "images"
        load_before = os.getloadavg()
        serial_s, serial = timed(annotations, images, 1, args.repeats)
        parallel_s, parallel = timed(annotations, images, 2, args.repeats)
        load_after = os.getloadavg()

    figures = serial.summary["figures"]
    overall = serial.summary["overall"]["method"]
    same = json.dumps(serial.figures, sort_keys=True) == json.dumps(parallel.figures, sort_keys=True)
    print(f"{args.num} synthetic images (seed {args.seed}), {figures} figures; image-processing baseline "
          f"success {100 * overall['success_rate']:.1f}%, mean IoU {overall['mean_iou']:.3f}")
    print(f"baseline workers=1: {serial_s:.2f} s  ({figures / serial_s:.1f} figures/s)")
    print(f"ours     workers=2: {parallel_s:.2f} s  ({figures / parallel_s:.1f} figures/s)")
    print(f"ratio (workers=1 time / workers=2 time): {serial_s / parallel_s:.2f}x; identical results: {same}")
    print(f"threads: workers=1 runs OpenCV with {cv2.getNumThreads()} threads in-process; workers=2 runs 2 "
          f"processes with 1 OpenCV thread each; cpu_count={os.cpu_count()}")
    print(f"load average before: {', '.join(f'{v:.2f}' for v in load_before)}; "
          f"after: {', '.join(f'{v:.2f}' for v in load_after)} (others share this machine)")


if __name__ == "__main__":
    main()
