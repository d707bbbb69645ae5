"""Predictions of a torch checkpoint or an exported ONNX model over a dataset, as a COCO results list.

Detector: one record per detection with ``bbox`` (COCO ``[x, y, w, h]``) and ``segmentation`` (compressed RLE,
``counts`` a str, the mask thresholded at 0.5), run on each image at its own size. Pose: the paper's top-down
setting with ground-truth boxes (mmpose's COCO evaluation): one crop per annotated figure (non-crowd, positive box,
at least one labelled keypoint), keypoints mapped back to the image, the instance score the mean keypoint score.
The flip test (``flip_test``) averages with the mirrored crop's heatmaps, channels swapped by ``flip_index``.

The ONNX path follows the contract of :mod:`training.export` (README, "Exporting models to ONNX") and needs only
numpy, OpenCV and onnxruntime; the torch path reuses :func:`training.models.predict_keypoints`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.masks import mask_to_rle
from amateur_drawings.coco.schema import CATEGORY_ID
from amateur_drawings.datasets import load_dataset_image
from amateur_drawings.datasets.heatmaps import (
    box_to_center_scale,
    crop_affine,
    crop_to_image,
    heatmaps_to_keypoints,
    normalize_image,
    warp_crop,
)
from amateur_drawings.onnx_metadata import MASK_THRESHOLD, read_metadata


def detection_results(image_id: int, boxes_xyxy: np.ndarray, scores: np.ndarray, masks: np.ndarray) -> list[dict]:
    """Records of one image's detections: ``boxes_xyxy`` ``(N, 4)``, ``scores`` ``(N,)``, bool ``masks`` ``(N, H, W)``."""
    records = []
    for box, score, mask in zip(np.asarray(boxes_xyxy, dtype=np.float64), scores, masks):
        records.append({
            "image_id": int(image_id), "category_id": CATEGORY_ID, "score": float(score),
            "bbox": [float(box[0]), float(box[1]), float(box[2] - box[0]), float(box[3] - box[1])],
            "segmentation": mask_to_rle(np.asarray(mask, dtype=bool)),
        })
    return records


def pose_rows(dataset: CocoDataset, image_ids: Sequence[int]) -> np.ndarray:
    """Annotation rows scored by the pose evaluation, in image order (the rows ``DrawingsPoseDataset`` keeps)."""
    table = dataset.annotations
    rows = np.concatenate([dataset.annotation_rows(i) for i in image_ids] or [np.zeros(0, np.int64)]).astype(np.int64)
    labelled = (table.keypoints[rows, :, 2] > 0).any(axis=1) & table.has_keypoints[rows]
    sized = (table.bbox_xywh[rows, 2] > 0) & (table.bbox_xywh[rows, 3] > 0)
    return rows[labelled & sized & ~table.iscrowd[rows]]


def keypoint_result(image_id: int, keypoints_xy: np.ndarray, scores: np.ndarray) -> dict:
    keypoints = np.concatenate([keypoints_xy[:, :2], scores[:, None]], axis=1)
    return {"image_id": int(image_id), "category_id": CATEGORY_ID,
            "keypoints": keypoints.reshape(-1).astype(float).tolist(), "score": float(np.mean(scores))}


def _ids(dataset: CocoDataset, image_ids: Sequence[int] | None) -> list[int]:
    return dataset.image_ids if image_ids is None else [int(i) for i in image_ids]


# --- torch checkpoints ---------------------------------------------------------------------------------------------


def predict_checkpoint(
    checkpoint: str | os.PathLike, dataset: CocoDataset, images_dir: str | os.PathLike,
    image_ids: Sequence[int] | None = None, flip_test: bool = True, device: str = "cpu", batch_size: int = 8,
) -> tuple[str, list[dict]]:
    """``(task, results)`` of a ``training.models`` checkpoint (detector or pose) over ``image_ids``."""
    from training.models import load_model_from_checkpoint

    task, model, config = load_model_from_checkpoint(checkpoint)
    model.to(device)
    if task == "detector":
        return task, predict_detector_torch(model, dataset, images_dir, image_ids, device)
    return task, predict_pose_torch(model, config.input_size_wh, dataset, images_dir, image_ids, flip_test, device,
                                    batch_size)


def predict_detector_torch(model, dataset: CocoDataset, images_dir: str | os.PathLike,
                           image_ids: Sequence[int] | None = None, device: str = "cpu") -> list[dict]:
    import torch

    model.eval()
    results: list[dict] = []
    with torch.no_grad():
        for image_id in _ids(dataset, image_ids):
            pixels = load_dataset_image(dataset, images_dir, image_id)
            image = torch.from_numpy(np.ascontiguousarray(pixels.transpose(2, 0, 1))).float().div(255.0)
            output = model([image.to(device)])[0]
            masks = (output["masks"][:, 0] > MASK_THRESHOLD).cpu().numpy()
            results += detection_results(image_id, output["boxes"].cpu().numpy(), output["scores"].cpu().numpy(),
                                         masks)
    return results


def predict_pose_torch(model, input_size_wh: tuple[int, int], dataset: CocoDataset, images_dir: str | os.PathLike,
                       image_ids: Sequence[int] | None = None, flip_test: bool = True, device: str = "cpu",
                       batch_size: int = 8) -> list[dict]:
    import torch

    from training.models import predict_keypoints

    crops, affines, owners = _pose_crops(dataset, images_dir, _ids(dataset, image_ids), tuple(input_size_wh))
    results = []
    for start in range(0, len(crops), batch_size):
        batch = torch.from_numpy(np.stack(crops[start:start + batch_size])).to(device)
        coords, scores = predict_keypoints(model, batch, flip_test=flip_test)
        for crop_xy, score, affine, image_id in zip(coords, scores, affines[start:], owners[start:]):
            results.append(keypoint_result(image_id, crop_to_image(crop_xy, affine), score))
    return results


def _pose_crops(dataset: CocoDataset, images_dir: str | os.PathLike, image_ids: Sequence[int],
                input_size_wh: tuple[int, int], padding: float | None = None, aspect_ratio_wh: float | None = None):
    """Normalised crops ``(3, h, w)``, their affines and image ids of the ground-truth boxes (eval: no augmentation)."""
    from amateur_drawings.datasets.heatmaps import DEFAULT_PADDING

    aspect = input_size_wh[0] / input_size_wh[1] if aspect_ratio_wh is None else aspect_ratio_wh
    table = dataset.annotations
    crops, affines, owners = [], [], []
    cache: tuple[int, np.ndarray] | None = None
    for row in pose_rows(dataset, image_ids):
        image_id = int(table.image_ids[row])
        if cache is None or cache[0] != image_id:
            cache = (image_id, load_dataset_image(dataset, images_dir, image_id))
        center, scale = box_to_center_scale(table.bbox_xywh[row], aspect, DEFAULT_PADDING if padding is None else padding)
        affine = crop_affine(center, scale, input_size_wh)
        crops.append(normalize_image(warp_crop(cache[1], affine, input_size_wh)))
        affines.append(affine)
        owners.append(image_id)
    return crops, affines, owners


# --- ONNX models ---------------------------------------------------------------------------------------------------


def _session(path: str | os.PathLike):
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3
    return onnxruntime.InferenceSession(os.fspath(path), options, providers=["CPUExecutionProvider"])


def predict_onnx(
    path: str | os.PathLike, dataset: CocoDataset, images_dir: str | os.PathLike,
    image_ids: Sequence[int] | None = None, flip_test: bool = True, batch_size: int = 8,
) -> tuple[str, list[dict]]:
    """``(task, results)`` of an exported model; its task and crop geometry come from its metadata."""
    metadata = read_metadata(path)
    task = metadata["amateur_drawings.task"]
    session = _session(path)
    ids = _ids(dataset, image_ids)
    if task == "detector":
        threshold = float(metadata["mask_threshold"])
        results: list[dict] = []
        for image_id in ids:
            pixels = load_dataset_image(dataset, images_dir, image_id)
            image = np.ascontiguousarray(pixels.transpose(2, 0, 1), dtype=np.float32) / 255.0
            boxes, labels, scores, masks = session.run(["boxes", "labels", "scores", "masks"], {"image": image})
            figure = labels == 1  # class_names[1], "human figure"
            results += detection_results(image_id, boxes[figure], scores[figure], masks[figure, 0] > threshold)
        return task, results

    input_size = tuple(int(v) for v in metadata["input_size_wh"])
    stride = float(metadata["heatmap_stride"])
    flip_index = np.asarray(metadata["flip_index"], dtype=np.int64)
    crops, affines, owners = _pose_crops(dataset, images_dir, ids, input_size, float(metadata["bbox_padding"]),
                                         float(metadata["aspect_ratio_wh"]))
    results = []
    for start in range(0, len(crops), batch_size):
        batch = np.stack(crops[start:start + batch_size]).astype(np.float32)
        heatmaps = session.run(["heatmaps"], {"image": batch})[0]
        if flip_test:
            flipped = session.run(["heatmaps"], {"image": np.ascontiguousarray(batch[..., ::-1])})[0]
            heatmaps = 0.5 * (heatmaps + flipped[:, flip_index, :, ::-1])
        coords, scores = heatmaps_to_keypoints(heatmaps, stride=stride)
        for crop_xy, score, affine, image_id in zip(coords, scores, affines[start:], owners[start:]):
            results.append(keypoint_result(image_id, crop_to_image(crop_xy, affine), score))
    return task, results


__all__ = ["detection_results", "keypoint_result", "pose_rows", "predict_checkpoint", "predict_detector_torch",
           "predict_onnx", "predict_pose_torch"]
