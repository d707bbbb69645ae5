"""Conversions between the three mask encodings COCO uses: polygons, RLE and binary rasters.

Polygons are flat ``[x1, y1, x2, y2, ...]`` sequences in pixel coordinates; rasters are ``(H, W)`` bool arrays.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np
from pycocotools import mask as coco_mask


def polygons_to_mask(polygons: Sequence[Sequence[float]], height: int, width: int) -> np.ndarray:
    """Rasterise COCO polygons (pycocotools' rule, so areas agree with COCO's evaluation) into a bool mask."""
    polygons = [np.asarray(p, dtype=np.float64).ravel().tolist() for p in polygons if len(p) >= 6]
    if not polygons:
        return np.zeros((height, width), dtype=bool)
    rles = coco_mask.frPyObjects(polygons, height, width)
    return coco_mask.decode(coco_mask.merge(rles)).astype(bool)


def rle_to_mask(rle: dict) -> np.ndarray:
    """Decode a COCO RLE (compressed string or uncompressed list ``counts``) into a bool mask."""
    height, width = (int(v) for v in rle["size"])
    if isinstance(rle["counts"], list):
        rle = coco_mask.frPyObjects(rle, height, width)
    return coco_mask.decode(rle).astype(bool)


def mask_to_rle(mask: np.ndarray) -> dict:
    """Encode a bool mask as compressed COCO RLE with a JSON-ready string ``counts``."""
    rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


def mask_to_polygon(mask: np.ndarray) -> np.ndarray:
    """Outer contour of the largest connected region as a flat float array ``[x1, y1, ...]`` (empty if none)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return np.zeros(0, dtype=np.float64)
    largest = max(contours, key=cv2.contourArea)
    return largest.reshape(-1).astype(np.float64)


def mask_bbox_xywh(mask: np.ndarray) -> np.ndarray:
    """Tight box ``[x, y, w, h]`` around the mask's pixels (pixel-extent convention: one pixel is 1 × 1)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return np.zeros(4, dtype=np.float64)
    x0, x1, y0, y1 = cols[0], cols[-1] + 1, rows[0], rows[-1] + 1
    return np.array([x0, y0, x1 - x0, y1 - y0], dtype=np.float64)
