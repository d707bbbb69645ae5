"""Photo -> character with the exported ONNX models and onnxruntime, no torch (paper: detection, crop,
segmentation, pose, rig).

The models run through :mod:`amateur_drawings.inference` (the predictors ``eval success`` uses too, so its scores
describe this path): detection on a copy of the photo resized to a 1,000 px long side
(``detection_long_side_px``), boxes and masks mapped back to the photo; segmentation and pose on the
full-resolution photo's crop. The model contract (inputs, outputs, metadata) is :mod:`training.export`'s and
:mod:`amateur_drawings.inference.metadata`'s.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from amateur_drawings.animate.character import Character, character_from_keypoints
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.errors import SegmentationError
from amateur_drawings.images.load import load_image
from amateur_drawings.inference import (
    DEFAULT_DETECTION_LONG_SIDE_PX, DetectorPredictor, Detections, PosePredictor, check_photo,
)
from amateur_drawings.segment.image_processing import SegmentationParams

logger = logging.getLogger(__name__)

#: The image-processing segmentation of the photo path: the reference thresholds on the crop resized to the
#: paper's 400 px width (as ``eval success`` judges it).
IMAGE_PROCESSING_PARAMS = SegmentationParams.reference_resized()
Segmentation = Literal["image", "maskrcnn", "auto"]


def load_detector(path: str | os.PathLike,
                  detection_long_side_px: int | None = DEFAULT_DETECTION_LONG_SIDE_PX) -> DetectorPredictor:
    """The exported detector at ``path`` (onnxruntime)."""
    return DetectorPredictor.from_onnx(path, detection_long_side_px=detection_long_side_px)


def load_pose(path: str | os.PathLike) -> PosePredictor:
    """The exported pose model at ``path`` (onnxruntime; flip test as its metadata says)."""
    return PosePredictor.from_onnx(path)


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
    detector: DetectorPredictor,
    pose: PosePredictor,
    segmentation: Segmentation = "image",
    name: str = "character",
    timings_s: dict[str, float] | None = None,
    source: str | None = None,
) -> PhotoResult:
    """Detect, crop, segment (the image-processing method; the detector's mask with ``"maskrcnn"``; the per-image
    selector :func:`select_mask` with ``"auto"``), estimate the pose, rig. Raises :class:`ImageLoadError` for a tiny
    or blank photo, :class:`SegmentationError` / :class:`AnimationError` with the reason when a step fails; each
    message starts with ``source`` (the photo's path; ``name`` when not given). ``timings_s``, when given, receives
    each step's wall seconds ("detect", "segment", "pose", "character")."""
    from amateur_drawings.segment.image_processing import segment

    source = name if source is None else source
    if segmentation not in ("image", "maskrcnn", "auto"):
        raise AnimationError(f"segmentation must be 'image', 'maskrcnn' or 'auto', got {segmentation!r}")
    image_rgb = np.asarray(image_rgb)
    check_photo(image_rgb, source)
    timings = timings_s if timings_s is not None else {}
    height, width = image_rgb.shape[:2]
    start = time.perf_counter()
    detections = detector(image_rgb)
    box = enclosing_box_xywh(detections, width, height)
    timings["detect"] = time.perf_counter() - start
    logger.debug("photo: %d detections, box %s", len(detections), box)
    start = time.perf_counter()
    keypoints = pose(image_rgb, box)
    timings["pose"] = time.perf_counter() - start
    start = time.perf_counter()
    try:
        if segmentation == "image":
            mask = segment(image_rgb, IMAGE_PROCESSING_PARAMS, bbox_xywh=box).mask > 0
        elif segmentation == "maskrcnn":
            mask = _detector_mask(detections, box)
        else:
            mask, chosen = select_mask(image_rgb, detections, box, keypoints)
            logger.debug("photo: per-image selector chose the %s mask", chosen)
    except SegmentationError as error:
        raise SegmentationError(f"{source}: {error}") from None
    timings["segment"] = time.perf_counter() - start
    start = time.perf_counter()
    try:
        character = character_from_keypoints(image_rgb, mask, keypoints, crop_xywh=box, name=name)
    except AnimationError as error:
        raise type(error)(f"{source}: {error}") from None
    timings["character"] = time.perf_counter() - start
    return PhotoResult(character=character, bbox_xywh=box, keypoints=keypoints, num_detections=len(detections))


def _detector_mask(detections: Detections, box_xywh: np.ndarray) -> np.ndarray:
    """Union of the kept detections' masks (at the model's mask threshold), inside the enclosing box."""
    if len(detections) == 0:
        raise SegmentationError("maskrcnn segmentation: the detector found no figure, so there is no mask")
    mask = detections.union_mask(box_xywh)
    if not mask.any():
        raise SegmentationError("maskrcnn segmentation: the detector's masks are empty at its mask_threshold")
    return mask


def select_mask(image_rgb: np.ndarray, detections: Detections, box_xywh: np.ndarray,
                keypoints: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """The per-image choice between the image-processing mask and the detector's
    (:func:`amateur_drawings.segment.selector.select_mask`: the joints on each mask, its pieces and holes,
    its area against the other's and the box). Returns (mask, "image" or "maskrcnn")."""
    from amateur_drawings.segment.image_processing import segment
    from amateur_drawings.segment.selector import MASKRCNN, select_mask as choose

    try:
        image_mask = segment(image_rgb, IMAGE_PROCESSING_PARAMS, bbox_xywh=box_xywh).mask > 0
    except SegmentationError:
        image_mask = None
    try:
        detector_mask = _detector_mask(detections, box_xywh)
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
    return character_from_photo(image, load_detector(detector_path), load_pose(pose_path), segmentation,
                                name=Path(path).stem, source=str(path))
