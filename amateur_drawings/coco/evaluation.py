"""COCO mAP of predictions against Amateur Drawings ground truth (paper, Section 6, Table 1), via pycocotools.

:func:`evaluate_results` scores a COCO results list (or file) for each iou type, bbox, segm and keypoints, and
returns AP [.5:.95], AP50, AP75 and AR (AR@100 for bbox and segm, AR over 20 detections for keypoints: COCOeval's
own summaries). Keypoints use the OKS sigmas given, COCO's 17 by default. Predictions from a torch checkpoint or an
ONNX model are made by :mod:`eval.predict`.

It lives in the core so that both the training tasks' validation (:mod:`training.tasks`) and ``amateur-drawings
eval map`` (:mod:`eval`) use it without either importing the other: a number printed during training and one from
``eval map`` are the same computation.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.results import read_results_json
from amateur_drawings.coco.schema import COCO_KEYPOINT_SIGMAS, NUM_KEYPOINTS
from amateur_drawings.errors import AmateurDrawingsError

IOU_TYPES: tuple[str, ...] = ("bbox", "segm", "keypoints")
METRICS: tuple[str, ...] = ("mAP", "AP50", "AP75", "AR")
#: Position of each metric in ``COCOeval.stats`` per iou type (keypoints' stats have no small-area entries).
_STATS_INDEX = {"bbox": (0, 1, 2, 8), "segm": (0, 1, 2, 8), "keypoints": (0, 1, 2, 5)}
_RESULT_KEY = {"bbox": "bbox", "segm": "segmentation", "keypoints": "keypoints"}


class EvaluationError(AmateurDrawingsError):
    """Predictions cannot be scored: a malformed results file, bad OKS sigmas, an unknown iou type."""


def check_sigmas(sigmas: Sequence[float] | None) -> np.ndarray:
    """The OKS sigmas as a float64 ``(17,)`` array (COCO's when None); wrong count or non-positive values raise."""
    values = np.asarray(COCO_KEYPOINT_SIGMAS if sigmas is None else list(sigmas), dtype=np.float64).reshape(-1)
    if values.size != NUM_KEYPOINTS:
        raise EvaluationError(f"oks_sigmas: expected {NUM_KEYPOINTS} values (one per COCO keypoint), got {values.size}")
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        raise EvaluationError(f"oks_sigmas: every value must be a positive number, got {values.tolist()}")
    return values


def check_iou_types(iou_types: Sequence[str]) -> tuple[str, ...]:
    unknown = [t for t in iou_types if t not in IOU_TYPES]
    if unknown or not iou_types:
        raise EvaluationError(f"iou_types: {unknown or 'none given'}; expected some of {', '.join(IOU_TYPES)}")
    return tuple(dict.fromkeys(iou_types))


def ground_truth_index(dataset: CocoDataset, image_ids: Sequence[int] | None = None):
    """A pycocotools ``COCO`` index of ``image_ids`` (all when None) and their annotations (dicts only here)."""
    from pycocotools.coco import COCO

    subset = (dataset if image_ids is None else dataset.subset(list(image_ids))).to_dict()
    for record in subset["annotations"]:
        record.setdefault("num_keypoints", 0)
        segmentation = record.get("segmentation")
        if isinstance(segmentation, dict) and isinstance(segmentation.get("counts"), str):
            segmentation["counts"] = segmentation["counts"].encode("ascii")
    ground_truth = COCO()
    ground_truth.dataset = subset
    with contextlib.redirect_stdout(io.StringIO()):
        ground_truth.createIndex()
    return ground_truth


def cocoeval_metrics(ground_truth, results: list[dict], iou_type: str,
                     keypoint_sigmas: Sequence[float] | None = None) -> dict[str, float]:
    """``COCOeval`` of ``results`` for one iou type: ``{"mAP", "AP50", "AP75", "AR"}`` (0 when nothing is scored).

    COCOeval's -1 ("no ground truth of this kind") is reported as 0, as is an empty results list.
    """
    from pycocotools.cocoeval import COCOeval

    if not results:
        return {name: 0.0 for name in METRICS}
    with contextlib.redirect_stdout(io.StringIO()):  # COCOeval reports by printing
        detections = ground_truth.loadRes(results)
        evaluation = COCOeval(ground_truth, detections, iou_type)
        if iou_type == "keypoints":
            evaluation.params.kpt_oks_sigmas = check_sigmas(keypoint_sigmas)
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
    return {name: max(0.0, float(evaluation.stats[index])) for name, index in zip(METRICS, _STATS_INDEX[iou_type])}


def load_results(path: str | os.PathLike) -> list[dict]:
    """A COCO results file: a JSON list of ``{"image_id", "category_id", "score", bbox|segmentation|keypoints}``."""
    path = Path(path)
    results = read_results_json(path, EvaluationError)
    if not isinstance(results, list) or not all(isinstance(r, dict) for r in results):
        raise EvaluationError(f"{path}: a COCO results file is a JSON list of objects")
    return results


def _check_results(results: list[dict], dataset: CocoDataset, source: str) -> None:
    for index, record in enumerate(results):
        for key in ("image_id", "category_id", "score"):
            if key not in record:
                raise EvaluationError(f"{source}: result {index}: missing {key!r}")
        if not dataset.has_image(record["image_id"]):
            raise EvaluationError(f"{source}: result {index}: image_id {record['image_id']} is not in the ground truth")
        if "keypoints" in record and len(record["keypoints"]) != 3 * NUM_KEYPOINTS:
            raise EvaluationError(f"{source}: result {index}: keypoints has {len(record['keypoints'])} values, "
                                  f"expected {3 * NUM_KEYPOINTS}")


def _prepared(record: dict, iou_type: str, dataset: CocoDataset) -> dict:
    """A copy pycocotools accepts: only this type's field (``loadRes`` picks its mode from the first record's
    keys), RLE counts as bytes, polygon segmentations as RLE (``loadRes`` takes RLE only)."""
    out = {key: record[key] for key in ("image_id", "category_id", "score")}
    key = _RESULT_KEY[iou_type]
    value = record[key]
    if key == "segmentation" and isinstance(value, list):
        from pycocotools import mask as coco_mask

        from amateur_drawings.coco.masks import polygons_to_rles

        image = dataset.image(record["image_id"])
        rles = polygons_to_rles([list(map(float, p)) for p in value], image.height, image.width)
        value = coco_mask.merge(rles) if rles else \
            coco_mask.encode(np.zeros((image.height, image.width), np.uint8, order="F"))
    if key == "segmentation" and isinstance(value, dict) and isinstance(value.get("counts"), str):
        value = {**value, "counts": value["counts"].encode("ascii")}
    out[key] = value
    if iou_type == "segm" and "bbox" in record:
        out["bbox"] = record["bbox"]
    return out


def evaluate_results(
    ground_truth: CocoDataset,
    results: list[dict] | str | os.PathLike,
    iou_types: Sequence[str] = IOU_TYPES,
    oks_sigmas: Sequence[float] | None = None,
    image_ids: Sequence[int] | None = None,
) -> dict[str, dict[str, float]]:
    """``{iou_type: {"mAP", "AP50", "AP75", "AR", "num_results"}}`` for each requested type.

    ``results`` is a COCO results list or the path of a results file; each type is scored on the records that carry
    its field (``bbox``, ``segmentation``, ``keypoints``); a type with no such record scores 0 with
    ``num_results`` 0. ``image_ids`` restricts the evaluation (default: every ground-truth image).
    """
    iou_types = check_iou_types(iou_types)
    sigmas = check_sigmas(oks_sigmas)
    source = "results"
    if not isinstance(results, list):
        source = str(results)
        results = load_results(results)
    _check_results(results, ground_truth, source)
    index = ground_truth_index(ground_truth, image_ids)
    wanted = None if image_ids is None else {int(i) for i in image_ids}
    metrics: dict[str, dict[str, float]] = {}
    for iou_type in iou_types:
        chosen = [_prepared(r, iou_type, ground_truth) for r in results
                  if _RESULT_KEY[iou_type] in r and (wanted is None or int(r["image_id"]) in wanted)]
        metrics[iou_type] = {**cocoeval_metrics(index, chosen, iou_type, sigmas), "num_results": len(chosen)}
    return metrics


def format_metrics(metrics: dict[str, dict[str, Any]]) -> str:
    """A small fixed-width table: one row per iou type, one column per metric."""
    lines = [f"{'iou type':<10}" + "".join(f"{name:>8}" for name in METRICS) + f"{'results':>9}"]
    for iou_type, values in metrics.items():
        cells = "".join(f"{values[name]:>8.3f}" if not math.isnan(values[name]) else f"{'nan':>8}" for name in METRICS)
        lines.append(f"{iou_type:<10}{cells}{values.get('num_results', 0):>9}")
    return "\n".join(lines)


__all__ = ["EvaluationError", "IOU_TYPES", "METRICS", "check_iou_types", "check_sigmas", "cocoeval_metrics",
           "evaluate_results", "format_metrics", "ground_truth_index", "load_results"]
