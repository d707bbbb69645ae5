"""Tests of eval.criteria: the ground truth succeeds; each hand-built defect fails with its own reason."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pydantic
import pytest

from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.config import load_config
from eval.criteria import (
    PoseCriteria, SuccessCriteria, all_stages, boundary_f_score, detection_failures, figure_size_px, mask_iou, pose_failures,
    segmentation_failures,
)
from eval_figures import JOINTS, figure

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def gt() -> tuple[np.ndarray, np.ndarray]:
    return figure()


def _box(mask: np.ndarray) -> list[float]:
    ys, xs = np.nonzero(mask)
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1), float(ys.max() + 1)]


# --- the ground truth succeeds ---------------------------------------------------------------------------------------


def test_ground_truth_passes_every_stage(gt) -> None:
    mask, keypoints = gt
    detection = detection_failures([_box(mask)], gt_mask=mask)
    segmentation = segmentation_failures(mask, mask, keypoints)
    pose = pose_failures(keypoints, keypoints, mask)
    assert (detection, segmentation, pose) == ([], [], [])
    assert all_stages(detection, segmentation, pose) == {
        "detection": True, "segmentation": True, "pose": True, "all": True, "reasons": []}


def test_small_outline_disagreement_still_passes(gt) -> None:
    mask, keypoints = gt
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert segmentation_failures(grown, mask, keypoints) == []


# --- segmentation defects --------------------------------------------------------------------------------------------


def test_hole_fails_with_interior_holes(gt) -> None:
    mask, keypoints = gt
    pred = mask.copy()
    pred[100:112, 120:132] = False
    assert segmentation_failures(pred, mask, keypoints) == ["interior_holes"]


def test_two_components_fail_with_multiple_polygons(gt) -> None:
    mask, keypoints = gt
    pred = mask.copy()
    pred[10:20, 10:20] = True
    assert segmentation_failures(pred, mask, keypoints) == ["multiple_polygons"]


def test_arm_fused_to_torso_fails_with_fused_limbs(gt) -> None:
    mask, keypoints = gt
    pred = mask.astype(np.uint8)
    # Fill the background between the left arm and the torso: shoulder, wrist, hip.
    cv2.fillPoly(pred, [np.array([JOINTS["left_shoulder"], (190, 150), JOINTS["left_hip"], (153, 100)])], 1)
    reasons = segmentation_failures(pred.astype(bool), mask, keypoints)
    assert "fused_limbs" in reasons


def test_legs_fused_fail_with_fused_limbs(gt) -> None:
    mask, keypoints = gt
    pred = mask.astype(np.uint8)
    cv2.fillPoly(pred, [np.array([JOINTS["right_hip"], JOINTS["left_hip"], JOINTS["left_ankle"],
                                  JOINTS["right_ankle"]])], 1)
    assert "fused_limbs" in segmentation_failures(pred.astype(bool), mask, keypoints)


def test_fused_limbs_needs_keypoints(gt) -> None:
    mask, _ = gt
    pred = mask.astype(np.uint8)
    cv2.fillPoly(pred, [np.array([JOINTS["left_shoulder"], (190, 150), JOINTS["left_hip"], (153, 100)])], 1)
    assert "fused_limbs" not in segmentation_failures(pred.astype(bool), mask, None)


def test_missing_foot_fails_with_missing_parts(gt) -> None:
    mask, keypoints = gt
    pred = mask.copy()
    pred[222:, 140:] = False  # the left foot and ankle
    assert "missing_parts" in segmentation_failures(pred, mask, keypoints)


def test_background_blob_attached_fails_with_includes_background(gt) -> None:
    mask, keypoints = gt
    pred = mask.copy()
    pred[40:75, 150:200] = True  # a box of paper glued to the head and shoulder
    reasons = segmentation_failures(pred, mask, keypoints)
    assert "includes_background" in reasons
    assert "multiple_polygons" not in reasons


def test_loose_mask_fails_with_not_tight(gt) -> None:
    mask, keypoints = gt
    hull = cv2.convexHull(np.argwhere(mask)[:, ::-1].astype(np.int32))
    pred = np.zeros(mask.shape, np.uint8)
    cv2.fillPoly(pred, [hull], 1)
    assert "not_tight" in segmentation_failures(pred.astype(bool), mask, keypoints)


def test_empty_mask(gt) -> None:
    mask, keypoints = gt
    assert segmentation_failures(np.zeros_like(mask), mask, keypoints) == ["empty_mask"]


def test_shape_mismatch_is_an_error(gt) -> None:
    mask, keypoints = gt
    with pytest.raises(ValueError, match="differ in shape"):
        segmentation_failures(mask[:-1], mask, keypoints)


# --- detection -------------------------------------------------------------------------------------------------------


def test_box_cutting_off_the_feet_fails(gt) -> None:
    mask, _ = gt
    x0, y0, x1, _ = _box(mask)
    assert detection_failures([[x0, y0, x1, 200]], gt_mask=mask) == ["cuts_off_figure"]


def test_detection_reasons(gt) -> None:
    mask, _ = gt
    box = _box(mask)
    assert detection_failures(np.zeros((0, 4)), gt_mask=mask) == ["no_detection"]
    assert detection_failures([[0, 0, 20, 20]], gt_mask=mask) == ["no_detection", "false_detection"]
    assert detection_failures([box, [0, 0, 20, 20]], gt_mask=mask) == ["false_detection"]
    assert detection_failures([box, [box[0], box[1], box[2], 150]], gt_mask=mask) == ["multiple_detections"]
    wide = [box[0] - 60, box[1], box[2], box[3]]
    assert detection_failures([wide], gt_mask=mask) == ["includes_other_marks"]
    # Without a mask the GT box stands in for it.
    assert detection_failures([[box[0], box[1], box[2], 200]], gt_box_xyxy=box) == ["cuts_off_figure"]


# --- pose ------------------------------------------------------------------------------------------------------------


def test_misplaced_wrist_fails_with_its_name(gt) -> None:
    mask, keypoints = gt
    pred = keypoints.copy()
    pred[KEYPOINT_NAMES.index("left_wrist"), :2] = (128, 110)  # on the torso: on the mask, far from the wrist
    assert pose_failures(pred, keypoints, mask) == ["left_wrist_off"]


def test_joint_off_the_mask_fails_even_when_close(gt) -> None:
    mask, keypoints = gt
    size = figure_size_px(mask)
    criteria = PoseCriteria(max_distance_fraction=0.2, off_mask_tolerance_fraction=0.02)
    pred = keypoints.copy()
    index = KEYPOINT_NAMES.index("right_ankle")
    pred[index, 0] += 0.15 * size  # close enough by distance, but in the background between the legs
    assert not mask[int(pred[index, 1]), int(pred[index, 0])]
    assert pose_failures(pred, keypoints, mask, criteria=criteria) == ["right_ankle_off"]
    assert pose_failures(pred, keypoints, None, figure_size=size, criteria=criteria) == []


def test_missing_prediction_and_unlabelled_gt(gt) -> None:
    mask, keypoints = gt
    pred = keypoints.copy()
    pred[KEYPOINT_NAMES.index("nose"), 2] = 0  # not predicted
    labels = keypoints.copy()
    labels[KEYPOINT_NAMES.index("left_knee"), 2] = 0  # not labelled: not judged
    pred[KEYPOINT_NAMES.index("left_knee"), :2] = (0, 0)
    assert pose_failures(pred, labels, mask) == ["nose_off"]


def test_all_stages_collects_reasons() -> None:
    result = all_stages(["cuts_off_figure"], [], ["left_wrist_off"])
    assert result["all"] is False and result["segmentation"] is True
    assert result["reasons"] == ["detection:cuts_off_figure", "pose:left_wrist_off"]


# --- measures and config ---------------------------------------------------------------------------------------------


def test_measures(gt) -> None:
    mask, _ = gt
    assert mask_iou(mask, mask) == 1.0 and boundary_f_score(mask, mask, 1.0) == 1.0
    shifted = np.roll(mask, 6, axis=1)
    assert mask_iou(shifted, mask) < 0.9
    assert boundary_f_score(shifted, mask, 1.0) < boundary_f_score(shifted, mask, 8.0) <= 1.0


def test_config_file_matches_defaults_and_rejects_typos(tmp_path: Path) -> None:
    resolved = load_config(REPO_ROOT / "configs" / "eval" / "success.yaml", SuccessCriteria)
    assert resolved.model == SuccessCriteria()
    with pytest.raises(pydantic.ValidationError):
        SuccessCriteria(segmentation={"min_iuo": 0.5})
