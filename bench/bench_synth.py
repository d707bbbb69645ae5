"""Synthetic-dataset throughput: ``write_dataset`` (images/s at 512 px, JPEG + sidecar + COCO files written)
against a naive generator that draws plain cv2 stick figures on a white canvas and saves them as JPEG.

The naive generator is the floor of what "writing N labelled images" costs; the ratio says what the
photo-realism (strokes, media, paper, scene, camera, exact masks, label noise) costs on top of it.

    python bench/bench_synth.py [--num 48] [--size 512] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from amateur_drawings.synth import SynthConfig, generate_sample, write_dataset


def naive_dataset(out: Path, num: int, size: int, seed: int = 0) -> None:
    """Plain stick figures (cv2.line / cv2.circle) on white, one JPEG each, plus a keypoint list."""
    rng = np.random.default_rng(seed)
    (out / "images").mkdir(parents=True, exist_ok=True)
    records = []
    for index in range(num):
        height, width = size, int(size * 0.75)
        image = np.full((height, width, 3), 255, np.uint8)
        cx, top, tall = width / 2 + rng.normal(0, 20), size * 0.1, size * rng.uniform(0.5, 0.8)
        head = np.array([cx, top + tall * 0.1])
        neck, pelvis = head + [0, tall * 0.1], head + [0, tall * 0.5]
        joints = {"head": head, "neck": neck, "pelvis": pelvis}
        for side in (-1, 1):
            joints[f"hand{side}"] = neck + [side * tall * rng.uniform(0.2, 0.35), tall * rng.uniform(-0.1, 0.3)]
            joints[f"foot{side}"] = pelvis + [side * tall * rng.uniform(0.05, 0.2), tall * 0.4]
        color = tuple(int(c) for c in rng.integers(0, 200, 3))
        cv2.circle(image, tuple(int(v) for v in head), int(tall * 0.1), color, 3)
        cv2.line(image, tuple(int(v) for v in neck), tuple(int(v) for v in pelvis), color, 3)
        for side in (-1, 1):
            cv2.line(image, tuple(int(v) for v in neck), tuple(int(v) for v in joints[f"hand{side}"]), color, 3)
            cv2.line(image, tuple(int(v) for v in pelvis), tuple(int(v) for v in joints[f"foot{side}"]), color, 3)
        cv2.imwrite(str(out / "images" / f"{index:06d}.jpg"), image)
        records.append({"id": index + 1, "keypoints": {k: v.round(2).tolist() for k, v in joints.items()}})
    (out / "annotations.json").write_text(json.dumps(records))


def timed(function, *args, **kwargs) -> float:
    start = time.perf_counter()
    function(*args, **kwargs)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=48, help="images per run")
    parser.add_argument("--size", type=int, default=512, help="long side of the images, px")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    config = SynthConfig(photo={"image_long_side_px": args.size})
    load_before = os.getloadavg()
    root = Path(tempfile.mkdtemp(prefix="bench_synth_"))
    try:
        baseline_s = timed(naive_dataset, root / "naive", args.num, args.size)
        baseline = args.num / baseline_s
        print(f"images: {args.num} at {args.size} px   cpu_count: {os.cpu_count()}   cv2 threads: {cv2.getNumThreads()}")
        print(f"load average before: {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}")
        print(f"baseline (naive cv2 stick figures, 1 process): {baseline:8.1f} images/s  ({baseline_s / args.num * 1000:.1f} ms/image)")
        # Warm the imports and caches once so the first timed run is not charged for them.
        write_dataset(root / "warm", 2, seed=1, workers=1, config=config, progress=False)
        wall, cpu = time.perf_counter(), time.process_time()
        for index in range(args.num):
            generate_sample(index, 0, config)
        wall, cpu = (time.perf_counter() - wall) / args.num, (time.process_time() - cpu) / args.num
        print(f"ours (generate_sample only, in-process):      {1 / wall:8.1f} images/s  ({wall * 1000:.1f} ms/image wall, "
              f"{cpu * 1000:.1f} ms/image CPU)   ratio ours/baseline: {1 / wall / baseline:.3f}")
        for workers in args.workers:
            seconds = timed(write_dataset, root / f"ours_{workers}", args.num, seed=0, workers=workers, config=config,
                            noisy=True, progress=False)
            ours = args.num / seconds
            print(f"ours (write_dataset, workers={workers}):            {ours:8.1f} images/s  "
                  f"({seconds / args.num * 1000:.1f} ms/image wall, incl. process start-up)   ratio ours/baseline: {ours / baseline:.3f}")
        load_after = os.getloadavg()
        print(f"load average after:  {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
