"""Conversions between the three mask encodings COCO uses: polygons, RLE and binary rasters.

Polygons are flat ``[x1, y1, x2, y2, ...]`` sequences in pixel coordinates; rasters are ``(H, W)`` bool arrays.
"""

from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np
from pycocotools import mask as coco_mask

from amateur_drawings.errors import AnnotationError
from amateur_drawings.safety.limits import check_image_size


def polygons_to_mask(polygons: Sequence[Sequence[float]], height: int, width: int) -> np.ndarray:
    """Rasterise COCO polygons (pycocotools' rule, so areas agree with COCO's evaluation) into a bool mask."""
    height, width = _checked_size(height, width, "polygon mask")
    rles = polygons_to_rles(polygons, height, width)
    if not rles:
        return np.zeros((height, width), dtype=bool)
    return coco_mask.decode(coco_mask.merge(rles)).astype(bool)


def polygons_to_rles(polygons: Sequence[Sequence[float]], height: int, width: int) -> list:
    """pycocotools' RLEs of the polygons with at least three vertices (the one way polygons reach its rasteriser).

    Its rasteriser walks every edge pixel by pixel in 32-bit integers, so a vertex at 1e8 px hangs it and one at
    1e9 px crashes it. A polygon reaching further than the image's own size outside the image is first clipped to
    ``[-width, 2 width] x [-height, 2 height]`` (Sutherland-Hodgman); every polygon within that range (all real
    annotations) reaches pycocotools unchanged. A non-finite vertex is an :class:`AnnotationError`."""
    height, width = _checked_size(height, width, "polygon mask")
    flat = []
    for polygon in polygons:
        polygon = np.asarray(polygon, dtype=np.float64).ravel()
        if len(polygon) < 6:
            continue
        if not np.isfinite(polygon).all():
            raise AnnotationError("polygon contains NaN or infinity")
        x, y = polygon[0::2], polygon[1::2]
        if x.min() < -width or y.min() < -height or x.max() > 2 * width or y.max() > 2 * height:
            polygon = _clip_polygon(polygon.reshape(-1, 2), width, height).ravel()
            if len(polygon) < 6:
                continue
        flat.append(polygon.tolist())
    return coco_mask.frPyObjects(flat, height, width) if flat else []


def _clip_polygon(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """``(N, 2)`` polygon clipped to ``[-width, 2 width] x [-height, 2 height]`` (Sutherland-Hodgman, an edge at a
    time)."""
    for axis, limit, keep_below in ((0, -width, False), (0, 2 * width, True), (1, -height, False),
                                    (1, 2 * height, True)):
        if len(points) == 0:
            break
        inside = points[:, axis] <= limit if keep_below else points[:, axis] >= limit
        out = []
        for k in range(len(points)):
            current, previous = points[k], points[k - 1]
            if inside[k] != inside[k - 1]:
                t = (limit - previous[axis]) / (current[axis] - previous[axis])
                out.append(previous + t * (current - previous))
            if inside[k]:
                out.append(current)
        points = np.asarray(out, dtype=np.float64).reshape(-1, 2)
    return points


def rle_to_mask(rle: dict) -> np.ndarray:
    """Decode a COCO RLE (compressed string or uncompressed list ``counts``) into a bool mask; an RLE whose size is
    above the limits or whose counts do not cover it is an :class:`AnnotationError` (pycocotools is never asked)."""
    try:
        height, width = (int(v) for v in rle["size"])
    except (TypeError, ValueError, KeyError):
        raise AnnotationError(f"RLE size must be [height, width], got {str(rle.get('size'))[:60]}") from None
    height, width = _checked_size(height, width, "RLE")
    counts = rle.get("counts")
    if isinstance(counts, list):
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in counts) \
                or sum(counts) != height * width:
            raise AnnotationError(f"RLE counts must be non-negative integers summing to {height}x{width}")
        rle = coco_mask.frPyObjects(rle, height, width)
    elif not isinstance(counts, (str, bytes)):
        raise AnnotationError(f"RLE counts must be a string or a list, got {type(counts).__name__}")
    try:
        return coco_mask.decode(rle).astype(bool)
    except ValueError as error:  # pycocotools: counts that do not cover size, or a malformed string
        raise AnnotationError(f"RLE of size [{height}, {width}]: {error}") from None


def _checked_size(height: int, width: int, what: str) -> tuple[int, int]:
    """``(height, width)`` within the limits on recorded sizes, checked before pycocotools sees them (its
    rasteriser's 32-bit arithmetic overflows on larger images)."""
    width, height = check_image_size(width, height, what)
    return height, width


def mask_to_rle(mask: np.ndarray) -> dict:
    """Encode a bool mask as compressed COCO RLE with a JSON-ready string ``counts``."""
    rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": [int(v) for v in rle["size"]], "counts": rle["counts"].decode("ascii")}


def mask_to_polygon(mask: np.ndarray, epsilon_px: float = 0.35) -> np.ndarray:
    """The outer boundary of the largest region as a flat COCO polygon ``[x1, y1, ...]`` that rasterises back to
    the mask (empty array when the mask is empty).

    cv2 contours run through the centres of boundary pixels, so a polygon made of them loses half a pixel all
    round (a 3-px stroke would lose a third of its area). Each point is pushed half a pixel outward, onto the pixel
    edges, and shifted by half a pixel into COCO's continuous coordinates, where pixel ``i`` spans ``[i, i + 1)``;
    thin stick-figure masks then keep IoU > 0.97 with their polygon. ``epsilon_px`` simplifies the outline
    (``cv2.approxPolyDP``); 0 keeps every boundary pixel.
    """
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return np.zeros(0, dtype=np.float64)
    contour = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    if len(contour) < 3:
        x, y = contour[0]
        return np.array([x, y, x + 1, y, x + 1, y + 1, x, y + 1], dtype=np.float64)
    tangent = np.roll(contour, -1, axis=0) - np.roll(contour, 1, axis=0)
    normal = np.stack([tangent[:, 1], -tangent[:, 0]], axis=1)
    normal /= np.maximum(np.abs(normal).max(axis=1, keepdims=True), 1e-9)
    x, y = contour[:, 0], contour[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    outward = 1.0 if signed_area > 0 else -1.0
    points = contour + outward * 0.5 * normal
    if epsilon_px > 0 and len(points) > 8:
        points = cv2.approxPolyDP(points.astype(np.float32).reshape(-1, 1, 2), epsilon_px, True).reshape(-1, 2)
    return (points.astype(np.float64) + 0.5).reshape(-1)


def polygon_iou(polygon: np.ndarray, mask: np.ndarray) -> float:
    """IoU between a COCO polygon rasterised by pycocotools and a bool mask."""
    raster = polygons_to_mask([polygon], *mask.shape)
    mask = mask.astype(bool)
    union = np.logical_or(raster, mask).sum()
    return float(np.logical_and(raster, mask).sum() / union) if union else 1.0


def mask_bbox_xywh(mask: np.ndarray) -> np.ndarray:
    """Tight box ``[x, y, w, h]`` around the mask's pixels (pixel-extent convention: one pixel is 1 × 1)."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return np.zeros(4, dtype=np.float64)
    x0, x1, y0, y1 = cols[0], cols[-1] + 1, rows[0], rows[-1] + 1
    return np.array([x0, y0, x1 - x0, y1 - y0], dtype=np.float64)
