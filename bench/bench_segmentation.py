"""Benchmark: amateur_drawings.segment.image_processing.segment against a naive per-contour baseline.

The baseline follows the published reference implementation step by step: one ``cv2.floodFill`` per border seed,
then every contour is rasterised into a fresh full-size array and its pixels counted to find the largest, then
holes are filled with scipy. Contours come from ``skimage.measure.find_contours`` when scikit-image is installed
(as in the reference), else from ``cv2.findContours(RETR_LIST, CHAIN_APPROX_NONE)``.

Inputs: the three shared character crops, and a 1000 px "photo" built here: a shared character pasted onto a
page with uneven lighting, sensor noise, ruled lines, pencil specks and strokes and a strip of table.

Run: ``python bench/bench_segmentation.py [--repeats N]``. Prints milliseconds per call (median), the ratio,
the IoU between the two masks, thread counts and machine load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import cv2
import numpy as np
from scipy import ndimage

from amateur_drawings.images.load import load_image
from amateur_drawings.segment.image_processing import SegmentationParams, _figure_pixels, segment

REPO_ROOT = Path(__file__).resolve().parents[1]

try:  # the reference's contour finder, when available
    from skimage import measure as _skimage_measure
except ImportError:  # pragma: no cover - depends on the environment
    _skimage_measure = None


def shared_characters_dir() -> Path:
    for candidate in (REPO_ROOT.parent / "shared", REPO_ROOT / "shared"):
        if (candidate / "characters").is_dir():
            return candidate / "characters"
    raise SystemExit(f"shared characters not found next to or inside {REPO_ROOT}")


def naive_segment(rgb: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """The reference's way: a flood per seed, a rasterisation per contour. Returns a uint8 0/255 mask."""
    gray = np.ascontiguousarray(rgb.min(axis=2))
    threshold = cv2.adaptiveThreshold(
        gray, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C, cv2.THRESH_BINARY,
        params.threshold_block_size_px, params.threshold_offset_c,
    )
    ink = cv2.bitwise_not(threshold)
    kernel = np.ones((params.kernel_size_px, params.kernel_size_px), np.uint8)
    ink = cv2.morphologyEx(ink, cv2.MORPH_CLOSE, kernel, iterations=params.close_iterations)
    ink = cv2.dilate(ink, kernel, iterations=params.dilate_iterations)

    height, width = ink.shape
    barrier = np.zeros((height + 2, width + 2), np.uint8)
    barrier[1:-1, 1:-1] = ink
    flooded = np.full((height, width), 255, np.uint8)
    step = params.border_seed_step_px
    for x in range(0, width - 1, step):
        cv2.floodFill(flooded, barrier, (x, 0), 0)
        cv2.floodFill(flooded, barrier, (x, height - 1), 0)
    for y in range(0, height - 1, step):
        cv2.floodFill(flooded, barrier, (0, y), 0)
        cv2.floodFill(flooded, barrier, (width - 1, y), 0)
    flooded[0, :] = flooded[-1, :] = flooded[:, 0] = flooded[:, -1] = 0

    if _skimage_measure is not None:
        # (row, col) points; rasterised transposed, as the reference does.
        contours = [np.int32(c) for c in _skimage_measure.find_contours(flooded, 0.0)]
        canvas_shape = (width, height)
    else:
        contours, _ = cv2.findContours(flooded, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
        canvas_shape = (height, width)
    best, best_size = None, 0
    for contour in contours:
        canvas = np.zeros(canvas_shape, np.uint8)
        cv2.fillPoly(canvas, [contour], 1)
        size = len(np.where(canvas == 1)[0])
        if size > best_size:
            best, best_size = canvas, size
    if best is None:
        raise RuntimeError("baseline found no contour")
    if _skimage_measure is not None:
        best = best.T
    return ndimage.binary_fill_holes(best).astype(np.uint8) * 255


def make_photo(
    character_rgb: np.ndarray, height: int = 1000, width: int = 750, noise_sigma: float = 3.0, seed: int = 0
) -> np.ndarray:
    """A phone-photo-like page: lighting gradient, noise, ruled lines, specks and short strokes, a table strip,
    and the character's ink (its own paper tone divided out) multiplied onto the page."""
    rng = np.random.default_rng(seed)
    rows = np.linspace(0.0, 1.0, height)[:, None]
    cols = np.linspace(0.0, 1.0, width)[None, :]
    lighting = 235 - 35 * rows * cols - 10 * cols  # darker towards one corner
    page = np.repeat(lighting[:, :, None], 3, axis=2) * np.array([1.0, 0.98, 0.93])  # warm paper
    page += rng.normal(0.0, noise_sigma, page.shape)
    page[:, width - 60:] = rng.normal(90.0, 12.0, (height, 60, 3))  # table beyond the paper's edge
    page = np.clip(page, 0, 255).astype(np.uint8)
    for y in range(40, height, 32):  # faint ruled lines
        cv2.line(page, (0, y), (width - 61, y), (185, 195, 215), 1, cv2.LINE_AA)
    for _ in range(400):  # pencil specks, crumbs and short strokes all over the page
        start = rng.integers([0, 0], [width - 60, height])
        end = start + rng.integers(-25, 26, size=2)
        grey = int(rng.integers(40, 170))
        cv2.line(page, tuple(int(v) for v in start), tuple(int(v) for v in end), (grey, grey, grey),
                 int(rng.integers(1, 4)), cv2.LINE_AA)
    paper_tone = np.percentile(character_rgb.reshape(-1, 3), 90, axis=0)
    ink = np.clip(character_rgb / paper_tone, 0.0, 1.0)
    top, left = 250, 90
    h, w = character_rgb.shape[:2]
    page[top:top + h, left:left + w] = (page[top:top + h, left:left + w] * ink).astype(np.uint8)
    return page


def time_ms(function, repeats: int) -> float:
    function()  # warm-up
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append((time.perf_counter() - start) * 1e3)
    return statistics.median(samples)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a > 0, b > 0
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else 1.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=10, help="timed calls per input (median reported)")
    args = parser.parse_args()

    params = SegmentationParams.reference()
    characters = shared_characters_dir()
    crops = {}
    for name in ("char1", "char2", "char3"):
        crops[name] = load_image(characters / name / "texture.png", mode="RGB")
    inputs = {f"crop {name}": image for name, image in crops.items()}
    inputs["photo 1000px (char1 on a page)"] = make_photo(crops["char1"])

    print(f"cv2 {cv2.__version__}, cv2.getNumThreads()={cv2.getNumThreads()}, os.cpu_count()={os.cpu_count()}")
    contour_finder = "skimage.measure.find_contours" if _skimage_measure else "cv2.findContours RETR_LIST"
    print(f"contours for the baseline: {contour_finder}")
    print(f"load average before (1, 5, 15 min): {os.getloadavg()}")
    print(f"{'input':34s} {'size':>9s} {'contours':>8s} {'baseline ms':>12s} {'ours ms':>9s} {'ratio':>7s} {'IoU':>7s}")
    for label, image in inputs.items():
        ours_mask = segment(image, params).mask
        baseline_mask = naive_segment(image, params)
        # How many contours the baseline has to rasterise: the cost driver.
        flooded_contours = _count_contours(image, params)
        baseline_repeats = max(1, args.repeats // 3) if image.shape[0] >= 1000 else args.repeats
        baseline_ms = time_ms(lambda: naive_segment(image, params), baseline_repeats)
        ours_ms = time_ms(lambda: segment(image, params), args.repeats)
        size = f"{image.shape[1]}x{image.shape[0]}"
        print(
            f"{label:34s} {size:>9s} {flooded_contours:8d} {baseline_ms:12.1f} {ours_ms:9.2f} "
            f"{baseline_ms / ours_ms:6.1f}x {iou(ours_mask, baseline_mask):7.4f}"
        )
    print(f"load average after (1, 5, 15 min): {os.getloadavg()}")


def _count_contours(image: np.ndarray, params: SegmentationParams) -> int:
    # Peeks at the module's intermediate figure image: the contours the baseline must rasterise.
    figure = _figure_pixels(np.ascontiguousarray(image.min(axis=2)), params).astype(np.uint8)
    if _skimage_measure is not None:
        return len(_skimage_measure.find_contours(figure, 0.0))
    contours, _ = cv2.findContours(figure, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    return len(contours)


if __name__ == "__main__":
    main()
