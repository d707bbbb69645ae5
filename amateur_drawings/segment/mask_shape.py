"""A mask's shape: what a flood from outside the image reaches (so its holes and its filled area), and its pieces.
One implementation for the image-processing segmentation (fill the holes), the mask selector (pieces and holes of
a Mask R-CNN mask) and the evaluation's segmentation criteria (``interior_holes``, ``multiple_polygons``)."""

from __future__ import annotations

import cv2
import numpy as np

REACHED, ON_MASK, HOLE = 2, 1, 0


def flood_from_outside(mask: np.ndarray, connectivity: int = 4) -> np.ndarray:
    """uint8 ``(H, W)``: :data:`REACHED` on background that a flood from outside the image reaches through
    ``connectivity``-connected (4 or 8) background, :data:`ON_MASK` on the mask, :data:`HOLE` on the rest. One
    floodFill on a 1-px zero frame reaches every edge-touching background region at once."""
    mask = np.asarray(mask)
    figure = mask.view(np.uint8) if mask.dtype == np.bool_ else (mask != 0).view(np.uint8)
    framed = cv2.copyMakeBorder(figure, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    cv2.floodFill(framed, None, (0, 0), REACHED, flags=connectivity)
    return framed[1:-1, 1:-1]


def holes(mask: np.ndarray) -> np.ndarray:
    """Bool: background pixels (4-connected) that no path from outside the image reaches."""
    return flood_from_outside(mask, 4) == HOLE


def count_pieces(mask: np.ndarray, min_area_px: float = 0.0) -> int:
    """The mask's 8-connected pieces larger than ``min_area_px`` pixels."""
    _, _, stats, _ = cv2.connectedComponentsWithStats(np.asarray(mask).astype(np.uint8), connectivity=8)
    return int(np.sum(stats[1:, cv2.CC_STAT_AREA] > min_area_px))
