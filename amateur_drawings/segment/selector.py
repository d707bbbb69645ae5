"""A per-image choice between the image-processing mask and the Mask R-CNN mask (the paper's stated next step).

Used by ``eval success`` (its ``selector`` column) and by the animation pipeline (``animate --segmentation auto``).

The paper's "next step": the two segmentations fail differently. The image-processing mask (adaptive threshold
and flood fill) is tight to the ink when the outline is closed, but loses a limb when a gap in the outline lets the
background flood in, and swallows background marks that touch the figure. A Mask R-CNN mask is always one blob
of about the right extent, but soft at its 28 x 28 resolution: loose outlines, limbs fused where the background
between them is narrow. The selector looks only at what the pipeline has at that point (the detected box, the
predicted joints and the two masks; never the ground truth) and keeps the image-processing mask unless it shows
signs of being broken. Both masks are described by what can be seen without the ground truth: the
predicted joints on it, its components and holes, its area against the other's and against the box. The rule:

1. an empty mask loses; the mask holding clearly more joints (``joint_margin``) wins;
2. a Mask R-CNN mask in several pieces or with holes (its typical defects: thin limbs lost between grid cells)
   loses to a plausible image-processing mask (area within ``[min_area_ratio, max_area_ratio]`` of it);
3. otherwise the image-processing mask wins when it is tight: its area within ``[min_area_ratio,
   tight_area_ratio]`` of the Mask R-CNN blob (an ink-tight mask is no larger than the soft blob, which fills the
   gaps between limbs; default 1.0) and it fills at least ``min_box_fill`` of the box; a larger one has taken in
   background (or the threshold's dilation margin), a much smaller one has lost parts, and the Mask R-CNN mask
   is kept.

Every feature is returned with the choice so a run's records show why each image went which way. Whether this
beats both masks is an empirical question; ``eval success`` reports the selector's rate beside both.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np
from pydantic import Field

from amateur_drawings.coco.schema import KEYPOINT_NAMES, RIG_JOINTS
from amateur_drawings.config.base import StrictModel
from amateur_drawings.segment.mask_shape import count_pieces, holes

__all__ = ["SelectorParams", "mask_features", "select_mask"]

IMAGE_PROCESSING = "image_processing"
MASKRCNN = "maskrcnn"
_JOINTS = [KEYPOINT_NAMES.index(name) for name in RIG_JOINTS]


class SelectorParams(StrictModel):
    #: Joint distance tolerance (fraction of sqrt(mask area)) for "the joint lies on the mask".
    joint_tolerance_fraction: float = Field(0.03, ge=0.0)
    #: The mask holding more of the joints by over this fraction of the usable ones wins (0.05: one joint in 13).
    joint_margin: float = Field(0.05, ge=0.0)
    #: Image-processing area / Mask R-CNN area: plausible within [min_area_ratio, max_area_ratio], tight within
    #: [min_area_ratio, tight_area_ratio].
    min_area_ratio: float = Field(0.8, ge=0.0)
    max_area_ratio: float = Field(1.6, ge=0.0)
    tight_area_ratio: float = Field(1.0, ge=0.0)
    #: ... or when the image-processing mask fills less than this fraction of the detected box.
    min_box_fill: float = Field(0.08, ge=0.0, le=1.0)
    #: Predicted joints with a score at or below this are not used.
    min_joint_score: float = 0.0


def _distance_to(mask: np.ndarray) -> np.ndarray:
    return cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def mask_features(mask: np.ndarray, box_xyxy: Sequence[float], keypoints: np.ndarray | None,
                  params: SelectorParams = SelectorParams()) -> dict:
    """``area``, ``box_fill`` (area / box area), ``components`` (8-connected), ``holes`` (enclosed pixels) and
    ``joints_on`` (fraction of the usable predicted joints on or near the mask; None without keypoints)."""
    mask = np.asarray(mask).astype(bool)
    area = int(np.count_nonzero(mask))
    x0, y0, x1, y1 = (float(v) for v in box_xyxy)
    box_area = max(1.0, (x1 - x0) * (y1 - y0))
    features: dict = {"area": area, "box_fill": area / box_area, "components": 0, "holes": 0, "joints_on": None}
    if area == 0:
        features["joints_on"] = 0.0 if keypoints is not None else None
        return features
    features["components"] = count_pieces(mask, 0.0005 * area)
    features["holes"] = int(np.count_nonzero(holes(mask)))
    if keypoints is not None:
        points = np.asarray(keypoints, np.float64).reshape(len(KEYPOINT_NAMES), 3)[_JOINTS]
        usable = (points[:, 2] > params.min_joint_score) & np.all(np.isfinite(points[:, :2]), axis=1)
        if usable.any():
            distance = _distance_to(mask)
            height, width = mask.shape
            xs = np.clip(points[usable, 0].astype(int), 0, width - 1)
            ys = np.clip(points[usable, 1].astype(int), 0, height - 1)
            tolerance = max(1.0, params.joint_tolerance_fraction * np.sqrt(area))
            features["joints_on"] = float(np.mean(distance[ys, xs] <= tolerance))
    return features


def select_mask(image_processing_mask: np.ndarray | None, maskrcnn_mask: np.ndarray | None,
                box_xyxy: Sequence[float], keypoints: np.ndarray | None,
                params: SelectorParams = SelectorParams()) -> tuple[str, str, dict]:
    """``(choice, why, features)``: ``choice`` is ``"image_processing"`` or ``"maskrcnn"``. Masks and keypoints
    share one frame (the image or the crop). With only one mask available, that one is chosen."""
    if maskrcnn_mask is None:
        return IMAGE_PROCESSING, "no Mask R-CNN mask", {}
    mr = mask_features(maskrcnn_mask, box_xyxy, keypoints, params)
    if image_processing_mask is None:
        return MASKRCNN, "no image-processing mask", {MASKRCNN: mr}
    ip = mask_features(image_processing_mask, box_xyxy, keypoints, params)
    features = {IMAGE_PROCESSING: ip, MASKRCNN: mr}
    if mr["area"] == 0:
        return IMAGE_PROCESSING, "Mask R-CNN mask empty", features
    if ip["area"] == 0:
        return MASKRCNN, "image-processing mask empty", features
    if ip["joints_on"] is not None and mr["joints_on"] is not None:
        if ip["joints_on"] + params.joint_margin < mr["joints_on"]:
            return MASKRCNN, "fewer joints on the image-processing mask", features
        if mr["joints_on"] + params.joint_margin < ip["joints_on"]:
            return IMAGE_PROCESSING, "fewer joints on the Mask R-CNN mask", features
    ratio = ip["area"] / mr["area"]
    plausible = params.min_area_ratio <= ratio <= params.max_area_ratio and ip["box_fill"] >= params.min_box_fill
    if (mr["components"] > 1 or mr["holes"] > 0) and plausible:
        return IMAGE_PROCESSING, "Mask R-CNN mask in pieces or with holes", features
    if plausible and ratio <= params.tight_area_ratio:
        return IMAGE_PROCESSING, f"image-processing mask tight ({ratio:.2f} x Mask R-CNN)", features
    return MASKRCNN, f"image-processing mask {'large' if ratio > 1 else 'small'} ({ratio:.2f} x Mask R-CNN)", \
        features
