"""The pose model's inference choices, measured on the same models (issue 20): the flip test, the heatmap decoding,
the crop's padding and its anti-aliasing.

    python bench/bench_pose_variants.py --detector OUT/detector.onnx --pose OUT/pose.onnx [--pages 60]
    python bench/bench_pose_variants.py --detector D --pose P1 P2 ...   # several pose models, the default choices

The boxes are the photo path's own (:func:`amateur_drawings.animate.pipeline.character_from_photo` with the
detector: detect, choose the figure, its box from its mask), found once per input, so every row sees the same boxes
and only the pose step changes. Inputs: the shipped characters char1-3 and the reference photos char4-6
(``drawing``: the texture alone; ``synthetic photo``: the texture on the generator's sheet and camera, seed 0;
``photo``: the real photo, char4-6; ``synthetic photo s1``: char1-4 with the camera's seed 1), and ``--pages``
generator pages of seed 1 at 768 px (no build trains on seed 1) with the pose model on each figure's true box.
Per group: PCK@0.1 and PCK@0.05 (within that fraction of the true box's longer side; over the joints a reference
rig names, as ``eval real``; all 17 labelled joints on the generator pages). The real photos are three (char5 and
char6 not human: 7 and 1 scored joints), so a row moves by 0.05-0.3 on one joint there; the generator pages and
the crops say more about small changes, and nothing here is a held-out judge of real photos.

Variants (one pose model): the model's default (flip test, quarter-pixel decoding, padding 1.25, anti-aliased
crop), then each choice changed alone: no flip test; plain argmax; DARK decoding (Zhang et al. 2020: the log of the
smoothed heatmap's second-order Taylor expansion about its maximum); padding 1.0, 1.1, 1.4, 1.5; no anti-aliasing.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
SAMPLES = REPO / "amateur_drawings" / "sample_data"
CHARACTERS = [SAMPLES / "characters" / f"char{i}" for i in (1, 2, 3)] + \
    [SAMPLES / "reference_photos" / f"char{i}" for i in (4, 5, 6)]
GROUPS = ("drawing", "synthetic photo", "photo", "synthetic photo s1", "generator s1 (true boxes)")


def inputs(detector_path, pose_path, pages: int) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, object]]:
    """(group, image, true keypoints, true box xyxy or None, box xywh used or None) per input."""
    from amateur_drawings.errors import AmateurDrawingsError
    from amateur_drawings.synth import SynthConfig, generate_sample
    from eval.real import SYNTHETIC_PHOTO, VIEWS, character_views, load_models, predict_character

    models = load_models(detector_path, pose_path)
    out = []
    for folder in CHARACTERS:
        views = [(view.name, view) for view in character_views(folder, VIEWS, 0)]
        if folder.name in ("char1", "char2", "char3", "char4"):
            views += [("synthetic photo s1", view) for view in character_views(folder, (SYNTHETIC_PHOTO,), 1)]
        for group, view in views:
            try:
                box = predict_character(view.image, models, "image").bbox_xywh
            except AmateurDrawingsError:
                box = None  # no figure: scores 0, as in eval real
            out.append((group, view.image, view.keypoints, view.box_xyxy, box))
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 768}})
    for index in range(pages):
        sample = generate_sample(index, 1, config)
        for figure in sample.figures:
            out.append((GROUPS[-1], sample.image, figure.keypoints, None, np.asarray(figure.bbox_xywh, np.float64)))
    return out


def dark_keypoints(heatmaps: np.ndarray, stride: float) -> tuple[np.ndarray, np.ndarray]:
    """DARK decoding: coords ``(..., K, 2)`` in input pixels (the heatmap convention of
    :func:`amateur_drawings.datasets.heatmaps.heatmaps_to_keypoints`) and the maxima."""
    heatmaps = np.asarray(heatmaps, np.float32)
    *lead, height, width = heatmaps.shape
    maps = heatmaps.reshape(-1, height, width)
    flat = maps.reshape(len(maps), -1)
    ys, xs = np.divmod(flat.argmax(axis=1), width)
    coords = np.stack([xs, ys], axis=1).astype(np.float64)
    for k, heatmap in enumerate(maps):
        x, y = xs[k], ys[k]
        if not (1 < x < width - 2 and 1 < y < height - 2):
            continue
        blurred = cv2.GaussianBlur(heatmap, (5, 5), 0)
        log = np.log(np.maximum(blurred * (heatmap.max() / max(float(blurred.max()), 1e-12)), 1e-10))
        dx, dy = 0.5 * (log[y, x + 1] - log[y, x - 1]), 0.5 * (log[y + 1, x] - log[y - 1, x])
        dxx = 0.25 * (log[y, x + 2] - 2 * log[y, x] + log[y, x - 2])
        dyy = 0.25 * (log[y + 2, x] - 2 * log[y, x] + log[y - 2, x])
        dxy = 0.25 * (log[y + 1, x + 1] - log[y - 1, x + 1] - log[y + 1, x - 1] + log[y - 1, x - 1])
        hessian = np.array([[dxx, dxy], [dxy, dyy]])
        if abs(np.linalg.det(hessian)) > 1e-12:
            offset = -np.linalg.solve(hessian, [dx, dy])
            if np.all(np.abs(offset) < 1.5):
                coords[k] += offset
    coords = (coords + 0.5) * stride - 0.5
    return coords.reshape(*lead, 2), flat.max(axis=1).reshape(*lead)


def argmax_keypoints(heatmaps: np.ndarray, stride: float) -> tuple[np.ndarray, np.ndarray]:
    heatmaps = np.asarray(heatmaps, np.float32)
    *lead, height, width = heatmaps.shape
    flat = heatmaps.reshape(-1, height * width)
    ys, xs = np.divmod(flat.argmax(axis=1), width)
    coords = (np.stack([xs, ys], axis=1) + 0.5) * stride - 0.5
    return coords.reshape(*lead, 2), flat.max(axis=1).reshape(*lead)


def variant(pose_path, flip_test=None, decoding=None, padding=None, antialias=True):
    """A pose predictor with one inference choice changed (None: the model's own)."""
    import amateur_drawings.inference.pose as pose_module
    from amateur_drawings.animate.pipeline import load_pose

    predictor = load_pose(pose_path)
    if flip_test is not None:
        predictor.flip_test = flip_test
    if padding is not None:
        predictor.bbox_padding = padding
    if decoding is not None:
        def decode(heatmaps, affines, _decode=decoding):
            coords, scores = _decode(heatmaps, predictor.heatmap_stride)
            points = [pose_module.crop_to_image(c, a) for c, a in zip(np.asarray(coords, np.float64), affines)]
            return np.concatenate([np.asarray(points).reshape(-1, 17, 2), np.asarray(scores)[..., None]], axis=2)
        predictor.decode = decode
    if not antialias:
        original = predictor.crop

        def crop(image, box):
            saved = pose_module.warp_crop
            pose_module.warp_crop = lambda *args, **options: saved(*args, **{**options, "antialias": False})
            try:
                return original(image, box)
            finally:
                pose_module.warp_crop = saved
        predictor.crop = crop
    return predictor


def score(predictor, items) -> dict[str, tuple[float, float]]:
    from eval.real import keypoint_scores

    rows: dict[str, list[tuple[float, float]]] = {}
    for group, image, truth, truth_box, box in items:
        if box is None:
            rows.setdefault(group, []).append((0.0, 0.0))
            continue
        predicted = predictor(image, box)[:, :2]
        if truth_box is not None:  # a character: PCK over its scored joints, one value per input
            result = keypoint_scores(predicted, truth, truth_box)
            rows.setdefault(group, []).append((result["pck_0.1"], result["pck_0.05"]))
        else:  # a generator figure: every labelled joint counts once
            labelled = truth[:, 2] > 0
            error = np.linalg.norm(predicted[labelled] - truth[labelled, :2], axis=1) / max(box[2], box[3])
            rows.setdefault(group, []).extend((float(e <= 0.1), float(e <= 0.05)) for e in error)
    return {group: tuple(np.mean(values, axis=0)) for group, values in rows.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--detector", required=True, help="the detector whose boxes every row uses")
    parser.add_argument("--pose", required=True, nargs="+", help="pose model(s); with one, every variant")
    parser.add_argument("--pages", type=int, default=60, help="generator pages of seed 1 (default 60)")
    args = parser.parse_args()
    print(f"detector {args.detector}; load {os.getloadavg()}")
    start = time.process_time()
    items = inputs(args.detector, args.pose[0], args.pages)
    if len(args.pose) == 1:
        rows = [("default (flip test, quarter-pixel, padding 1.25, anti-aliased)", {}),
                ("no flip test", {"flip_test": False}), ("plain argmax", {"decoding": argmax_keypoints}),
                ("DARK decoding", {"decoding": dark_keypoints})]
        rows += [(f"padding {value:g}", {"padding": value}) for value in (1.0, 1.1, 1.4, 1.5)]
        rows += [("no anti-aliasing", {"antialias": False}),
                 ("no anti-aliasing, no flip test", {"antialias": False, "flip_test": False})]
        predictors = [(name, variant(args.pose[0], **options)) for name, options in rows]
    else:
        predictors = [(path, variant(path)) for path in args.pose]
    figures = sum(1 for item in items if item[0] == GROUPS[-1])
    print(f"| pose | {' | '.join(GROUPS)} |  (PCK@0.1 / PCK@0.05; generator: {figures} figures)")
    print("|---|" + "---|" * len(GROUPS))
    for name, predictor in predictors:
        result = score(predictor, items)
        print(f"| {name} | " + " | ".join(f"{result[g][0]:.3f} / {result[g][1]:.3f}" if g in result else "-"
                                          for g in GROUPS) + " |")
    print(f"CPU {time.process_time() - start:.0f} s; load {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(REPO))
    sys.exit(main())
