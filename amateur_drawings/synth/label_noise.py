""""User-accepted" labels: exact ground truth edited the way the demo's users left it.

The paper (Amateur Drawing Dataset) found that 35% of boxes, 20% of masks and 29% of skeletons had been
modified by users. Each of the three is edited independently at its configured rate; every edit is recorded.
After a mask edit the mask is flood filled and only its largest region is kept, as the demo's UI does
(Method, User Interface).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from amateur_drawings.coco.masks import mask_bbox_xywh
from amateur_drawings.coco.schema import KEYPOINT_NAMES, flip_index
from amateur_drawings.synth.config import LabelNoiseConfig
from amateur_drawings.synth.masks import fill_holes

MASK_EDITS = ("dilate", "erode", "blob", "limb_cut")
KEYPOINT_EDITS = ("jitter", "swap", "displaced")
_LIMB_ENDS = [KEYPOINT_NAMES.index(name) for name in ("left_wrist", "right_wrist", "left_ankle", "right_ankle")]
_ARM_PAIRS = [(5, 6), (7, 8), (9, 10)]
_LEG_PAIRS = [(11, 12), (13, 14), (15, 16)]


@dataclass(frozen=True)
class NoisyLabel:
    mask: np.ndarray  # (H, W) bool
    keypoints: np.ndarray  # (17, 3) float32
    bbox_xywh: np.ndarray  # (4,) float64
    #: {"bbox": bool, "mask": False or one of MASK_EDITS, "keypoints": False or one of KEYPOINT_EDITS}
    edits: dict


def _largest(mask: np.ndarray) -> np.ndarray:
    solid = fill_holes(mask)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(solid, connectivity=8)
    if count <= 2:
        return solid
    return (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)


def _edit_mask(mask: np.ndarray, keypoints: np.ndarray, edit: str, rng: np.random.Generator) -> np.ndarray:
    mask = mask.astype(np.uint8)
    size = float(mask_bbox_xywh(mask)[2:].max())
    if edit in ("dilate", "erode"):
        radius = max(1, int(round(size * rng.uniform(0.01, 0.03))))
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
        edited = cv2.dilate(mask, kernel) if edit == "dilate" else cv2.erode(mask, kernel)
    elif edit == "blob":
        # A stroke of the pencil tool that spilled onto the background at the figure's edge.
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        boundary = np.concatenate(contours).reshape(-1, 2)
        center = boundary[int(rng.integers(len(boundary)))]
        axes = (max(2, int(size * rng.uniform(0.05, 0.14))), max(2, int(size * rng.uniform(0.04, 0.1))))
        edited = mask.copy()
        cv2.ellipse(edited, (int(center[0]), int(center[1])), axes, rng.uniform(0, 180), 0, 360, 1, -1)
    else:  # limb_cut: the eraser took off a hand or a foot
        end = keypoints[_LIMB_ENDS[int(rng.integers(len(_LIMB_ENDS)))], :2]
        edited = mask.copy()
        cv2.circle(edited, (int(round(end[0])), int(round(end[1]))), max(2, int(size * rng.uniform(0.06, 0.12))), 0, -1)
    return _largest(edited)


def apply_label_noise(mask: np.ndarray, keypoints: np.ndarray, bbox_xywh: np.ndarray, rng: np.random.Generator,
                      config: LabelNoiseConfig = LabelNoiseConfig(), image_size: tuple[int, int] | None = None) -> NoisyLabel:
    """Edit one figure's exact labels at ``config``'s rates; ``image_size`` = (width, height) clips the results.

    The three draws (box, mask, keypoints) always happen in that order, so the edits of one annotation do not
    depend on the rates of the others' edits being on or off.
    """
    height, width = mask.shape if image_size is None else (image_size[1], image_size[0])
    edits: dict = {"bbox": False, "mask": False, "keypoints": False}
    box = np.asarray(bbox_xywh, dtype=np.float64).copy()
    if rng.random() < config.bbox_rate:
        x0, y0, x1, y1 = box[0], box[1], box[0] + box[2], box[1] + box[3]
        shifts = rng.normal(0.0, config.bbox_jitter_fraction, 4) * np.array([box[2], box[3], box[2], box[3]])
        shifts[np.abs(shifts) < 1.0] = 0.0
        if not shifts.any():
            shifts[int(rng.integers(4))] = rng.choice([-2.0, 2.0])
        x0, y0 = np.clip(x0 + shifts[0], 0, width - 1), np.clip(y0 + shifts[1], 0, height - 1)
        x1, y1 = np.clip(x1 + shifts[2], x0 + 1, width), np.clip(y1 + shifts[3], y0 + 1, height)
        box = np.round(np.array([x0, y0, x1 - x0, y1 - y0]), 2)
        edits["bbox"] = True
    noisy_mask = mask.astype(bool)
    if rng.random() < config.mask_rate:
        edit = MASK_EDITS[int(rng.integers(len(MASK_EDITS)))]
        edited = _edit_mask(mask, keypoints, edit, rng)
        if edit == "erode" and edited.sum() < 0.5 * mask.sum():
            # Thin (stick) figures: a 1-px erosion is all they can take.
            edited = _largest(cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)))
        if edited.sum() < 0.3 * mask.sum() or np.array_equal(edited.astype(bool), noisy_mask):
            edit = "dilate"  # the edit erased the figure or changed nothing: fall back to a visible edit
            edited = _edit_mask(mask, keypoints, edit, rng)
        noisy_mask = edited.astype(bool)
        edits["mask"] = edit
    points = np.asarray(keypoints, dtype=np.float32).copy()
    if rng.random() < config.keypoints_rate:
        shares = np.array([config.keypoint_jitter_share, config.keypoint_swap_share, config.keypoint_displaced_share])
        edit = KEYPOINT_EDITS[int(rng.choice(3, p=shares / shares.sum()))]
        diagonal = float(np.hypot(bbox_xywh[2], bbox_xywh[3]))
        if edit == "jitter":
            chosen = rng.choice(len(points), size=int(rng.integers(2, 7)), replace=False)
            points[chosen, :2] += rng.normal(0, config.keypoint_jitter_fraction * diagonal, (len(chosen), 2))
        elif edit == "swap":
            if rng.random() < 0.5:
                points = points[flip_index()]  # the whole skeleton mirrored: left and right confused
            else:
                for a, b in (_ARM_PAIRS if rng.random() < 0.5 else _LEG_PAIRS):
                    points[[a, b]] = points[[b, a]]
        else:
            # Users were told to drag joints they did not want far away from the figure (Method, User Interface).
            joint = int(rng.integers(len(points)))
            angle = rng.uniform(0, 2 * np.pi)
            points[joint, :2] += np.array([np.cos(angle), np.sin(angle)]) * diagonal * rng.uniform(0.6, 1.0)
        points[:, 0] = np.clip(points[:, 0], 0, width - 1)
        points[:, 1] = np.clip(points[:, 1], 0, height - 1)
        edits["keypoints"] = edit
    return NoisyLabel(mask=noisy_mask, keypoints=points, bbox_xywh=box, edits=edits)

