"""The worker pool of ``eval success``: where predictions come from (a model file, ground truth, a results file),
what each spawned process holds (:class:`Worker`, built once per process by :func:`worker_init`) and the detections
and keypoints it gives for an image."""

from __future__ import annotations

import dataclasses
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.evaluation import EvaluationError, load_results
from amateur_drawings.coco.masks import polygons_to_mask, rle_to_mask
from amateur_drawings.coco.schema import NUM_KEYPOINTS
from amateur_drawings.segment.selector import IMAGE_PROCESSING, SelectorParams
from eval.criteria import SuccessCriteria
from eval.success.names import CHOICES, GT, GT_MASK28, RESULTS


@dataclasses.dataclass(frozen=True)
class Source:
    kind: str  # "gt", "gt-mask28", "results", "onnx", "torch"
    path: str | None = None


def parse_source(value: str | os.PathLike | None, role: str, allowed: tuple[str, ...]) -> Source | None:
    if value is None:
        return None
    text = os.fspath(value)
    if text in allowed:
        return Source(text)
    path = Path(text)
    if not path.is_file():
        raise EvaluationError(f"--{role} {text}: model file not found (or give one of {', '.join(allowed)})")
    return Source("onnx" if path.suffix.lower() == ".onnx" else "torch", str(path))


@dataclasses.dataclass(frozen=True)
class Job:
    annotations_path: str
    images_dir: str
    detector: Source
    pose: Source | None
    results_path: str | None
    criteria: SuccessCriteria
    selector: SelectorParams
    flip_test: bool


def predictor(source: Source, role: str, flip_test: bool = True, threads: int | None = None):
    """The :mod:`amateur_drawings.inference` predictor of a model file (None for ground truth and results)."""
    if source.kind not in ("onnx", "torch"):
        return None
    from amateur_drawings.inference import ModelError
    from training.inference import load_predictor

    try:
        return load_predictor(source.path, role, threads=threads, flip_test=flip_test)
    except ModelError as error:
        raise EvaluationError(str(error)) from None


@dataclasses.dataclass
class Worker:
    """What one process needs to evaluate images: the job, the dataset, the predictors, the results by image."""

    job: Job
    dataset: CocoDataset
    detector: Any
    pose: Any
    results: dict[int, list[dict]]
    results_have_masks: bool


#: The evaluating process's state (spawned workers each build their own in :func:`worker_init`).
_WORKER: Worker | None = None


def worker() -> Worker:
    """This process's :class:`Worker` (set by :func:`worker_init`)."""
    if _WORKER is None:
        raise RuntimeError("eval success: worker_init has not run in this process")
    return _WORKER


def worker_init(job: Job, single_threaded: bool = False) -> None:
    global _WORKER
    threads = None
    if single_threaded:  # one process per core; library threads would only contend
        cv2.setNumThreads(1)
        threads = 1
    by_image: dict[int, list[dict]] = defaultdict(list)
    if job.results_path is not None:
        for record in load_results(job.results_path):
            by_image[int(record.get("image_id", -1))].append(record)
    _WORKER = Worker(
        job=job, dataset=load_coco(job.annotations_path),
        detector=predictor(job.detector, "detector", threads=threads),
        pose=None if job.pose is None else predictor(job.pose, "pose", job.flip_test, threads),
        results=by_image,
        results_have_masks=any("segmentation" in r for records in by_image.values() for r in records),
    )


def _lowres_mask(mask: np.ndarray, box_xyxy: np.ndarray, grid: int = 28) -> np.ndarray:
    """``mask`` as a Mask R-CNN head of ``grid`` x ``grid`` cells over the box would paste it back."""
    height, width = mask.shape
    x0, y0 = max(0, int(np.floor(box_xyxy[0]))), max(0, int(np.floor(box_xyxy[1])))
    x1, y1 = min(width, int(np.ceil(box_xyxy[2]))), min(height, int(np.ceil(box_xyxy[3])))
    out = np.zeros_like(mask, dtype=bool)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return out
    crop = mask[y0:y1, x0:x1].astype(np.float32)
    small = cv2.resize(crop, (grid, grid), interpolation=cv2.INTER_AREA)
    out[y0:y1, x0:x1] = cv2.resize(small, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR) >= 0.5
    return out


def _result_mask(segmentation: Any, height: int, width: int) -> np.ndarray | None:
    if isinstance(segmentation, dict):
        return rle_to_mask(segmentation)
    if isinstance(segmentation, list):
        return polygons_to_mask(segmentation, height, width)
    return None


def detections(image_id: int, image: np.ndarray, figures: list) -> list[dict]:
    """``[{"box": xyxy, "score", "mask": bool (H, W) or None}]`` of one image, before the score threshold."""
    job = worker().job
    height, width = image.shape[:2]
    kind = job.detector.kind
    if kind in (GT, GT_MASK28):
        out = []
        for annotation, gt_mask in figures:
            box = annotation.bbox_xyxy
            out.append({"box": box, "score": 1.0,
                        "mask": gt_mask if kind == GT else _lowres_mask(gt_mask, box)})
        return out
    if kind == RESULTS:
        out = []
        for record in worker().results.get(image_id, []):
            if "bbox" not in record:
                continue
            x, y, w, h = (float(v) for v in record["bbox"])
            mask = _result_mask(record.get("segmentation"), height, width)
            out.append({"box": np.array([x, y, x + w, y + h]), "score": float(record.get("score", 1.0)),
                        "mask": None if mask is None or mask.shape != (height, width) else mask})
        return out
    detections = worker().detector(image)
    return [{"box": detections.boxes_xyxy[i], "score": float(detections.scores[i]), "mask": detections.mask(i)}
            for i in range(len(detections))]


def _pose_on_box(image: np.ndarray, box_xyxy: np.ndarray) -> np.ndarray:
    """``(17, 3)`` x, y, score predicted by the pose model on the crop of ``box_xyxy``."""
    box_xywh = np.array([box_xyxy[0], box_xyxy[1], box_xyxy[2] - box_xyxy[0], box_xyxy[3] - box_xyxy[1]])
    return worker().pose(image, box_xywh)


def _pose_from_results(image_id: int, gt_box: np.ndarray) -> np.ndarray | None:
    """The image's keypoint result with most of its points in the figure's box (ties: higher score)."""
    best, best_key = None, None
    for record in worker().results.get(image_id, []):
        values = record.get("keypoints")
        if not isinstance(values, list) or len(values) != 3 * NUM_KEYPOINTS:
            continue
        points = np.asarray(values, np.float64).reshape(NUM_KEYPOINTS, 3)
        inside = np.mean((points[:, 0] >= gt_box[0]) & (points[:, 0] <= gt_box[2]) &
                         (points[:, 1] >= gt_box[1]) & (points[:, 1] <= gt_box[3]))
        key = (float(inside), float(record.get("score", 0.0)))
        if best_key is None or key > best_key:
            best, best_key = points, key
    return best


def predicted_keypoints(image: np.ndarray, box: np.ndarray | None, image_id: int, gt_keypoints: np.ndarray,
                         gt_box: np.ndarray) -> np.ndarray | None:
    """``(17, 3)`` of the pose source: a model runs on the detected box (none without one), ground truth and
    results files do not need it."""
    job = worker().job
    if job.pose is None:
        return None
    if job.pose.kind == GT:
        keypoints = gt_keypoints.copy()
        keypoints[:, 2] = (gt_keypoints[:, 2] > 0).astype(np.float64)
        return keypoints
    if job.pose.kind == RESULTS:
        return _pose_from_results(image_id, gt_box)
    return None if box is None else _pose_on_box(image, box)


def segmentation_choices() -> tuple[str, ...]:
    """The segmentation choices of this run: without detector masks (a results file of boxes only), only the
    image-processing mask is judged."""
    if worker().job.detector.kind == RESULTS and not worker().results_have_masks:
        return (IMAGE_PROCESSING,)
    return CHOICES
