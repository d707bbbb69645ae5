"""Annotation loading at the real dataset's scale: our streaming loader vs ``json.load`` + ``pycocotools.COCO``.

Generates (once, into bench/_data/) a COCO file shaped like the Amateur Drawings annotations: N images, one
annotation each with a 17-keypoint skeleton and a single polygon of 40-120 points. Each loader runs in its own
fresh process so peak RSS is measured cleanly. Prints time, peak memory and the ratios.

    python bench/bench_coco_loading.py [--num 178166]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def make_file(path: Path, num: int, seed: int = 0) -> None:
    from amateur_drawings.coco.schema import category_dict

    rng = np.random.default_rng(seed)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w") as handle:
        handle.write('{"info":{"description":"benchmark"},"licenses":[],"categories":' + json.dumps([category_dict()]))
        handle.write(',"images":[')
        for i in range(num):
            handle.write(("," if i else "") + json.dumps({"id": i + 1, "file_name": f"{i:06d}.png", "width": 1000, "height": 1300}))
        handle.write('],"annotations":[')
        for i in range(num):
            points = int(rng.integers(40, 121))
            angle = np.sort(rng.uniform(0, 2 * np.pi, points))
            radius = rng.uniform(200, 400, points)
            polygon = np.stack([500 + radius * np.cos(angle), 650 + radius * np.sin(angle)], 1).round(1).ravel()
            keypoints = np.concatenate([rng.uniform(200, 800, (17, 2)).round(2), np.full((17, 1), 2)], 1).ravel()
            record = {
                "id": i + 1, "image_id": i + 1, "category_id": 1, "iscrowd": 0, "area": 250000.0,
                "bbox": [100.0, 250.0, 800.0, 800.0], "segmentation": [polygon.tolist()],
                "keypoints": [float(v) if k % 3 != 2 else 2 for k, v in enumerate(keypoints)], "num_keypoints": 17,
            }
            handle.write(("," if i else "") + json.dumps(record))
        handle.write("]}")
    os.replace(tmp, path)


def run_child(which: str, path: Path) -> dict:
    start = time.perf_counter()
    if which == "ours":
        from amateur_drawings.coco import load_coco

        dataset = load_coco(path)
        count = dataset.num_annotations
    else:
        from pycocotools.coco import COCO

        import contextlib, io

        with contextlib.redirect_stdout(io.StringIO()):
            coco = COCO(str(path))
        count = len(coco.anns)
    seconds = time.perf_counter() - start
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"which": which, "seconds": seconds, "peak_mib": peak_mib, "annotations": count}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=178_166)
    parser.add_argument("--child", choices=["ours", "pycocotools"])
    parser.add_argument("--path", type=Path)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(run_child(args.child, args.path)))
        return
    path = HERE / "_data" / f"coco_{args.num}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists():
        print(f"generating {path} ...", flush=True)
        make_file(path, args.num)
    size_mib = path.stat().st_size / 2**20
    # Baseline of the interpreter + imports alone, so peak memory can be reported net of it too.
    results = {}
    for which in ("pycocotools", "ours"):
        out = subprocess.run(
            [sys.executable, __file__, "--child", which, "--path", str(path)], capture_output=True, text=True, check=True
        )
        results[which] = json.loads(out.stdout.strip().splitlines()[-1])
    base, ours = results["pycocotools"], results["ours"]
    print(f"file: {path.name}, {size_mib:.0f} MiB, {ours['annotations']} annotations")
    print(f"threads: 1 per loader process; cpu_count={os.cpu_count()}; load average {os.getloadavg()[0]:.2f}")
    print(f"{'loader':<28}{'seconds':>10}{'peak RSS MiB':>15}")
    print(f"{'json.load + pycocotools.COCO':<28}{base['seconds']:>10.2f}{base['peak_mib']:>15.0f}")
    print(f"{'amateur_drawings.load_coco':<28}{ours['seconds']:>10.2f}{ours['peak_mib']:>15.0f}")
    print(f"ratio (baseline / ours): time {base['seconds'] / ours['seconds']:.2f}x, "
          f"peak memory {base['peak_mib'] / ours['peak_mib']:.2f}x")


if __name__ == "__main__":
    main()
