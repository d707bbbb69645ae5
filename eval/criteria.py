"""The paper's animation-success criteria (Section 5, "Effect of Training Sample Size") made measurable.

The paper judged predictions by eye. A detection fails when it misses the figure, detects it several times,
detects something else, cuts off part of the figure or reaches out to other marks; a segmentation fails when it
includes background, does not conform tightly, has interior holes, is more than one polygon or joins limbs where
there is no joint; a pose fails when a nose, shoulder, elbow, wrist, hip, knee or ankle is not on or near its body
part. Each rule below turns one of those sentences into a threshold of :class:`SuccessCriteria`.

Every check returns a list of reason strings (empty = success), so results break down by reason.

Conventions: masks are ``(H, W)`` bool or uint8 (nonzero = figure) in one frame; boxes are ``(4,)`` or ``(N, 4)``
``[x0, y0, x1, y1]`` pixel edges; keypoints are ``(17, 3)`` x, y, visibility (or score) in COCO order.
"Figure size" is ``sqrt(ground-truth mask area)`` in pixels (not the box diagonal: a box grows with raised arms,
the area much less), and every distance tolerance is a fraction of it.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np
from pydantic import Field

from amateur_drawings.coco.schema import KEYPOINT_NAMES, RIG_JOINTS
from amateur_drawings.config.base import StrictModel
from amateur_drawings.segment.image_processing import SegmentationParams
from amateur_drawings.segment.mask_shape import count_pieces, holes

__all__ = [
    "DetectionCriteria", "PoseCriteria", "SegmentationCriteria", "SuccessCriteria", "POSE_JOINTS", "FUSED_LIMB_PAIRS",
    "all_stages", "boundary_f_score", "detection_failures", "figure_size_px", "mask_iou", "pose_failures",
    "segmentation_failures",
]

#: The joints the paper's pose criterion names (eyes and ears are not judged).
POSE_JOINTS: tuple[str, ...] = RIG_JOINTS

#: Joint pairs whose connecting segment usually crosses background in the ground truth (arm beside torso, legs
#: apart); a prediction solid along that background has fused the limbs ("connected figure limbs at locations
#: without a joint").
FUSED_LIMB_PAIRS: tuple[tuple[str, str], ...] = (
    ("left_wrist", "left_hip"), ("right_wrist", "right_hip"),
    ("left_elbow", "left_hip"), ("right_elbow", "right_hip"),
    ("left_ankle", "right_ankle"), ("left_knee", "right_knee"),
)

_INDEX = {name: index for index, name in enumerate(KEYPOINT_NAMES)}


class DetectionCriteria(StrictModel):
    #: Detections scoring below this are dropped before judging (a detector's output, not ground truth).
    min_score: float = Field(0.5, ge=0.0, le=1.0)
    #: A predicted box is "on the figure" when at least this fraction of its area lies inside the GT box;
    #: otherwise it is a false detection of something else.
    on_figure_min_fraction: float = Field(0.5, ge=0.0, le=1.0)
    #: ``cuts_off_figure`` when more than this fraction of GT mask pixels lie outside the box (a foot is ~1-3 %).
    cut_off_tolerance_fraction: float = Field(0.005, ge=0.0, le=1.0)
    #: ``includes_other_marks`` when a box side lies beyond the GT mask's box by more than this fraction of the
    #: GT box's width (left/right sides) or height (top/bottom).
    extension_tolerance_fraction: float = Field(0.10, ge=0.0)


class SegmentationCriteria(StrictModel):
    #: ``not_tight`` when mask IoU is below this ...
    min_iou: float = Field(0.85, ge=0.0, le=1.0)
    #: ... or when the boundary F-score is below this.
    min_boundary_f: float = Field(0.60, ge=0.0, le=1.0)
    #: Boundary F-score match distance, as a fraction of figure size (at least 1 px).
    boundary_tolerance_fraction: float = Field(0.02, gt=0.0)
    #: Width of the band around the GT boundary where disagreement is ignored by the background/missing checks
    #: (outline ink is ambiguous), as a fraction of figure size (at least 1 px).
    edge_band_fraction: float = Field(0.015, ge=0.0)
    #: ``includes_background`` when predicted pixels beyond the band outside the GT exceed this fraction of GT area.
    background_max_fraction: float = Field(0.03, ge=0.0)
    #: ``missing_parts`` when GT pixels beyond the band inside the GT are missed for more than this fraction ...
    missing_max_fraction: float = Field(0.03, ge=0.0)
    #: ... or when a labelled GT joint on the GT mask lies farther than this (fraction of figure size) from the mask.
    missing_joint_tolerance_fraction: float = Field(0.03, ge=0.0)
    #: ``interior_holes``: an enclosed non-mask region larger than this fraction of GT area (GT pixels only).
    hole_min_fraction: float = Field(0.0005, ge=0.0)
    #: ``multiple_polygons``: components (8-connected) count when larger than this fraction of GT area; 0 = all.
    component_min_fraction: float = Field(0.0005, ge=0.0)
    #: ``fused_limbs``: the GT background gap along a limb pair's segment must be at least this long (fraction
    #: of figure size) to be judged ...
    fused_min_gap_fraction: float = Field(0.03, ge=0.0)
    #: ... and is fused when the prediction covers at least this fraction of the gap's samples.
    fused_fill_fraction: float = Field(0.8, ge=0.0, le=1.0)


class PoseCriteria(StrictModel):
    #: ``<joint>_off`` when the predicted joint is farther than this (fraction of figure size) from the GT joint ...
    max_distance_fraction: float = Field(0.10, gt=0.0)
    #: ... or farther than this (fraction of figure size) from the GT mask ("on the correct body part").
    off_mask_tolerance_fraction: float = Field(0.03, ge=0.0)
    #: Predicted joints with a third value at or below this are treated as missing (hence off).
    min_score: float = 0.0
    joints: tuple[str, ...] = POSE_JOINTS


class SuccessCriteria(StrictModel):
    """Every threshold of the three stages; ``configs/eval/success.yaml`` holds these defaults."""

    detection: DetectionCriteria = DetectionCriteria()
    segmentation: SegmentationCriteria = SegmentationCriteria()
    pose: PoseCriteria = PoseCriteria()
    #: Parameters of the image-processing baseline that ``eval segmentation`` and ``eval success`` run: the
    #: reference implementation's thresholds on crops resized to the paper's 400 px width.
    image_processing: SegmentationParams = SegmentationParams.reference_resized()


# --- measures -------------------------------------------------------------------------------------------------------


def _bool(mask: np.ndarray, name: str) -> np.ndarray:
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"{name} must be an (H, W) mask, got shape {mask.shape}")
    return mask.astype(bool, copy=False)


def figure_size_px(gt_mask: np.ndarray) -> float:
    """``sqrt`` of the GT mask's area in pixels (at least 1)."""
    return max(1.0, float(np.sqrt(np.count_nonzero(gt_mask))))


def mask_iou(pred_mask: np.ndarray, gt_mask: np.ndarray) -> float:
    pred, gt = _bool(pred_mask, "pred_mask"), _bool(gt_mask, "gt_mask")
    union = np.count_nonzero(pred | gt)
    return 1.0 if union == 0 else float(np.count_nonzero(pred & gt) / union)


def _boundary(mask: np.ndarray) -> np.ndarray:
    mask8 = mask.view(np.uint8) if mask.dtype == np.bool_ else mask.astype(np.uint8)
    eroded = cv2.erode(mask8, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return mask & (eroded == 0)


def _distance_to(pixels: np.ndarray) -> np.ndarray:
    """Euclidean distance of every pixel to the nearest True pixel of ``pixels`` (inf when there is none)."""
    if not pixels.any():
        return np.full(pixels.shape, np.inf, np.float32)
    return cv2.distanceTransform((~pixels).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def boundary_f_score(pred_mask: np.ndarray, gt_mask: np.ndarray, tolerance_px: float) -> float:
    """Boundary F-measure (DAVIS, Perazzi et al. 2016): boundary pixels matched within ``tolerance_px``."""
    pred, gt = _bool(pred_mask, "pred_mask"), _bool(gt_mask, "gt_mask")
    pred_edge, gt_edge = _boundary(pred), _boundary(gt)
    if not pred_edge.any() and not gt_edge.any():
        return 1.0
    if not pred_edge.any() or not gt_edge.any():
        return 0.0
    precision = float(np.mean(_distance_to(gt_edge)[pred_edge] <= tolerance_px))
    recall = float(np.mean(_distance_to(pred_edge)[gt_edge] <= tolerance_px))
    return 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)


# --- detection ------------------------------------------------------------------------------------------------------


def _mask_box_xyxy(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64)


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two ``[x0, y0, x1, y1]`` boxes."""
    inter = max(0.0, min(a[2], b[2]) - max(a[0], b[0])) * max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return 0.0 if union <= 0 else inter / union


def detection_failures(
    pred_boxes_xyxy: np.ndarray | Sequence[Sequence[float]],
    gt_box_xyxy: np.ndarray | Sequence[float] | None = None,
    gt_mask: np.ndarray | None = None,
    criteria: DetectionCriteria = DetectionCriteria(),
) -> list[str]:
    """Reasons the predicted boxes ``(N, 4)`` fail for the one figure: ``no_detection``, ``multiple_detections``,
    ``false_detection``, ``cuts_off_figure``, ``includes_other_marks``. Give ``gt_mask`` (preferred: the figure's
    pixels decide what is cut off) or ``gt_box_xyxy`` (then "cut off" is GT box area outside the predicted box)."""
    if gt_mask is None and gt_box_xyxy is None:
        raise ValueError("detection_failures: give gt_mask or gt_box_xyxy")
    mask = None if gt_mask is None else _bool(gt_mask, "gt_mask")
    if mask is not None and not mask.any():
        raise ValueError("detection_failures: gt_mask is empty")
    gt_box = _mask_box_xyxy(mask) if mask is not None else np.asarray(gt_box_xyxy, np.float64).reshape(4)
    boxes = np.asarray(pred_boxes_xyxy, np.float64).reshape(-1, 4)
    reasons: list[str] = []
    on_figure = []
    for box in boxes:
        area = max(0.0, box[2] - box[0]) * max(0.0, box[3] - box[1])
        inside = max(0.0, min(box[2], gt_box[2]) - max(box[0], gt_box[0])) * \
            max(0.0, min(box[3], gt_box[3]) - max(box[1], gt_box[1]))
        on_figure.append(area > 0 and inside / area >= criteria.on_figure_min_fraction)
    if len(boxes) > sum(on_figure):
        reasons.append("false_detection")
    candidates = boxes[np.array(on_figure, bool)] if len(boxes) else boxes
    if len(candidates) == 0:
        return ["no_detection"] + reasons
    if len(candidates) > 1:
        reasons.append("multiple_detections")
    box = max(candidates, key=lambda b: box_iou(b, gt_box))
    if mask is not None:
        ys, xs = np.nonzero(mask)
        # Pixel centres (x + 0.5) inside the box's edges.
        inside = (xs + 0.5 >= box[0]) & (xs + 0.5 <= box[2]) & (ys + 0.5 >= box[1]) & (ys + 0.5 <= box[3])
        outside_fraction = 1.0 - float(inside.mean())
    else:
        gt_area = (gt_box[2] - gt_box[0]) * (gt_box[3] - gt_box[1])
        kept = max(0.0, min(box[2], gt_box[2]) - max(box[0], gt_box[0])) * \
            max(0.0, min(box[3], gt_box[3]) - max(box[1], gt_box[1]))
        outside_fraction = 1.0 - kept / gt_area if gt_area > 0 else 0.0
    if outside_fraction > criteria.cut_off_tolerance_fraction:
        reasons.append("cuts_off_figure")
    width, height = gt_box[2] - gt_box[0], gt_box[3] - gt_box[1]
    extension = max((gt_box[0] - box[0]) / width, (box[2] - gt_box[2]) / width,
                    (gt_box[1] - box[1]) / height, (box[3] - gt_box[3]) / height)
    if extension > criteria.extension_tolerance_fraction:
        reasons.append("includes_other_marks")
    return reasons


# --- segmentation ---------------------------------------------------------------------------------------------------


def _labelled_joint(keypoints: np.ndarray | None, name: str) -> np.ndarray | None:
    if keypoints is None:
        return None
    row = keypoints[_INDEX[name]]
    if row[2] <= 0 or not np.all(np.isfinite(row[:2])):
        return None
    return row[:2]


def _gap_is_fused(pred: np.ndarray, gt: np.ndarray, gt_distance: np.ndarray, start: np.ndarray, end: np.ndarray,
                  band_px: float, min_gap_px: float, fill_fraction: float) -> bool:
    height, width = gt.shape
    samples = max(2, int(np.ceil(np.hypot(*(end - start)))) + 1)
    points = start[None, :] + np.linspace(0.0, 1.0, samples)[:, None] * (end - start)[None, :]
    xs = np.clip(np.round(points[:, 0] - 0.5).astype(int), 0, width - 1)
    ys = np.clip(np.round(points[:, 1] - 0.5).astype(int), 0, height - 1)
    # The gap: samples clearly outside the GT (beyond the ambiguous edge band).
    gap = gt_distance[ys, xs] > band_px
    step = np.hypot(*(end - start)) / (samples - 1)
    if gap.sum() * step < min_gap_px:
        return False
    return float(pred[ys[gap], xs[gap]].mean()) >= fill_fraction


def segmentation_failures(
    pred_mask: np.ndarray,
    gt_mask: np.ndarray,
    gt_keypoints: np.ndarray | None = None,
    criteria: SegmentationCriteria = SegmentationCriteria(),
) -> list[str]:
    """Reasons ``pred_mask`` fails against ``gt_mask`` (same frame): ``empty_mask``, ``includes_background``,
    ``missing_parts``, ``not_tight``, ``interior_holes``, ``multiple_polygons``, ``fused_limbs``. The joint-based
    checks (a joint's part missing, limbs fused between joints) need ``gt_keypoints`` ``(17, 3)``."""
    pred, gt = _bool(pred_mask, "pred_mask"), _bool(gt_mask, "gt_mask")
    if pred.shape != gt.shape:
        raise ValueError(f"segmentation_failures: pred_mask {pred.shape} and gt_mask {gt.shape} differ in shape")
    if not gt.any():
        raise ValueError("segmentation_failures: gt_mask is empty")
    if not pred.any():
        return ["empty_mask"]
    keypoints = None if gt_keypoints is None else np.asarray(gt_keypoints, np.float64).reshape(len(KEYPOINT_NAMES), 3)
    size = figure_size_px(gt)
    gt_area = float(np.count_nonzero(gt))
    band_px = max(1.0, criteria.edge_band_fraction * size)
    distance_outside_gt = _distance_to(gt)  # 0 on the GT, grows into the background
    distance_inside_gt = _distance_to(~gt)  # 0 off the GT, grows into the figure
    reasons: list[str] = []

    if np.count_nonzero(pred & (distance_outside_gt > band_px)) / gt_area > criteria.background_max_fraction:
        reasons.append("includes_background")

    missing = np.count_nonzero(~pred & (distance_inside_gt > band_px)) / gt_area > criteria.missing_max_fraction
    if not missing and keypoints is not None:
        distance_to_pred = _distance_to(pred)
        tolerance = criteria.missing_joint_tolerance_fraction * size
        height, width = gt.shape
        for name in KEYPOINT_NAMES:
            joint = _labelled_joint(keypoints, name)
            if joint is None:
                continue
            x, y = int(np.clip(joint[0], 0, width - 1)), int(np.clip(joint[1], 0, height - 1))
            if gt[y, x] and distance_to_pred[y, x] > tolerance:
                missing = True
                break
    if missing:
        reasons.append("missing_parts")

    iou = mask_iou(pred, gt)
    boundary_f = boundary_f_score(pred, gt, max(1.0, criteria.boundary_tolerance_fraction * size))
    if iou < criteria.min_iou or boundary_f < criteria.min_boundary_f:
        reasons.append("not_tight")

    holes_on_figure = holes(pred) & gt
    if holes_on_figure.any():
        count, _, stats, _ = cv2.connectedComponentsWithStats(holes_on_figure.view(np.uint8), connectivity=4)
        if count > 1 and stats[1:, cv2.CC_STAT_AREA].max() > criteria.hole_min_fraction * gt_area:
            reasons.append("interior_holes")

    if count_pieces(pred, criteria.component_min_fraction * gt_area) > 1:
        reasons.append("multiple_polygons")

    if keypoints is not None:
        for first, second in FUSED_LIMB_PAIRS:
            a, b = _labelled_joint(keypoints, first), _labelled_joint(keypoints, second)
            if a is not None and b is not None and _gap_is_fused(
                pred, gt, distance_outside_gt, a, b, band_px, criteria.fused_min_gap_fraction * size,
                criteria.fused_fill_fraction,
            ):
                reasons.append("fused_limbs")
                break
    return reasons


# --- pose -----------------------------------------------------------------------------------------------------------


def pose_failures(
    pred_keypoints: np.ndarray,
    gt_keypoints: np.ndarray,
    gt_mask: np.ndarray | None = None,
    figure_size: float | None = None,
    criteria: PoseCriteria = PoseCriteria(),
) -> list[str]:
    """``<joint>_off`` for each judged joint (``criteria.joints``, labelled in the GT) whose prediction is missing,
    farther than ``max_distance_fraction * figure_size`` from the GT joint, or (when ``gt_mask`` is given) farther
    than ``off_mask_tolerance_fraction * figure_size`` from the GT mask. ``figure_size`` defaults to
    ``sqrt(gt_mask area)``; without a mask it must be given."""
    pred = np.asarray(pred_keypoints, np.float64).reshape(len(KEYPOINT_NAMES), 3)
    gt = np.asarray(gt_keypoints, np.float64).reshape(len(KEYPOINT_NAMES), 3)
    mask = None if gt_mask is None else _bool(gt_mask, "gt_mask")
    if figure_size is None:
        if mask is None:
            raise ValueError("pose_failures: give gt_mask or figure_size")
        figure_size = figure_size_px(mask)
    distance_to_mask = None if mask is None else _distance_to(mask)
    reasons = []
    for name in criteria.joints:
        index = _INDEX[name]
        if gt[index, 2] <= 0:
            continue
        x, y, score = pred[index]
        off = score <= criteria.min_score or not (np.isfinite(x) and np.isfinite(y))
        if not off:
            off = np.hypot(x - gt[index, 0], y - gt[index, 1]) > criteria.max_distance_fraction * figure_size
        if not off and distance_to_mask is not None:
            height, width = mask.shape
            inside = 0 <= x < width and 0 <= y < height
            off = not inside or distance_to_mask[int(y), int(x)] > criteria.off_mask_tolerance_fraction * figure_size
        if off:
            reasons.append(f"{name}_off")
    return reasons


# --- all stages -----------------------------------------------------------------------------------------------------


def all_stages(detection: Sequence[str], segmentation: Sequence[str], pose: Sequence[str]) -> dict:
    """Combine stage reasons: ``{"detection": bool, "segmentation": bool, "pose": bool, "all": bool,
    "reasons": ["detection:...", "segmentation:...", "pose:..."]}`` (the paper's "all stages" column)."""
    stages = {"detection": list(detection), "segmentation": list(segmentation), "pose": list(pose)}
    result: dict = {stage: not reasons for stage, reasons in stages.items()}
    result["all"] = all(result[stage] for stage in stages)
    result["reasons"] = [f"{stage}:{reason}" for stage, reasons in stages.items() for reason in reasons]
    return result
