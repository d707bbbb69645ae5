"""Animation success over a dataset (issue 4, item 2; paper, Section 5 and Table 2): detection -> crop ->
segmentation -> pose, every figure judged by :mod:`eval.criteria`.

Sources. The detector is a torch checkpoint (``.pth``), an ONNX model (``.onnx``), ``"gt"`` (ground-truth boxes
and masks: the criteria's own baseline), ``"gt-mask28"`` (ground-truth boxes, masks passed through a 28 x 28
grid as a Mask R-CNN mask head would give them: a stand-in when no detector is trained) or the detections of a
COCO results file (``results``). The pose model is a checkpoint, an ONNX model, ``"gt"`` or the keypoint records of
the results file. Detections scoring below ``criteria.detection.min_score`` are dropped. Models run top-down on the
detected box, as the paper's pipeline does.

Per figure (a non-crowd ground-truth annotation with a mask and keypoints):

- detection: the kept detections are assigned to the image's figures (each to the figure whose box holds most of
  it; one that overlaps no figure counts against every figure as a false detection) and judged with
  :func:`eval.criteria.detection_failures`; the figure's crop is its highest-scoring on-figure detection;
- segmentation, three choices, each judged with :func:`eval.criteria.segmentation_failures` in the image frame:
  ``maskrcnn`` (the detection's own mask, inside the crop), ``image_processing``
  (:func:`amateur_drawings.segment.image_processing.segment` on the crop) and ``selector``
  (:func:`amateur_drawings.segment.selector.select_mask` picks one of them per figure from the box, the joints and the masks);
- pose: the keypoints predicted on the crop, judged with :func:`eval.criteria.pose_failures`;
- all stages: the three together, per segmentation choice.

Without a detection every later stage fails with ``no_detection``. Outputs of a run (``out_dir``):
``records.jsonl`` (one line per figure: attributes, every reason, masks as RLE, keypoints), ``summary.json`` (rates,
reason counts, per-attribute rates), ``report.md``, ``evaluation.json`` (what was evaluated, its
``evaluation_id``) and ``success.json`` (the rates :func:`eval.tables.read_success` reads for Table 2, plus the
selector's beside them). Images are evaluated in parallel (spawned processes) and merged in dataset order, so the
results do not depend on ``workers``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np

from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.masks import mask_to_rle, polygons_to_mask, rle_to_mask
from amateur_drawings.coco.schema import NUM_KEYPOINTS
from amateur_drawings.datasets import load_dataset_image
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text
from amateur_drawings.coco.evaluation import EvaluationError, _check_results, load_results
from eval.criteria import SuccessCriteria, all_stages, detection_failures, mask_iou, pose_failures, \
    segmentation_failures
from eval.parallel import ordered_flat_map
from eval.segmentation_scoring import _flat_attributes, image_processing_method
from amateur_drawings.segment.selector import IMAGE_PROCESSING, MASKRCNN, SelectorParams, select_mask
from eval.tables import SUCCESS_FILE, SUCCESS_KEYS
from training.sweep_layout import RunLayout

__all__ = ["CHOICES", "GT", "GT_MASK28", "SuccessEvaluation", "evaluate_run", "evaluate_sweep", "load_records",
           "summarize_records", "success_rates"]

logger = logging.getLogger(__name__)

GT, GT_MASK28, RESULTS = "gt", "gt-mask28", "results"
SELECTOR = "selector"
#: The segmentation choices, in report order.
CHOICES: tuple[str, ...] = (MASKRCNN, IMAGE_PROCESSING, SELECTOR)
CHOICE_LABELS = {MASKRCNN: "Mask R-CNN mask", IMAGE_PROCESSING: "image-processing mask", SELECTOR: "selector"}
RECORDS_FILE, SUMMARY_FILE, REPORT_FILE, EVALUATION_FILE = "records.jsonl", "summary.json", "report.md", \
    "evaluation.json"
#: Paper, Table 2 (2,500 training images; 571 real drawings judged by eye), for the report.
PAPER_RATES = {"detection": 0.925, "segmentation_maskrcnn": 0.247, "segmentation_image_processing": 0.424,
               "pose": 0.902, "all_stages_maskrcnn": 0.233, "all_stages_image_processing": 0.394}


# --- sources --------------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class _Source:
    kind: str  # "gt", "gt-mask28", "results", "onnx", "torch"
    path: str | None = None


def _source(value: str | os.PathLike | None, role: str, allowed: tuple[str, ...]) -> _Source | None:
    if value is None:
        return None
    text = os.fspath(value)
    if text in allowed:
        return _Source(text)
    path = Path(text)
    if not path.is_file():
        raise EvaluationError(f"--{role} {text}: model file not found (or give one of {', '.join(allowed)})")
    return _Source("onnx" if path.suffix.lower() == ".onnx" else "torch", str(path))


@dataclasses.dataclass(frozen=True)
class _Job:
    annotations_path: str
    images_dir: str
    detector: _Source
    pose: _Source | None
    results_path: str | None
    criteria: SuccessCriteria
    selector: SelectorParams
    flip_test: bool


def _predictor(source: _Source, role: str, flip_test: bool = True, threads: int | None = None):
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
class _Worker:
    """What one process needs to evaluate images: the job, the dataset, the predictors, the results by image."""

    job: _Job
    dataset: CocoDataset
    detector: Any
    pose: Any
    results: dict[int, list[dict]]
    results_have_masks: bool


#: The evaluating process's state (spawned workers each build their own in :func:`_worker_init`).
_WORKER: _Worker | None = None


def _worker_init(job: _Job, single_threaded: bool = False) -> None:
    global _WORKER
    threads = None
    if single_threaded:  # one process per core; library threads would only contend
        cv2.setNumThreads(1)
        threads = 1
    by_image: dict[int, list[dict]] = defaultdict(list)
    if job.results_path is not None:
        for record in load_results(job.results_path):
            by_image[int(record.get("image_id", -1))].append(record)
    _WORKER = _Worker(
        job=job, dataset=load_coco(job.annotations_path),
        detector=_predictor(job.detector, "detector", threads=threads),
        pose=None if job.pose is None else _predictor(job.pose, "pose", job.flip_test, threads),
        results=by_image,
        results_have_masks=any("segmentation" in r for records in by_image.values() for r in records),
    )


# --- detection ------------------------------------------------------------------------------------------------------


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


def _detections(image_id: int, image: np.ndarray, figures: list) -> list[dict]:
    """``[{"box": xyxy, "score", "mask": bool (H, W) or None}]`` of one image, before the score threshold."""
    job: _Job = _WORKER.job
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
        for record in _WORKER.results.get(image_id, []):
            if "bbox" not in record:
                continue
            x, y, w, h = (float(v) for v in record["bbox"])
            mask = _result_mask(record.get("segmentation"), height, width)
            out.append({"box": np.array([x, y, x + w, y + h]), "score": float(record.get("score", 1.0)),
                        "mask": None if mask is None or mask.shape != (height, width) else mask})
        return out
    detections = _WORKER.detector(image)
    return [{"box": detections.boxes_xyxy[i], "score": float(detections.scores[i]), "mask": detections.mask(i)}
            for i in range(len(detections))]


def _inside_fraction(box: np.ndarray, target: np.ndarray) -> float:
    area = max(0.0, box[2] - box[0]) * max(0.0, box[3] - box[1])
    inter = max(0.0, min(box[2], target[2]) - max(box[0], target[0])) * \
        max(0.0, min(box[3], target[3]) - max(box[1], target[1]))
    return 0.0 if area <= 0 else inter / area


def _mask_box(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64)


def _assign(detections: list[dict], gt_boxes: list[np.ndarray]) -> list[list[dict]]:
    """Each detection to the figure whose box holds most of it; one overlapping none goes to every figure."""
    assigned: list[list[dict]] = [[] for _ in gt_boxes]
    for detection in detections:
        overlaps = [_inside_fraction(detection["box"], box) for box in gt_boxes]
        if not overlaps or max(overlaps) <= 0:
            for group in assigned:
                group.append(detection)
        else:
            assigned[int(np.argmax(overlaps))].append(detection)
    return assigned


# --- pose -----------------------------------------------------------------------------------------------------------


def _pose_on_box(image: np.ndarray, box_xyxy: np.ndarray) -> np.ndarray:
    """``(17, 3)`` x, y, score predicted by the pose model on the crop of ``box_xyxy``."""
    box_xywh = np.array([box_xyxy[0], box_xyxy[1], box_xyxy[2] - box_xyxy[0], box_xyxy[3] - box_xyxy[1]])
    return _WORKER.pose(image, box_xywh)


def _pose_from_results(image_id: int, gt_box: np.ndarray) -> np.ndarray | None:
    """The image's keypoint result with most of its points in the figure's box (ties: higher score)."""
    best, best_key = None, None
    for record in _WORKER.results.get(image_id, []):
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


def _predicted_keypoints(image: np.ndarray, box: np.ndarray | None, image_id: int, gt_keypoints: np.ndarray,
                         gt_box: np.ndarray) -> np.ndarray | None:
    """``(17, 3)`` of the pose source: a model runs on the detected box (none without one), ground truth and
    results files do not need it."""
    job: _Job = _WORKER.job
    if job.pose is None:
        return None
    if job.pose.kind == GT:
        keypoints = gt_keypoints.copy()
        keypoints[:, 2] = (gt_keypoints[:, 2] > 0).astype(np.float64)
        return keypoints
    if job.pose.kind == RESULTS:
        return _pose_from_results(image_id, gt_box)
    return None if box is None else _pose_on_box(image, box)


# --- one image ------------------------------------------------------------------------------------------------------


def _figures(dataset: CocoDataset, record) -> list:
    out = []
    for row in dataset.annotation_rows(record.id):
        annotation = dataset.annotation_at(int(row))
        if annotation.iscrowd or not annotation.has_mask or annotation.keypoints is None:
            continue
        mask = annotation.mask(record.height, record.width)
        if mask.any():
            out.append((annotation, mask))
    return out


def _crop_mask(mask: np.ndarray, crop: tuple[int, int, int, int]) -> np.ndarray:
    x0, y0, x1, y1 = crop
    out = np.zeros_like(mask, dtype=bool)
    out[y0:y1, x0:x1] = mask[y0:y1, x0:x1]
    return out


def _roi(gt_mask: np.ndarray, pred: np.ndarray, keypoints: np.ndarray, pad: int = 2) -> tuple[slice, slice]:
    """Rows and columns holding both masks and the labelled joints, plus ``pad`` background pixels.

    Every distance the segmentation criteria measure runs between pixels of the two masks and the joints, so
    judging inside this window gives exactly the full-frame result (at a fraction of the distance transforms)."""
    height, width = gt_mask.shape
    rows = np.flatnonzero(gt_mask.any(axis=1) | pred.any(axis=1))
    cols = np.flatnonzero(gt_mask.any(axis=0) | pred.any(axis=0))
    y0, y1, x0, x1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    labelled = keypoints[keypoints[:, 2] > 0]
    if len(labelled):
        xs = np.clip(np.round(labelled[:, 0] - 0.5), 0, width - 1)
        ys = np.clip(np.round(labelled[:, 1] - 0.5), 0, height - 1)
        x0, x1 = min(x0, int(xs.min())), max(x1, int(xs.max()) + 1)
        y0, y1 = min(y0, int(ys.min())), max(y1, int(ys.max()) + 1)
    return slice(max(0, y0 - pad), min(height, y1 + pad)), slice(max(0, x0 - pad), min(width, x1 + pad))


def _job_choices() -> tuple[str, ...]:
    """The segmentation choices of this run: without detector masks (a results file of boxes only), only the
    image-processing mask is judged."""
    if _WORKER.job.detector.kind == RESULTS and not _WORKER.results_have_masks:
        return (IMAGE_PROCESSING,)
    return CHOICES


def _judge_mask(pred: np.ndarray | None, gt_mask: np.ndarray, gt_keypoints: np.ndarray, criteria) -> dict:
    if pred is None:
        return {"success": False, "reasons": ["no_detection"], "iou": 0.0, "rle": None}
    rows, cols = _roi(gt_mask, pred, gt_keypoints)
    keypoints = gt_keypoints.copy()
    keypoints[:, 0] -= cols.start
    keypoints[:, 1] -= rows.start
    reasons = segmentation_failures(np.ascontiguousarray(pred[rows, cols]), np.ascontiguousarray(gt_mask[rows, cols]),
                                    keypoints, criteria.segmentation)
    return {"success": not reasons, "reasons": reasons, "iou": round(mask_iou(pred, gt_mask), 6),
            "rle": mask_to_rle(pred)}


def _evaluate_image(image_id: int) -> list[dict]:
    job: _Job = _WORKER.job
    dataset: CocoDataset = _WORKER.dataset
    criteria = job.criteria
    record = dataset.image(image_id)
    figures = _figures(dataset, record)
    if not figures:
        return []
    base_attributes = _flat_attributes(record.attributes)
    try:
        image = load_dataset_image(dataset, job.images_dir, image_id)
    except AmateurDrawingsError as error:
        message = f"image_error: {error}"[:300]
        choices = _job_choices()
        return [{"image_id": record.id, "annotation_id": a.id, "file_name": record.file_name,
                 "attributes": {**base_attributes, **_flat_attributes(a.extra.get("attributes") or {})},
                 "detection": {"success": False, "reasons": [message], "box": None, "score": None, "num_kept": 0},
                 "segmentation": {c: {"success": False, "reasons": [message], "iou": 0.0, "rle": None}
                                  for c in choices},
                 "pose": None if job.pose is None else {"success": False, "reasons": [message], "keypoints": None},
                 "all_stages": {} if job.pose is None else {c: False for c in choices}} for a, _ in figures]
    height, width = image.shape[:2]
    kept = [d for d in _detections(image_id, image, figures) if d["score"] >= criteria.detection.min_score]
    gt_boxes = [_mask_box(mask) for _, mask in figures]
    groups = _assign(kept, gt_boxes)
    has_maskrcnn = MASKRCNN in _job_choices()
    out = []
    for (annotation, gt_mask), gt_box, group in zip(figures, gt_boxes, groups):
        gt_keypoints = annotation.keypoints
        attributes = {**base_attributes, **_flat_attributes(annotation.extra.get("attributes") or {})}
        boxes = np.array([d["box"] for d in group], np.float64).reshape(-1, 4)
        detection_reasons = detection_failures(boxes, gt_mask=gt_mask, criteria=criteria.detection)
        minimum = criteria.detection.on_figure_min_fraction
        on_figure = [d for d in group if _inside_fraction(d["box"], gt_box) >= minimum]
        chosen = max(on_figure, key=lambda d: d["score"]) if on_figure else None
        entry: dict = {"image_id": record.id, "annotation_id": annotation.id, "file_name": record.file_name,
                       "width": width, "height": height, "attributes": attributes}
        entry["detection"] = {"success": not detection_reasons, "reasons": detection_reasons,
                              "box": None if chosen is None else [round(float(v), 3) for v in chosen["box"]],
                              "score": None if chosen is None else round(chosen["score"], 6), "num_kept": len(group)}
        predicted_keypoints = _predicted_keypoints(image, None if chosen is None else chosen["box"], record.id,
                                                   gt_keypoints, gt_box)
        segmentation: dict = {}
        if chosen is None:
            for choice in CHOICES:
                segmentation[choice] = _judge_mask(None, gt_mask, gt_keypoints, criteria)
        else:
            box = chosen["box"]
            x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
            x1, y1 = min(width, int(np.ceil(box[2]))), min(height, int(np.ceil(box[3])))
            ip_mask = np.zeros((height, width), bool)
            if x1 - x0 >= 3 and y1 - y0 >= 3:
                ip_mask[y0:y1, x0:x1] = image_processing_method(np.ascontiguousarray(image[y0:y1, x0:x1]),
                                                                (x0, y0, x1 - x0, y1 - y0),
                                                                params=criteria.image_processing) > 0
            mr_mask = None if chosen["mask"] is None else _crop_mask(chosen["mask"], (x0, y0, x1, y1))
            local_keypoints = None
            if predicted_keypoints is not None:  # the selector sees the crop
                local_keypoints = predicted_keypoints.copy()
                local_keypoints[:, 0] -= x0
                local_keypoints[:, 1] -= y0
            choice, why, features = select_mask(
                ip_mask[y0:y1, x0:x1], None if mr_mask is None else mr_mask[y0:y1, x0:x1],
                (box[0] - x0, box[1] - y0, box[2] - x0, box[3] - y0), local_keypoints, job.selector)
            segmentation[IMAGE_PROCESSING] = _judge_mask(ip_mask, gt_mask, gt_keypoints, criteria)
            segmentation[MASKRCNN] = _judge_mask(mr_mask, gt_mask, gt_keypoints, criteria) if mr_mask is not None \
                else {"success": False, "reasons": ["no_mask"], "iou": 0.0, "rle": None}
            picked = segmentation[choice]
            segmentation[SELECTOR] = {"success": picked["success"], "reasons": picked["reasons"], "iou": picked["iou"],
                                      "rle": None, "choice": choice, "why": why, "features": features}
        entry["segmentation"] = segmentation
        if not has_maskrcnn:
            segmentation.pop(MASKRCNN, None)
            segmentation.pop(SELECTOR, None)
        if job.pose is None:
            entry["pose"] = None
        else:
            if predicted_keypoints is None:
                pose_reasons = ["no_detection"] if chosen is None else ["no_keypoints"]
            else:
                pose_reasons = pose_failures(predicted_keypoints, gt_keypoints, gt_mask, criteria=criteria.pose)
            entry["pose"] = {"success": not pose_reasons, "reasons": pose_reasons,
                             "keypoints": None if predicted_keypoints is None
                             else [round(float(v), 3) for v in predicted_keypoints.reshape(-1)]}
        entry["all_stages"] = {}
        if entry["pose"] is not None:
            for choice, judged in segmentation.items():
                combined = all_stages(detection_reasons, judged["reasons"], entry["pose"]["reasons"])
                entry["all_stages"][choice] = combined["all"]
        out.append(entry)
    return out


# --- summary --------------------------------------------------------------------------------------------------------


def _stage_values(record: dict) -> dict[str, bool]:
    """``{rate key: success}`` of one record (the keys of Table 2 plus the selector's)."""
    values = {"detection": record["detection"]["success"]}
    for choice, judged in record["segmentation"].items():
        values[f"segmentation_{choice}"] = judged["success"]
    if record.get("pose") is not None:
        values["pose"] = record["pose"]["success"]
    for choice, success in record.get("all_stages", {}).items():
        values[f"all_stages_{choice}"] = success
    return values


def _rates(records: list[dict]) -> dict[str, float]:
    sums: dict[str, list[bool]] = defaultdict(list)
    for record in records:
        for key, value in _stage_values(record).items():
            sums[key].append(bool(value))
    return {key: float(np.mean(values)) for key, values in sums.items()}


def _reason_counts(records: list[dict]) -> dict[str, dict[str, int]]:
    counts: dict[str, Counter] = defaultdict(Counter)
    for record in records:
        counts["detection"].update(r.split(":")[0] for r in record["detection"]["reasons"])
        for choice, judged in record["segmentation"].items():
            counts[f"segmentation_{choice}"].update(r.split(":")[0] for r in judged["reasons"])
        if record.get("pose") is not None:
            counts["pose"].update(r.split(":")[0] for r in record["pose"]["reasons"])
    return {stage: dict(sorted(c.items(), key=lambda item: (-item[1], item[0]))) for stage, c in counts.items()}


def summarize_records(records: list[dict]) -> dict:
    """Rates, reason counts, selector choices and per-attribute rates of a run's records."""
    choices = Counter(r["segmentation"][SELECTOR]["choice"] for r in records if "choice" in r["segmentation"].get(
        SELECTOR, {}))
    groups: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for record in records:
        for attribute, value in record["attributes"].items():
            groups[attribute][str(value)].append(record)
    return {
        "num_images": len({r["image_id"] for r in records}), "num_figures": len(records), "rates": _rates(records),
        "reasons": _reason_counts(records), "selector_choices": dict(choices),
        "by_attribute": {attribute: {value: {"figures": len(members), "rates": _rates(members)}
                                     for value, members in sorted(values.items())}
                         for attribute, values in sorted(groups.items())},
    }


def success_rates(summary: dict) -> dict:
    """The ``success.json`` content: Table 2's rates (:data:`eval.tables.SUCCESS_KEYS`), the selector's beside."""
    rates = summary["rates"]
    return {"rates": {key: rates[key] for key in SUCCESS_KEYS if key in rates},
            "selector_rates": {key: rates[key] for key in ("segmentation_selector", "all_stages_selector")
                               if key in rates},
            "num_images": summary["num_images"], "num_figures": summary["num_figures"]}


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f}%"


def _markdown(summary: dict, evaluation: dict) -> str:
    rates = summary["rates"]
    lines = ["# Animation success (paper, Section 5, Table 2)", "",
             f"Detector `{evaluation['detector']}`, pose `{evaluation['pose']}`; {summary['num_figures']} figures "
             f"in {summary['num_images']} images of `{evaluation['annotations']}`.", "",
             "| stage | " + " | ".join(CHOICE_LABELS[c] for c in CHOICES) + " | paper (real data, 2,500 train) |",
             "|---|---|---|---|---|"]
    for stage, label in (("detection", "detection"), ("segmentation", "segmentation"), ("pose", "pose"),
                         ("all_stages", "all stages")):
        if stage in ("detection", "pose"):
            cells = [_pct(rates.get(stage))] * len(CHOICES)
            paper = _pct(PAPER_RATES.get(stage))
        else:
            cells = [_pct(rates.get(f"{stage}_{c}")) for c in CHOICES]
            paper = f"{_pct(PAPER_RATES[f'{stage}_maskrcnn'])} / {_pct(PAPER_RATES[f'{stage}_image_processing'])}"
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {paper} |")
    if summary["selector_choices"]:
        choices = sorted(summary["selector_choices"].items())
        lines += ["", "Selector choices: " + ", ".join(f"{k} {v}" for k, v in choices)]
    lines += ["", "## Failure reasons (figures failing for each; a figure can fail for several)", ""]
    for stage, counts in summary["reasons"].items():
        lines.append(f"- {stage}: " + (", ".join(f"{k} {v}" for k, v in counts.items()) or "none"))
    keys = [k for k in ("detection", "segmentation_maskrcnn", "segmentation_image_processing",
                        "segmentation_selector", "pose", "all_stages_maskrcnn", "all_stages_image_processing",
                        "all_stages_selector") if k in rates]
    lines += ["", "## By attribute", "", "| attribute | value | figures | " + " | ".join(keys) + " |",
              "|---|---|---|" + "---|" * len(keys)]
    for attribute, values in summary["by_attribute"].items():
        for value, entry in values.items():
            lines.append(f"| {attribute} | {value} | {entry['figures']} | "
                         + " | ".join(_pct(entry["rates"].get(k)) for k in keys) + " |")
    return "\n".join(lines) + "\n"


# --- the run --------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class SuccessEvaluation:
    records: list[dict]
    summary: dict
    evaluation: dict
    paths: dict[str, Path]


def _file_stamp(path: str | None) -> dict | None:
    if path is None or not Path(path).is_file():
        return None
    stat = Path(path).stat()
    return {"path": str(Path(path).resolve()), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def _inputs(annotations, images_dir, detector, pose, results, ids, criteria, selector, flip_test) -> dict:
    return {
        "annotations": _file_stamp(str(annotations)), "images_dir": str(Path(images_dir).resolve()),
        "detector": detector if detector in (GT, GT_MASK28, None) else _file_stamp(str(detector)),
        "pose": pose if pose in (GT, None) else _file_stamp(str(pose)),
        "results": _file_stamp(None if results is None else str(results)),
        "image_ids_sha256": hashlib.sha256(json.dumps(sorted(ids)).encode()).hexdigest(),
        "criteria": criteria.model_dump(mode="json"), "selector": selector.model_dump(mode="json"),
        "flip_test": flip_test,
    }


def _image_ids(dataset: CocoDataset, image_ids: Sequence[int] | str | os.PathLike | None) -> list[int]:
    if image_ids is None:
        return dataset.image_ids
    if isinstance(image_ids, (str, os.PathLike)):
        from amateur_drawings.dataset_tools.splits import load_split

        return list(load_split(image_ids, dataset.image_ids).image_ids)
    ids = [int(i) for i in image_ids]
    missing = [i for i in ids if not dataset.has_image(i)]
    if missing:
        raise EvaluationError(f"image_ids: {len(missing)} id(s) not in {dataset.source}, e.g. {missing[:5]}")
    return ids


def evaluate_run(
    out_dir: str | os.PathLike,
    annotations: str | os.PathLike,
    images_dir: str | os.PathLike,
    detector: str | os.PathLike | None = None,
    pose: str | os.PathLike | None = None,
    results: str | os.PathLike | None = None,
    image_ids: Sequence[int] | str | os.PathLike | None = None,
    criteria: SuccessCriteria = SuccessCriteria(),
    workers: int = 1,
    selector: SelectorParams = SelectorParams(),
    flip_test: bool = True,
) -> SuccessEvaluation:
    """Evaluate one run (see the module docstring) and write its files into ``out_dir``.

    ``detector``: a ``.pth``/``.onnx`` path, ``"gt"`` or ``"gt-mask28"``; None takes the detections of
    ``results``. ``pose``: a path or ``"gt"``; None takes ``results``' keypoint records (no pose stage when there
    are none). ``image_ids``: ids, a split manifest path (e.g. ``splits/val.json``) or None for every image.
    """
    annotations, images_dir = Path(annotations), Path(images_dir)
    if not annotations.is_file():
        raise EvaluationError(f"{annotations}: annotations file not found")
    if not images_dir.is_dir():
        raise EvaluationError(f"{images_dir}: images folder not found")
    if detector is None and results is None:
        raise EvaluationError("eval success: give a detector (checkpoint, ONNX, 'gt') or a results file")
    detector_source = _source(detector, "detector", (GT, GT_MASK28)) if detector is not None else _Source(RESULTS)
    pose_source = _source(pose, "pose", (GT,)) if pose is not None else None
    if results is not None:
        result_records = load_results(results)  # a clear error now, not in a worker
        if pose_source is None and any("keypoints" in r for r in result_records):
            pose_source = _Source(RESULTS)
    dataset = load_coco(annotations)
    if results is not None:
        _check_results(result_records, dataset, str(results))
        for index, record in enumerate(result_records):
            if "bbox" in record and (not isinstance(record["bbox"], list) or len(record["bbox"]) != 4):
                raise EvaluationError(f"{results}: result {index}: bbox must be [x, y, w, h], got {record['bbox']!r}")
    ids = _image_ids(dataset, image_ids)
    job = _Job(str(annotations), str(images_dir), detector_source, pose_source,
               None if results is None else str(results), criteria, selector, flip_test)
    started = time.perf_counter()
    if workers > 1 and len(ids) > 1:
        _predictor(detector_source, "detector")  # a wrong model type fails here, once, not in every worker
        if pose_source is not None:
            _predictor(pose_source, "pose")
    records: list[dict] = ordered_flat_map(_evaluate_image, ids, _worker_init, job, workers, chunks_per_worker=16,
                                                  desc="eval success")
    seconds = time.perf_counter() - started
    summary = summarize_records(records)
    inputs = _inputs(annotations, images_dir, detector, pose, results, ids, criteria, selector, flip_test)
    evaluation_id = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:16]
    evaluation = {"evaluation_id": evaluation_id, "annotations": str(annotations), "images_dir": str(images_dir),
                  "detector": str(detector) if detector is not None else f"results:{results}",
                  "pose": str(pose) if pose is not None else (f"results:{results}" if pose_source else "none"),
                  "num_images": len(ids), "seconds": round(seconds, 3), "workers": workers}
    out = Path(out_dir)
    paths = {
        "records": atomic_write_text(out / RECORDS_FILE, "".join(json.dumps(r, sort_keys=True) + "\n"
                                                                  for r in records)),
        "summary": atomic_write_json(out / SUMMARY_FILE, {**summary, "paper_rates": PAPER_RATES}, indent=1),
        "report": atomic_write_text(out / REPORT_FILE, _markdown(summary, evaluation)),
        "evaluation": atomic_write_json(out / EVALUATION_FILE, evaluation, indent=1),
    }
    paths["success"] = atomic_write_json(out / SUCCESS_FILE, {**success_rates(summary), "evaluation_id": evaluation_id,
                                                              "inputs": inputs}, indent=1)  # last: marks it complete
    logger.info("success evaluation of %d figures in %.1f s -> %s", len(records), seconds, out)
    return SuccessEvaluation(records, summary, evaluation, paths)


def load_records(eval_dir: str | os.PathLike) -> tuple[dict, list[dict]]:
    """``(evaluation.json, records)`` of an evaluation folder written by :func:`evaluate_run`."""
    folder = Path(eval_dir)
    evaluation_path, records_path = folder / EVALUATION_FILE, folder / RECORDS_FILE
    for path in (evaluation_path, records_path):
        if not path.is_file():
            raise EvaluationError(f"{path}: not found; is {folder} an `eval success` output folder?")
    try:
        evaluation = json.loads(evaluation_path.read_text(encoding="utf-8"))
        records = [json.loads(line) for line in records_path.read_text(encoding="utf-8").splitlines() if line.strip()]
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise EvaluationError(f"{folder}: unreadable evaluation files: {error}") from None
    if "evaluation_id" not in evaluation:
        raise EvaluationError(f"{evaluation_path}: field 'evaluation_id' is missing")
    return evaluation, records


# --- a whole sweep --------------------------------------------------------------------------------------------------


def _sweep_defaults(sweep_dir: Path) -> tuple[str | None, str | None, str | None]:
    """``(annotations, images_dir, val split)`` recorded by the sweep (``config.resolved.yaml``, ``splits/``)."""
    from training.sweep_layout import SweepLayout

    layout = SweepLayout(sweep_dir)
    annotations = images_dir = None
    config_path = layout.resolved_config
    splits_dir = layout.splits_dir
    if config_path.is_file():
        from amateur_drawings.config.loader import read_yaml_file

        tree = read_yaml_file(config_path) or {}
        if not isinstance(tree, dict):
            raise EvaluationError(f"{config_path}: expected a mapping of config keys")
        annotations, images_dir = tree.get("annotations"), tree.get("images_dir")
        if tree.get("splits_dir"):
            splits_dir = Path(tree["splits_dir"])
    split = splits_dir / layout.val_split.name
    return annotations, images_dir, str(split) if split.is_file() else None


def evaluate_sweep(
    sweep_dir: str | os.PathLike,
    annotations: str | os.PathLike | None = None,
    images_dir: str | os.PathLike | None = None,
    image_ids: Sequence[int] | str | os.PathLike | None = None,
    criteria: SuccessCriteria = SuccessCriteria(),
    workers: int = 1,
    force: bool = False,
    checkpoint: str = RunLayout.BEST,
) -> list[dict]:
    """Evaluate every (training set, seed) of a finished sweep: ``detector/<set>/seed_<s>/best.pth`` with
    ``pose/<set>/seed_<s>/best.pth`` (a missing one: that stage is not judged and ground truth stands in), into
    ``SWEEP_DIR/success/<set>/seed_<s>/`` with its ``success.json``. Resumable: a run whose ``success.json`` was
    written from the same inputs (checkpoint files, annotations, image ids, criteria) is skipped. Defaults come from
    the sweep's ``config.resolved.yaml`` and ``splits/val.json``. Returns one ``{"train_set", "seed", "out_dir",
    "status"}`` per run."""
    from training.sweep_layout import SweepLayout, train_set_sort_key

    sweep_dir = Path(sweep_dir)
    layout = SweepLayout(sweep_dir)
    if not sweep_dir.is_dir():
        raise EvaluationError(f"{sweep_dir}: sweep folder not found")
    default_annotations, default_images, default_split = _sweep_defaults(sweep_dir)
    annotations = annotations or default_annotations
    images_dir = images_dir or default_images
    image_ids = image_ids if image_ids is not None else default_split
    if annotations is None or images_dir is None:
        raise EvaluationError(f"{sweep_dir}: no config.resolved.yaml naming annotations and images_dir; "
                              "give --annotations and --images")
    if not Path(annotations).is_file():
        raise EvaluationError(f"{annotations}: annotations file not found")
    ids = _image_ids(load_coco(annotations), image_ids)
    pairs: dict[tuple[int | str, int], dict[str, Path]] = defaultdict(dict)
    for run in layout.runs():
        path = run.work_dir / checkpoint
        if path.is_file():
            pairs[(run.size, run.seed)][run.task] = path
    report = []
    for (size, seed), models in sorted(pairs.items(), key=lambda item: (train_set_sort_key(item[0][0]), item[0][1])):
        out = layout.success_dir(size, seed)
        train_set = out.parent.name
        detector = str(models.get("detector", GT))
        pose = str(models["pose"]) if "pose" in models else GT
        wanted = _inputs(Path(annotations), Path(images_dir), detector, pose, None, ids, criteria, SelectorParams(),
                         True)
        existing = out / SUCCESS_FILE
        if not force and existing.is_file():
            try:
                if json.loads(existing.read_text(encoding="utf-8")).get("inputs") == wanted:
                    report.append({"train_set": train_set, "seed": seed, "out_dir": str(out), "status": "up to date"})
                    continue
            except (json.JSONDecodeError, UnicodeDecodeError):
                pass
        logger.info("success evaluation: %s seed %d (detector %s, pose %s)", train_set, seed, detector, pose)
        evaluation = evaluate_run(out, annotations, images_dir, detector=detector, pose=pose, image_ids=ids,
                                  criteria=criteria, workers=workers)
        if "detector" not in models or "pose" not in models:  # ground truth stood in: keep only the judged stages
            content = json.loads(evaluation.paths["success"].read_text(encoding="utf-8"))
            judged = set()
            if "detector" in models:
                judged |= {"detection", "segmentation_maskrcnn", "segmentation_image_processing"}
            if "pose" in models:
                judged |= {"pose"}
            content["rates"] = {k: v for k, v in content["rates"].items() if k in judged}
            content["selector_rates"] = {k: v for k, v in content["selector_rates"].items()
                                         if "detector" in models and k.startswith("segmentation")}
            content["ground_truth_stands_in_for"] = [t for t in ("detector", "pose") if t not in models]
            atomic_write_json(evaluation.paths["success"], content, indent=1)
        report.append({"train_set": train_set, "seed": seed, "out_dir": str(out), "status": "evaluated"})
    return report
