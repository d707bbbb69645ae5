"""Matching and judging of ``eval success``: each image's kept detections assigned to its figures, each figure's
crop segmented three ways (the Mask R-CNN mask, the image-processing mask, the selector's pick) and posed, and every
stage judged by :mod:`eval.criteria`. :func:`evaluate_image` runs in the pool's processes (:mod:`eval.success.pool`)."""

from __future__ import annotations

import numpy as np

from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.masks import mask_to_rle
from amateur_drawings.datasets import load_dataset_image
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.segment.selector import IMAGE_PROCESSING, MASKRCNN, select_mask
from eval.criteria import all_stages, detection_failures, mask_iou, pose_failures, segmentation_failures
from eval.segmentation_scoring import _flat_attributes, image_processing_method
from eval.success.names import CHOICES, SELECTOR
from eval.success import pool


def inside_fraction(box: np.ndarray, target: np.ndarray) -> float:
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
        overlaps = [inside_fraction(detection["box"], box) for box in gt_boxes]
        if not overlaps or max(overlaps) <= 0:
            for group in assigned:
                group.append(detection)
        else:
            assigned[int(np.argmax(overlaps))].append(detection)
    return assigned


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


def evaluate_image(image_id: int) -> list[dict]:
    state = pool.worker()
    job, dataset = state.job, state.dataset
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
        choices = pool.segmentation_choices()
        return [{"image_id": record.id, "annotation_id": a.id, "file_name": record.file_name,
                 "attributes": {**base_attributes, **_flat_attributes(a.extra.get("attributes") or {})},
                 "detection": {"success": False, "reasons": [message], "box": None, "score": None, "num_kept": 0},
                 "segmentation": {c: {"success": False, "reasons": [message], "iou": 0.0, "rle": None}
                                  for c in choices},
                 "pose": None if job.pose is None else {"success": False, "reasons": [message], "keypoints": None},
                 "all_stages": {} if job.pose is None else {c: False for c in choices}} for a, _ in figures]
    height, width = image.shape[:2]
    kept = [d for d in pool.detections(image_id, image, figures) if d["score"] >= criteria.detection.min_score]
    gt_boxes = [_mask_box(mask) for _, mask in figures]
    groups = _assign(kept, gt_boxes)
    has_maskrcnn = MASKRCNN in pool.segmentation_choices()
    out = []
    for (annotation, gt_mask), gt_box, group in zip(figures, gt_boxes, groups):
        gt_keypoints = annotation.keypoints
        attributes = {**base_attributes, **_flat_attributes(annotation.extra.get("attributes") or {})}
        boxes = np.array([d["box"] for d in group], np.float64).reshape(-1, 4)
        detection_reasons = detection_failures(boxes, gt_mask=gt_mask, criteria=criteria.detection)
        minimum = criteria.detection.on_figure_min_fraction
        on_figure = [d for d in group if inside_fraction(d["box"], gt_box) >= minimum]
        chosen = max(on_figure, key=lambda d: d["score"]) if on_figure else None
        entry: dict = {"image_id": record.id, "annotation_id": annotation.id, "file_name": record.file_name,
                       "width": width, "height": height, "attributes": attributes}
        entry["detection"] = {"success": not detection_reasons, "reasons": detection_reasons,
                              "box": None if chosen is None else [round(float(v), 3) for v in chosen["box"]],
                              "score": None if chosen is None else round(chosen["score"], 6), "num_kept": len(group)}
        predicted_keypoints = pool.predicted_keypoints(image, None if chosen is None else chosen["box"], record.id,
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
