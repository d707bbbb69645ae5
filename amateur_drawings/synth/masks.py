"""Ground-truth masks as the paper requires them (Method, Figure Segmentation): one solid polygon.

A figure's mask is its footprint (regions + ink) made solid: holes filled, and parts drawn apart from the
body (a detached limb, a floating hair stroke, a pen lift in a stick limb) joined to the largest part by a
straight *bridge* across the shortest gap, so that every body part stays in the one polygon. Specks below
``min_part_px`` are dropped. Keypoints are then moved, if needed, onto the mask.
"""

from __future__ import annotations

import cv2
import numpy as np



def fill_holes(mask: np.ndarray) -> np.ndarray:
    """uint8 0/1 mask with every enclosed hole filled (the outer contours, drawn solid)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    solid = np.zeros(mask.shape, dtype=np.uint8)
    if contours:
        cv2.drawContours(solid, contours, -1, 1, thickness=cv2.FILLED)
    return solid


def _nearest_pair(part: np.ndarray, body: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closest points (x, y) between the boundaries of two disjoint masks."""
    part_points = np.concatenate(cv2.findContours(part, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]).reshape(-1, 2)
    body_points = np.concatenate(cv2.findContours(body, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]).reshape(-1, 2)
    # Subsample long boundaries: the bridge only needs to be near-shortest.
    part_points = part_points[:: max(1, len(part_points) // 400)].astype(np.float32)
    body_points = body_points[:: max(1, len(body_points) // 1500)].astype(np.float32)
    d2 = ((part_points[:, None, :] - body_points[None, :, :]) ** 2).sum(-1)
    i, j = np.unravel_index(int(np.argmin(d2)), d2.shape)
    return part_points[i], body_points[j]


def solidify(mask: np.ndarray, bridge_width_px: float, min_part_px: int) -> tuple[np.ndarray, int]:
    """One solid connected region from ``mask``: holes filled, parts bridged to the largest, specks dropped.

    Returns the uint8 0/1 mask and the number of bridges drawn.
    """
    mask = mask.astype(np.uint8)
    x, y, w, h = cv2.boundingRect(mask)
    result = np.zeros(mask.shape, dtype=np.uint8)
    if w == 0 or h == 0:
        return result, 0
    # Work on the mask's bounding box only (bridges stay inside it: they join points of the mask).
    pad = int(np.ceil(bridge_width_px)) + 2
    x0, y0 = max(0, x - pad), max(0, y - pad)
    x1, y1 = min(mask.shape[1], x + w + pad), min(mask.shape[0], y + h + pad)
    solid, bridges = _solidify(mask[y0:y1, x0:x1], bridge_width_px, min_part_px)
    result[y0:y1, x0:x1] = solid
    return result, bridges


def _solidify(mask: np.ndarray, bridge_width_px: float, min_part_px: int) -> tuple[np.ndarray, int]:
    solid = fill_holes(mask)
    bridges = 0
    for _ in range(32):
        count, labels, stats, _ = cv2.connectedComponentsWithStats(solid, connectivity=8)
        if count <= 2:
            break
        areas = stats[1:, cv2.CC_STAT_AREA]
        order = np.argsort(-areas) + 1
        main = order[0]
        others = [label for label in order[1:] if stats[label, cv2.CC_STAT_AREA] >= min_part_px]
        for label in order[1:]:
            if stats[label, cv2.CC_STAT_AREA] < min_part_px:
                solid[labels == label] = 0
        if not others:
            break
        body = (labels == main).astype(np.uint8)
        part = (labels == others[0]).astype(np.uint8)
        a, b = _nearest_pair(part, body)
        thickness = max(2, int(round(bridge_width_px)))
        cv2.line(solid, tuple(int(v) for v in np.round(a)), tuple(int(v) for v in np.round(b)), 1, thickness)
        bridges += 1
        solid = fill_holes(solid)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(solid, connectivity=8)
    if count > 2:
        main = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        solid = (labels == main).astype(np.uint8)
    return solid, bridges


def snap_to_mask(points_xy: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Move each point that is off the mask onto the nearest mask pixel.

    A point stays if the pixel it rounds to and the pixel it floors to are both on the mask; a moved point gets
    that pixel's integer coordinates, so it lies on the mask whichever way a reader turns it into a pixel.
    """
    mask = mask.astype(bool)
    height, width = mask.shape
    points = np.asarray(points_xy, dtype=np.float64).copy()
    everywhere = None

    def on(ix: int, iy: int) -> bool:
        return 0 <= ix < width and 0 <= iy < height and bool(mask[iy, ix])

    for k, (x, y) in enumerate(points):
        if on(int(round(x)), int(round(y))) and on(int(np.floor(x)), int(np.floor(y))):
            continue
        ix, iy = int(round(x)), int(round(y))
        found = None
        for radius in (6, 24):
            x0, y0 = max(0, ix - radius), max(0, iy - radius)
            ys, xs = np.nonzero(mask[y0:min(height, iy + radius + 1), x0:min(width, ix + radius + 1)])
            if len(xs):
                i = int(np.argmin((xs + x0 - x) ** 2 + (ys + y0 - y) ** 2))
                found = (xs[i] + x0, ys[i] + y0)
                break
        if found is None:
            if everywhere is None:
                everywhere = np.argwhere(mask)
            iy2, ix2 = everywhere[int(np.argmin((everywhere[:, 1] - x) ** 2 + (everywhere[:, 0] - y) ** 2))]
            found = (ix2, iy2)
        points[k] = found
    return points
