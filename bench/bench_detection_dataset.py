"""Detection samples: ``DrawingsDetectionDataset`` vs torchvision's ``CocoDetection`` + ``wrap_dataset_for_transforms_v2``.

Both read the same COCO file and images and give a uint8 ``tv_tensors.Image`` with boxes (XYXY), masks, labels and
image id (ours adds area, iscrowd and keypoints). The images are written once into a temporary folder:
``amateur_drawings.synth.write_dataset`` (``--generator synth``, photos up to 512 px) or a few filled-ellipse
figures per JPEG page of ``--size`` (``--generator ellipses``; a tenth of the pages without a figure). Each pass iterates every sample in this process (no workers);
the best of ``--rounds`` alternating passes is reported.

    python bench/bench_detection_dataset.py [--num 200] [--generator synth|ellipses] [--size 1024x768] [--rounds 3]
                                            [--torch-threads N]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch


def make_dataset(root: Path, num: int, size: tuple[int, int], generator: str, seed: int = 0) -> tuple[Path, Path]:
    """``num`` images from the project's synthetic generator, or JPEG pages of ``size`` (w, h) with 0-3 ellipse
    figures each (polygon masks, 17 keypoints)."""
    from amateur_drawings.coco.masks import mask_bbox_xywh, mask_to_polygon, polygons_to_mask
    from amateur_drawings.coco.schema import category_dict

    if generator == "synth":
        from amateur_drawings.synth import write_dataset

        write_dataset(root, num=num, seed=seed, noisy=False, progress=False)
        return root / "annotations.json", root / "images"

    rng = np.random.default_rng(seed)
    width, height = size
    images_dir = root / "images"
    images_dir.mkdir(parents=True)
    images, annotations = [], []
    for image_id in range(1, num + 1):
        pixels = np.full((height, width, 3), 245, np.uint8)
        count = 0 if rng.random() < 0.1 else int(rng.integers(1, 4))
        for _ in range(count):
            mask = np.zeros((height, width), np.uint8)
            cx, cy = int(rng.integers(width // 5, 4 * width // 5)), int(rng.integers(height // 4, 3 * height // 4))
            s = int(rng.integers(height // 16, height // 8))
            cv2.ellipse(mask, (cx, cy), (s, 2 * s), float(rng.uniform(-20, 20)), 0, 360, 1, -1)
            cv2.circle(mask, (cx, cy - 2 * s - s // 2), s // 2 + 2, 1, -1)
            cv2.line(mask, (cx - 2 * s, cy - s), (cx + 2 * s, cy - s), 1, max(3, s // 4))
            polygon = mask_to_polygon(mask)
            pixels[mask > 0] = rng.integers(0, 200, 3)
            ys, xs = np.nonzero(mask)
            picks = rng.choice(len(xs), 17)
            keypoints = np.stack([xs[picks], ys[picks], np.full(17, 2)], 1).astype(float)
            annotations.append({
                "id": len(annotations) + 1, "image_id": image_id, "category_id": 1, "iscrowd": 0,
                "bbox": mask_bbox_xywh(polygons_to_mask([polygon], height, width)).tolist(),
                "area": float(mask.sum()), "segmentation": [polygon.tolist()],
                "keypoints": keypoints.ravel().tolist(), "num_keypoints": 17,
            })
        cv2.imwrite(str(images_dir / f"{image_id:06d}.jpg"), pixels[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
        images.append({"id": image_id, "file_name": f"{image_id:06d}.jpg", "width": width, "height": height})
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": annotations, "categories": [category_dict()]}))
    return path, images_dir


def build_baseline(path: Path, images_dir: Path):
    import contextlib
    import io

    from torchvision.datasets import CocoDetection, wrap_dataset_for_transforms_v2
    from torchvision.transforms import v2

    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints its index timings
        dataset = CocoDetection(str(images_dir), str(path), transforms=v2.ToImage())
    return wrap_dataset_for_transforms_v2(dataset, target_keys=("boxes", "masks", "labels", "image_id"))


def build_ours(path: Path, images_dir: Path):
    from amateur_drawings.coco import load_coco
    from amateur_drawings.datasets import DrawingsDetectionDataset

    return DrawingsDetectionDataset(load_coco(path), images_dir)


def iterate(dataset) -> float:
    start = time.perf_counter()
    for index in range(len(dataset)):
        dataset[index]
    return time.perf_counter() - start


def check_same(baseline, ours, count: int = 20) -> None:
    """The two agree on image pixels, boxes, masks and labels (a benchmark of different outputs means nothing)."""
    for index in range(min(count, len(ours))):
        image_b, target_b = baseline[index]
        image_o, target_o = ours[index]
        assert torch.equal(image_b, image_o), f"image {index} differs"
        if "boxes" not in target_b:  # the wrapper gives only image_id for an image without annotations
            assert len(target_o["boxes"]) == 0
            continue
        assert torch.allclose(target_b["boxes"], target_o["boxes"]), f"boxes of image {index} differ"
        assert torch.equal(target_b["masks"], target_o["masks"]), f"masks of image {index} differ"
        assert torch.equal(target_b["labels"], target_o["labels"]), f"labels of image {index} differ"
        assert target_b["image_id"] == target_o["image_id"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=200)
    parser.add_argument("--generator", choices=("synth", "ellipses"), default="synth")
    parser.add_argument("--size", default="1024x768", help="page size WxH of the ellipses generator")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--torch-threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    args = parser.parse_args()
    if args.torch_threads:
        torch.set_num_threads(args.torch_threads)
    size = tuple(int(v) for v in args.size.lower().split("x"))

    import torchvision.datasets  # noqa: F401  imports outside the timings
    import amateur_drawings.datasets.detection  # noqa: F401

    with tempfile.TemporaryDirectory(prefix="bench_detection_") as tmp:
        start = time.perf_counter()
        path, images_dir = make_dataset(Path(tmp), args.num, size, args.generator)
        generate_s = time.perf_counter() - start
        start = time.perf_counter()
        baseline = build_baseline(path, images_dir)
        baseline_open_s = time.perf_counter() - start
        start = time.perf_counter()
        ours = build_ours(path, images_dir)
        ours_open_s = time.perf_counter() - start
        check_same(baseline, ours)
        iterate(ours)  # page cache warm for both
        baseline_s, ours_s = float("inf"), float("inf")
        for _ in range(args.rounds):
            baseline_s = min(baseline_s, iterate(baseline))
            ours_s = min(ours_s, iterate(ours))
        annotations = ours.dataset.num_annotations
        sizes = np.array([(r.width, r.height) for r in ours.dataset.iter_images()])

    load1, load5, _ = os.getloadavg()
    print(f"data: {args.generator}, {args.num} images ({annotations} figures), median size "
          f"{int(np.median(sizes[:, 0]))}x{int(np.median(sizes[:, 1]))}, generated in {generate_s:.1f} s")
    print(f"open      baseline (pycocotools COCO) {baseline_open_s:.3f} s   ours (load_coco) {ours_open_s:.3f} s")
    print(f"baseline  CocoDetection + wrap_dataset_for_transforms_v2: {baseline_s:.3f} s "
          f"({args.num / baseline_s:.1f} images/s)")
    print(f"ours      DrawingsDetectionDataset:                        {ours_s:.3f} s "
          f"({args.num / ours_s:.1f} images/s)")
    print(f"ratio     baseline / ours = {baseline_s / ours_s:.2f}x  (best of {args.rounds} rounds each)")
    print(f"threads   torch {torch.get_num_threads()}, cv2 {cv2.getNumThreads()}, cpus {os.cpu_count()}; "
          f"load average {load1:.2f} (1 min) {load5:.2f} (5 min)")


if __name__ == "__main__":
    main()
