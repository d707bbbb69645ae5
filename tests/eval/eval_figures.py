"""A hand-built stick figure (mask and joints) for the criteria tests: arms hang beside the torso with background
between arm and torso, and the legs stand apart, so the fused-limb check has gaps to judge."""

from __future__ import annotations

import cv2
import numpy as np

from amateur_drawings.coco.schema import KEYPOINT_NAMES

SIZE = 256
JOINTS = {
    "nose": (128, 50), "left_shoulder": (150, 80), "right_shoulder": (106, 80),
    "left_elbow": (167, 115), "right_elbow": (89, 115), "left_wrist": (185, 150), "right_wrist": (71, 150),
    "left_hip": (141, 158), "right_hip": (115, 158), "left_knee": (151, 196), "right_knee": (105, 196),
    "left_ankle": (161, 232), "right_ankle": (95, 232),
}


def figure() -> tuple[np.ndarray, np.ndarray]:
    """``(mask (256, 256) bool, keypoints (17, 3))``; eyes and ears unlabelled."""
    canvas = np.zeros((SIZE, SIZE), np.uint8)
    cv2.circle(canvas, (128, 50), 20, 1, -1)
    cv2.rectangle(canvas, (103, 70), (153, 160), 1, -1)
    for side in ("left", "right"):
        cv2.line(canvas, JOINTS[f"{side}_shoulder"], JOINTS[f"{side}_wrist"], 1, 10)
        cv2.line(canvas, JOINTS[f"{side}_hip"], JOINTS[f"{side}_ankle"], 1, 12)
    keypoints = np.zeros((len(KEYPOINT_NAMES), 3))
    for name, (x, y) in JOINTS.items():
        keypoints[KEYPOINT_NAMES.index(name)] = (x + 0.5, y + 0.5, 2)
    return canvas.astype(bool), keypoints
