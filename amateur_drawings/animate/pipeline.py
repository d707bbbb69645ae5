"""Photo -> character with the exported ONNX models and onnxruntime, no torch (paper: detection, crop,
segmentation, pose, rig).

Model contract (written by the exporter, read from ``custom_metadata_map``):

* detector: input ``image`` float32 ``(3, H, W)`` RGB in [0, 1]; outputs ``boxes`` ``(N, 4)`` xyxy pixels,
  ``labels`` ``(N,)``, ``scores`` ``(N,)``, ``masks`` ``(N, 1, H, W)`` probabilities; metadata
  ``amateur_drawings.task`` = "detector", ``score_threshold``, ``mask_threshold``.
* pose: input ``image`` float32 ``(B, 3, 256, 192)`` normalised; output ``heatmaps`` ``(B, 17, 64, 48)``; metadata
  ``amateur_drawings.task`` = "pose", ``input_size_wh``, ``normalization_mean``/``normalization_std`` (JSON lists),
  ``heatmap_stride``, ``bbox_padding``, ``aspect_ratio_wh``, ``keypoint_names``.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from amateur_drawings.animate.character import Character, character_from_keypoints
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.datasets.heatmaps import (
    box_to_center_scale, crop_affine, crop_to_image, heatmaps_to_keypoints, warp_crop,
)
from amateur_drawings.errors import SegmentationError
from amateur_drawings.images import load_image
from amateur_drawings.segmentation import SegmentationParams

logger = logging.getLogger(__name__)

TASK_KEY = "amateur_drawings.task"
#: The image-processing segmentation of the photo path: the reference thresholds on the crop resized to the
#: paper's 400 px width (as ``eval success`` judges it).
IMAGE_PROCESSING_PARAMS = SegmentationParams.reference_resized()
Segmentation = Literal["image", "maskrcnn", "auto"]

def _session(path: str | os.PathLike, task: str):
    import onnxruntime

    path = Path(path)
    if not path.is_file():
        raise AnimationError(f"{path}: no such ONNX model")
    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3
    try:
        session = onnxruntime.InferenceSession(str(path), sess_options=options, providers=["CPUExecutionProvider"])
    except Exception as error:  # onnxruntime raises its own exception types for corrupt or unsupported graphs
        raise AnimationError(f"{path}: cannot load ONNX model: {error}") from None
    metadata = dict(session.get_modelmeta().custom_metadata_map)
    if metadata.get(TASK_KEY) != task:
        raise AnimationError(f"{path}: metadata {TASK_KEY}={metadata.get(TASK_KEY)!r}, expected {task!r} "
                             "(was it exported by `amateur-drawings` for this role?)")
    return session, metadata


def _metadata_float(metadata: dict, key: str, path, default: float | None = None) -> float:
    if key not in metadata:
        if default is None:
            raise AnimationError(f"{path}: model metadata lacks {key!r}")
        return default
    try:
        return float(json.loads(metadata[key]))
    except (ValueError, TypeError):
        raise AnimationError(f"{path}: model metadata {key}={metadata[key]!r} is not a number") from None


def _metadata_list(metadata: dict, key: str, path, length: int) -> list:
    try:
        value = json.loads(metadata[key])
    except KeyError:
        raise AnimationError(f"{path}: model metadata lacks {key!r}") from None
    except ValueError:
        raise AnimationError(f"{path}: model metadata {key}={metadata[key]!r} is not JSON") from None
    if not isinstance(value, list) or len(value) != length:
        raise AnimationError(f"{path}: model metadata {key} must be a list of {length}, got {value!r}")
    return value


@dataclass(frozen=True, eq=False)
class Detections:
    boxes_xyxy: np.ndarray  # (N, 4) float64 pixels, kept (score >= threshold) only
    scores: np.ndarray  # (N,)
    masks: np.ndarray  # (N, H, W) float32 probabilities


class OnnxDetector:
    """The figure detector (Mask R-CNN export)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.session, metadata = _session(path, "detector")
        self.score_threshold = _metadata_float(metadata, "score_threshold", path, 0.5)
        self.mask_threshold = _metadata_float(metadata, "mask_threshold", path, 0.5)

    def __call__(self, image_rgb: np.ndarray) -> Detections:
        tensor = np.ascontiguousarray(image_rgb.transpose(2, 0, 1), dtype=np.float32) / 255.0
        outputs = dict(zip([o.name for o in self.session.get_outputs()], self.session.run(None, {"image": tensor})))
        for name in ("boxes", "scores", "masks"):
            if name not in outputs:
                raise AnimationError(f"{self.path}: detector has no output {name!r}")
        boxes = np.asarray(outputs["boxes"], dtype=np.float64).reshape(-1, 4)
        scores = np.asarray(outputs["scores"], dtype=np.float64).reshape(-1)
        masks = np.asarray(outputs["masks"], dtype=np.float32)
        masks = masks.reshape(len(scores), *image_rgb.shape[:2])
        keep = scores >= self.score_threshold
        return Detections(boxes_xyxy=boxes[keep], scores=scores[keep], masks=masks[keep])


class OnnxPoseEstimator:
    """The top-down keypoint model (SimpleBaseline-style heatmaps)."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.session, metadata = _session(path, "pose")
        width, height = (int(v) for v in _metadata_list(metadata, "input_size_wh", path, 2))
        self.input_size_wh = (width, height)
        self.mean = np.asarray(_metadata_list(metadata, "normalization_mean", path, 3), dtype=np.float32)
        self.std = np.asarray(_metadata_list(metadata, "normalization_std", path, 3), dtype=np.float32)
        self.heatmap_stride = _metadata_float(metadata, "heatmap_stride", path, 4.0)
        self.bbox_padding = _metadata_float(metadata, "bbox_padding", path, 1.25)
        self.aspect_ratio_wh = _metadata_float(metadata, "aspect_ratio_wh", path, width / height)
        names = json.loads(metadata["keypoint_names"]) if "keypoint_names" in metadata else list(KEYPOINT_NAMES)
        if list(names) != list(KEYPOINT_NAMES):
            raise AnimationError(f"{path}: keypoint_names {names} are not the 17 COCO keypoints in COCO order")

    def __call__(self, image_rgb: np.ndarray, bbox_xywh: np.ndarray) -> np.ndarray:
        """``(17, 3)`` keypoints (x, y, score) in image pixels for the figure in ``bbox_xywh``."""
        box = np.asarray(bbox_xywh, dtype=np.float64)
        center, scale = box_to_center_scale(box, self.aspect_ratio_wh, self.bbox_padding)
        affine = crop_affine(center, scale, self.input_size_wh)
        crop = warp_crop(image_rgb, affine, self.input_size_wh)
        # The model's own normalisation (the exporter writes it; ImageNet statistics for the paper's backbone).
        tensor = ((crop.astype(np.float32) / 255.0 - self.mean) / self.std).transpose(2, 0, 1)[None]
        outputs = dict(zip([o.name for o in self.session.get_outputs()],
                           self.session.run(None, {"image": np.ascontiguousarray(tensor, dtype=np.float32)})))
        if "heatmaps" not in outputs:
            raise AnimationError(f"{self.path}: pose model has no output 'heatmaps'")
        heatmaps = np.asarray(outputs["heatmaps"])[0]
        if heatmaps.shape[0] != len(KEYPOINT_NAMES):
            raise AnimationError(f"{self.path}: heatmaps have {heatmaps.shape[0]} channels, expected 17")
        coords, scores = heatmaps_to_keypoints(heatmaps, stride=self.heatmap_stride)
        return np.concatenate([crop_to_image(coords, affine), scores[:, None]], axis=1)


def enclosing_box_xywh(detections: Detections, width: int, height: int) -> np.ndarray:
    """One box around every kept detection (the paper: several figures' parts become one), the whole image when
    nothing was detected; clipped to the image, ``[x, y, w, h]``."""
    if len(detections.boxes_xyxy) == 0:
        return np.array([0.0, 0.0, float(width), float(height)])
    x0, y0 = detections.boxes_xyxy[:, :2].min(axis=0)
    x1, y1 = detections.boxes_xyxy[:, 2:].max(axis=0)
    x0, y0 = max(0.0, float(x0)), max(0.0, float(y0))
    x1, y1 = min(float(width), float(x1)), min(float(height), float(y1))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return np.array([0.0, 0.0, float(width), float(height)])
    return np.array([x0, y0, x1 - x0, y1 - y0])


@dataclass(frozen=True, eq=False)
class PhotoResult:
    character: Character
    bbox_xywh: np.ndarray  # the crop in the photo
    keypoints: np.ndarray  # (17, 3) in photo pixels
    num_detections: int


def character_from_photo(
    image_rgb: np.ndarray,
    detector: OnnxDetector,
    pose: OnnxPoseEstimator,
    segmentation: Segmentation = "image",
    name: str = "character",
    timings_s: dict[str, float] | None = None,
) -> PhotoResult:
    """Detect, crop, segment (the image-processing method; the detector's mask with ``"maskrcnn"``; the per-image
    selector :func:`select_mask` with ``"auto"``), estimate the pose, rig. Raises :class:`SegmentationError` /
    :class:`AnimationError` with the reason when a step fails. ``timings_s``, when given, receives each step's wall
    seconds ("detect", "segment", "pose", "character")."""
    from amateur_drawings.segmentation import segment

    timings = timings_s if timings_s is not None else {}
    height, width = image_rgb.shape[:2]
    start = time.perf_counter()
    detections = detector(image_rgb)
    box = enclosing_box_xywh(detections, width, height)
    timings["detect"] = time.perf_counter() - start
    logger.debug("photo: %d detections, box %s", len(detections.scores), box)
    start = time.perf_counter()
    if segmentation not in ("image", "maskrcnn", "auto"):
        raise AnimationError(f"segmentation must be 'image', 'maskrcnn' or 'auto', got {segmentation!r}")
    keypoints = pose(image_rgb, box)
    timings["pose"] = time.perf_counter() - start
    start = time.perf_counter()
    if segmentation == "image":
        mask = segment(image_rgb, IMAGE_PROCESSING_PARAMS, bbox_xywh=box).mask > 0
    elif segmentation == "maskrcnn":
        mask = _detector_mask(detections, detector.mask_threshold, box)
    else:
        mask, chosen = select_mask(image_rgb, detections, detector.mask_threshold, box, keypoints)
        logger.debug("photo: per-image selector chose the %s mask", chosen)
    timings["segment"] = time.perf_counter() - start
    start = time.perf_counter()
    character = character_from_keypoints(image_rgb, mask, keypoints, crop_xywh=box, name=name)
    timings["character"] = time.perf_counter() - start
    return PhotoResult(character=character, bbox_xywh=box, keypoints=keypoints, num_detections=len(detections.scores))


def _detector_mask(detections: Detections, mask_threshold: float, box_xywh: np.ndarray) -> np.ndarray:
    """Union of the kept detections' masks at ``mask_threshold``, inside the enclosing box."""
    if len(detections.masks) == 0:
        raise SegmentationError("maskrcnn segmentation: the detector found no figure, so there is no mask")
    mask = (detections.masks >= mask_threshold).any(axis=0)
    x, y, w, h = (int(round(v)) for v in box_xywh)
    clipped = np.zeros_like(mask)
    clipped[y:y + h, x:x + w] = mask[y:y + h, x:x + w]
    if not clipped.any():
        raise SegmentationError("maskrcnn segmentation: the detector's masks are empty at its mask_threshold")
    return clipped


def select_mask(image_rgb: np.ndarray, detections: Detections, mask_threshold: float, box_xywh: np.ndarray,
                keypoints: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """The per-image choice between the image-processing mask and the detector's
    (:func:`amateur_drawings.segmentation_selector.select_mask`: the joints on each mask, its pieces and holes,
    its area against the other's and the box). Returns (mask, "image" or "maskrcnn")."""
    from amateur_drawings.segmentation import segment
    from amateur_drawings.segmentation_selector import MASKRCNN, select_mask as choose

    try:
        image_mask = segment(image_rgb, IMAGE_PROCESSING_PARAMS, bbox_xywh=box_xywh).mask > 0
    except SegmentationError:
        image_mask = None
    try:
        detector_mask = _detector_mask(detections, mask_threshold, box_xywh)
    except SegmentationError:
        if image_mask is None:
            raise
        return image_mask, "image"
    x, y, w, h = box_xywh
    choice, why, _ = choose(image_mask, detector_mask, (x, y, x + w, y + h), keypoints)
    logger.debug("selector: %s (%s)", choice, why)
    return (detector_mask, "maskrcnn") if choice == MASKRCNN else (image_mask, "image")


def character_from_photo_file(
    path: str | os.PathLike, detector_path, pose_path, segmentation: Segmentation = "image"
) -> PhotoResult:
    image = load_image(path, mode="RGB")
    return character_from_photo(image, OnnxDetector(detector_path), OnnxPoseEstimator(pose_path), segmentation,
                                name=Path(path).stem)
