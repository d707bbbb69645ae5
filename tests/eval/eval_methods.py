"""Segmentation methods for the scoring tests, importable by path (``eval_methods:crash``) in spawned workers."""

from __future__ import annotations

import numpy as np


def crash(crop_rgb, bbox_xywh, keypoints):
    raise RuntimeError("boom")


def wrong_shape(crop_rgb, bbox_xywh, keypoints):
    return np.ones((3, 3), np.uint8)


def wrong_dtype(crop_rgb, bbox_xywh, keypoints):
    return np.ones(crop_rgb.shape[:2], np.float32)


def crash_on_odd_width(crop_rgb, bbox_xywh, keypoints):
    if crop_rgb.shape[1] % 2:
        raise ValueError("odd")
    return np.ones(crop_rgb.shape[:2], bool)
