"""Metadata of the Amateur Drawings Dataset's single category, living with the dataset (detectron2 style).

Keypoints are the 17 of MS-COCO, in COCO's order; arrays of them have shape ``(17, 3)`` as x, y, visibility
(0 = not labelled, 1 = labelled but hidden, 2 = visible).
"""

from __future__ import annotations

KEYPOINT_NAMES: tuple[str, ...] = (
    "nose",
    "left_eye",
    "right_eye",
    "left_ear",
    "right_ear",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
)
NUM_KEYPOINTS = len(KEYPOINT_NAMES)

#: The joints the animation rig is built from and the paper's pose criterion judges (eyes and ears are not used).
RIG_JOINTS: tuple[str, ...] = (
    "nose", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
)

#: COCO's skeleton, as 1-based keypoint index pairs exactly as written in COCO files.
SKELETON_1BASED: tuple[tuple[int, int], ...] = (
    (16, 14), (14, 12), (17, 15), (15, 13), (12, 13), (6, 12), (7, 13), (6, 7), (6, 8),
    (7, 9), (8, 10), (9, 11), (2, 3), (1, 2), (1, 3), (2, 4), (3, 5), (4, 6), (5, 7),
)
#: The same skeleton as 0-based index pairs, for array code.
SKELETON: tuple[tuple[int, int], ...] = tuple((a - 1, b - 1) for a, b in SKELETON_1BASED)

#: Pairs swapped by a horizontal flip (0-based indices).
KEYPOINT_FLIP_PAIRS: tuple[tuple[int, int], ...] = ((1, 2), (3, 4), (5, 6), (7, 8), (9, 10), (11, 12), (13, 14), (15, 16))


def flip_index() -> list[int]:
    """Permutation that maps each keypoint to its mirror partner (``keypoints[flip_index()]`` after a flip)."""
    order = list(range(NUM_KEYPOINTS))
    for left, right in KEYPOINT_FLIP_PAIRS:
        order[left], order[right] = right, left
    return order


#: COCO's per-keypoint OKS sigmas (pycocotools' defaults), in KEYPOINT_NAMES order.
COCO_KEYPOINT_SIGMAS: tuple[float, ...] = (
    0.026, 0.025, 0.025, 0.035, 0.035, 0.079, 0.079, 0.072, 0.072, 0.062, 0.062, 0.107, 0.107, 0.087, 0.087,
    0.089, 0.089,
)

CATEGORY_ID = 1
CATEGORY_NAME = "human figure"


def category_dict() -> dict:
    """The COCO ``categories[0]`` entry for the human-figure class."""
    return {
        "id": CATEGORY_ID,
        "name": CATEGORY_NAME,
        "supercategory": "person",
        "keypoints": list(KEYPOINT_NAMES),
        "skeleton": [list(pair) for pair in SKELETON_1BASED],
    }
