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
    """One box around every kept detection, the whole image when nothing was detected; clipped to the image,
    ``[x, y, w, h]``. What the pipeline used before issue 20 (a box round the figure and every other drawn object
    detected beside it); ``eval real`` still scores it as the baseline."""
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
    bbox_xywh: np.ndarray  # the box the pose model and the crop use: the figure mask's (see box_source)
    keypoints: np.ndarray  # (17, 3) in photo pixels
    num_detections: int
    detected_box_xywh: np.ndarray | None = None  # the chosen figure's detected box (before the mask refined it)
    box_source: str = "detector"  # "mask" or "detector" (amateur_drawings.inference.figure.refine_box)
    candidates: tuple[dict, ...] = ()  # every detection, best figure score first (FigureChoice.candidates)
    enclosing_box_xywh: np.ndarray | None = None  # one box round every detection: the box before issue 20


def character_from_photo(
    image_rgb: np.ndarray,
    detector: DetectorPredictor,
    pose: PosePredictor,
    segmentation: Segmentation = "image",
    name: str = "character",
    timings_s: dict[str, float] | None = None,
    source: str | None = None,
    figure: int | None = None,
) -> PhotoResult:
    """Detect, choose the figure among the detections and refine its box from its mask
    (:mod:`amateur_drawings.inference.figure`), segment (the image-processing method; the detector's mask with
    ``"maskrcnn"``; the per-image selector :func:`select_mask` with ``"auto"``), estimate the pose on the refined
    box, rig. ``figure``: take the candidate of that rank instead of the rule's choice (0 = the rule's).
    Raises :class:`ImageLoadError` for a tiny or blank photo, :class:`SegmentationError` when the detector finds no
    figure (the whole photo is never taken for one) and, with the reason, when a later step fails,
    :class:`AnimationError` when rigging fails; each message starts with ``source`` (the photo's path; ``name`` when not
    given). ``timings_s``, when given, receives each step's wall seconds ("detect", "segment", "pose",
    "character")."""
    from amateur_drawings.inference.figure import MIN_FIGURE_SIDE_PX, choose_figure, figure_choices

    source = name if source is None else source
    if segmentation not in ("image", "maskrcnn", "auto"):
        raise AnimationError(f"segmentation must be 'image', 'maskrcnn' or 'auto', got {segmentation!r}")
    image_rgb = np.asarray(image_rgb)
    check_photo(image_rgb, source)
    timings = timings_s if timings_s is not None else {}
    height, width = image_rgb.shape[:2]
    start = time.perf_counter()
    detections = detector(image_rgb)
    try:  # the rule's choice, then the next candidates; a rank picked by the caller alone
        choices = [choose_figure(detections, figure)] if figure is not None else list(figure_choices(detections))
    except IndexError as error:
        raise AnimationError(f"{source}: {error}") from None
    timings["detect"] = time.perf_counter() - start
    if not choices or choices[0].index < 0:
        # No detection, no figure (amateur_drawings/inference/figure.py): segmenting the whole photo instead took
        # the sheet, the table or a drawn house for the figure on every blank or scenery page tried.
        threshold = getattr(detector, "score_threshold", None)
        why = None if threshold is None else f"no detection scored {threshold:g} or more"
        if len(detections):
            why = f"its {len(detections)} detection(s) have boxes under {MIN_FIGURE_SIDE_PX} px a side in the photo"
        raise SegmentationError(f"{source}: the detector found no figure" + ("" if why is None else f" ({why})"))
    start = time.perf_counter()
    # A candidate whose crop segments no figure gives way to the next.
    failures: list[str] = []
    for choice in choices:
        logger.debug("photo: %d detections, figure %d, box %s", len(detections), choice.index, choice.box_xywh)
        try:
            image_result, own_mask, refined = _segment_choice(image_rgb, detections, choice, segmentation)
            break
        except SegmentationError as error:
            failures.append(str(error))
            logger.debug("photo: candidate %d segments no figure: %s", len(failures) - 1, error)
    else:
        if figure is not None:  # the rank asked for: its own reason
            raise SegmentationError(f"{source}: {failures[0]}")
        raise SegmentationError(f"{source}: the detector found no figure: none of its {len(failures)} candidate(s) "
                                f"segments one (the first: {failures[0]})")
    box = refined.box_xywh
    timings["segment"] = time.perf_counter() - start
    start = time.perf_counter()
    keypoints = pose(image_rgb, box)
    timings["pose"] = time.perf_counter() - start
    start = time.perf_counter()
    try:
        if segmentation == "image":
            mask = image_result.mask > 0
        elif segmentation == "maskrcnn":
            mask = _detector_mask(own_mask, box)
        else:
            image_mask = None if image_result is None else image_result.mask > 0
            mask, chosen = select_mask(image_mask, own_mask, box, keypoints)
            logger.debug("photo: per-image selector chose the %s mask", chosen)
    except SegmentationError as error:
        raise SegmentationError(f"{source}: {error}") from None
    timings["segment"] += time.perf_counter() - start
    start = time.perf_counter()
    try:
        character = character_from_keypoints(image_rgb, mask, keypoints, crop_xywh=box, name=name)
    except AnimationError as error:
        raise type(error)(f"{source}: {error}") from None
    timings["character"] = time.perf_counter() - start
    return PhotoResult(character=character, bbox_xywh=box, keypoints=keypoints, num_detections=len(detections),
                       detected_box_xywh=choice.box_xywh, box_source=refined.source,
                       candidates=tuple(choice.candidates(detections)),
                       enclosing_box_xywh=enclosing_box_xywh(detections, width, height))


def _segment_choice(image_rgb: np.ndarray, detections: Detections, choice, segmentation: Segmentation):
    """The figure of one candidate: (the image-processing result or None, the chosen detection's mask in the
    search box, the refined box). Raises :class:`SegmentationError` when its crop holds no figure: no closed region
    (or, with ``"maskrcnn"``, no detector mask), or only a speck under ``MIN_FIGURE_SIDE_PX`` a side."""
    from amateur_drawings.inference.figure import figure_detector_mask, refine_box, segment_figure

    region = choice.members_box_xywh
    own_mask = figure_detector_mask(detections, choice, region)
    image_result = None
    if segmentation in ("image", "auto"):
        try:
            image_result = segment_figure(image_rgb, IMAGE_PROCESSING_PARAMS, region, own_mask)
            _check_not_a_speck(image_result.mask > 0, "segment")
        except SegmentationError:
            if segmentation == "image":
                raise
            image_result = None
    if image_result is not None:
        refined = refine_box(image_result.mask > 0, choice.box_xywh, image_result.regions, own_mask)
    elif own_mask is not None and own_mask.any():
        main = largest_component(own_mask)
        _check_not_a_speck(main, "maskrcnn segmentation")
        refined = refine_box(main, choice.box_xywh, own_mask, own_mask)
    else:
        raise SegmentationError("maskrcnn segmentation: the detector found no figure, so there is no mask")
    return image_result, own_mask, refined


def _check_not_a_speck(mask: np.ndarray, step: str) -> None:
    from amateur_drawings.inference.figure import MIN_FIGURE_SIDE_PX

    ys, xs = np.nonzero(mask)
    w, h = (0, 0) if not len(xs) else (int(xs.max() - xs.min()) + 1, int(ys.max() - ys.min()) + 1)
    if w < MIN_FIGURE_SIDE_PX or h < MIN_FIGURE_SIDE_PX:
        raise SegmentationError(f"{step}: the figure's region is {w} x {h} px (under {MIN_FIGURE_SIDE_PX} a side)")


def largest_component(mask: np.ndarray) -> np.ndarray:
    """The largest 8-connected component of a bool mask (empty in, empty out)."""
    import cv2

    count, labels, stats, _ = cv2.connectedComponentsWithStats(np.asarray(mask, np.uint8), connectivity=8)
    if count <= 1:
        return np.zeros(mask.shape, bool)
    return labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))


def _detector_mask(own_mask: np.ndarray | None, box_xywh: np.ndarray) -> np.ndarray:
    """The chosen figure's detector mask (at the model's mask threshold), inside ``box_xywh``."""
    if own_mask is None:
        raise SegmentationError("maskrcnn segmentation: the detector found no figure, so there is no mask")
    x, y, w, h = (float(v) for v in box_xywh)
    x0, y0 = max(0, int(np.floor(x))), max(0, int(np.floor(y)))
    inside = np.zeros_like(own_mask)
    inside[y0:int(np.ceil(y + h)), x0:int(np.ceil(x + w))] = True
    mask = own_mask & inside
    if not mask.any():
        raise SegmentationError("maskrcnn segmentation: the detector's masks are empty at its mask_threshold")
    return mask


def select_mask(image_mask: np.ndarray | None, detector_mask: np.ndarray | None, box_xywh: np.ndarray,
                keypoints: np.ndarray | None = None) -> tuple[np.ndarray, str]:
    """The per-image choice between the image-processing mask and the chosen figure's detector mask
    (:func:`amateur_drawings.segment.selector.select_mask`: the joints on each mask, its pieces and holes,
    its area against the other's and the box). Returns (mask, "image" or "maskrcnn")."""
    from amateur_drawings.segment.selector import MASKRCNN, select_mask as choose

    try:
        detector_only = _detector_mask(detector_mask, box_xywh)
    except SegmentationError:
        if image_mask is None:
            raise
        return image_mask, "image"
    x, y, w, h = box_xywh
    choice, why, _ = choose(image_mask, detector_only, (x, y, x + w, y + h), keypoints)
    logger.debug("selector: %s (%s)", choice, why)
    return (detector_only, "maskrcnn") if choice == MASKRCNN else (image_mask, "image")


def character_from_photo_file(
    path: str | os.PathLike, detector_path, pose_path, segmentation: Segmentation = "image",
    figure: int | None = None,
) -> PhotoResult:
    image = load_image(path, mode="RGB")
    return character_from_photo(image, load_detector(detector_path), load_pose(pose_path), segmentation,
                                name=Path(path).stem, source=str(path), figure=figure)
