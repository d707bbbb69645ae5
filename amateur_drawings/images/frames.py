"""Coordinate frames: map annotations from the frame a COCO file recorded to the image actually on disk.

Some copies of the dataset store each image cropped to its annotations and/or downscaled, so the image on disk is
not the ``width`` x ``height`` of its ``images[]`` entry. :func:`infer_frame` works out which happened from the
sizes alone; :class:`FrameTransform` moves points, boxes, keypoints, polygons and RLE masks accordingly.

Coordinates are continuous pixel coordinates as in COCO: pixel ``i`` covers ``[i, i + 1)``. Sizes are
``(width, height)``; boxes are COCO ``[x, y, w, h]``; keypoints are ``(17, 3)`` rows of x, y, visibility.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import cv2
import numpy as np
from pycocotools import mask as mask_utils


@dataclasses.dataclass(frozen=True)
class FrameTransform:
    """Recorded frame -> disk frame: ``x' = (x - offset_x) * scale_x``, ``y' = (y - offset_y) * scale_y``."""

    scale_x: float = 1.0
    scale_y: float = 1.0
    offset_x: float = 0.0
    offset_y: float = 0.0

    def __post_init__(self) -> None:
        if not (self.scale_x > 0 and self.scale_y > 0):
            raise ValueError(f"scales must be positive, got {self.scale_x}, {self.scale_y}")

    @property
    def is_identity(self) -> bool:
        """True when the transform changes nothing (exact comparison: sizes are integers, scales ratios of them)."""
        return (self.scale_x, self.scale_y, self.offset_x, self.offset_y) == (1.0, 1.0, 0.0, 0.0)

    def inverse(self) -> FrameTransform:
        """Disk frame -> recorded frame (for mapping predictions back)."""
        return FrameTransform(
            1.0 / self.scale_x, 1.0 / self.scale_y, -self.offset_x * self.scale_x, -self.offset_y * self.scale_y
        )

    def apply_points(self, xy: np.ndarray) -> np.ndarray:
        """``(N, 2)`` x, y points -> ``(N, 2)`` float64 points in the disk frame."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"points must have shape (N, 2), got {xy.shape}")
        return (xy - (self.offset_x, self.offset_y)) * (self.scale_x, self.scale_y)

    def apply_bbox_xywh(self, bbox_xywh: np.ndarray) -> np.ndarray:
        """COCO ``[x, y, w, h]`` box, shape ``(4,)`` (or ``(N, 4)``) -> the same in the disk frame; no clipping."""
        box = np.asarray(bbox_xywh, dtype=np.float64)
        if box.shape[-1] != 4:
            raise ValueError(f"boxes must have shape (4,) or (N, 4), got {box.shape}")
        scale = np.array([self.scale_x, self.scale_y, self.scale_x, self.scale_y])
        shift = np.array([self.offset_x, self.offset_y, 0.0, 0.0])
        return (box - shift) * scale

    def apply_keypoints(self, keypoints: np.ndarray) -> np.ndarray:
        """``(K, 3)`` x, y, visibility -> the same in the disk frame; rows with visibility 0 are left as they are."""
        keypoints = np.array(keypoints, dtype=np.float64)
        if keypoints.ndim != 2 or keypoints.shape[1] != 3:
            raise ValueError(f"keypoints must have shape (K, 3), got {keypoints.shape}")
        labelled = keypoints[:, 2] > 0
        keypoints[labelled, :2] = self.apply_points(keypoints[labelled, :2])
        return keypoints

    def apply_polygons(self, polygons: list[list[float]]) -> list[list[float]]:
        """COCO polygons (flat ``[x1, y1, x2, y2, ...]`` lists) -> the same in the disk frame."""
        moved = []
        for polygon in polygons:
            flat = np.asarray(polygon, dtype=np.float64)
            if flat.ndim != 1 or flat.size % 2:
                raise ValueError(f"a polygon must be a flat list of x, y pairs, got {flat.size} numbers")
            moved.append(self.apply_points(flat.reshape(-1, 2)).ravel().tolist())
        return moved

    def apply_rle(self, rle: dict, out_size: tuple[int, int]) -> dict:
        """COCO RLE (compressed or not) -> compressed RLE of size ``out_size`` = (width, height) in the disk frame.

        Downscaled axes are area-averaged and the result thresholded at half coverage; upscaled axes and sub-pixel
        shifts are interpolated bilinearly, then thresholded the same way. ``counts`` comes back as ``str``.
        """
        out_width, out_height = (int(value) for value in out_size)
        # Cut the covered region first (the integer part of the offset): an integer crop then a resize, what
        # dataset copiers do, is then reproduced exactly, and only the region is resampled.
        left, top = math.floor(self.offset_x), math.floor(self.offset_y)
        right = math.ceil(self.offset_x + out_width / self.scale_x - 1e-6)
        bottom = math.ceil(self.offset_y + out_height / self.scale_y - 1e-6)
        region = _cut(_decode_rle(rle), left, top, right, bottom).astype(np.float32)
        offset_x, offset_y = self.offset_x - left, self.offset_y - top
        area_x, area_y = min(self.scale_x, 1.0), min(self.scale_y, 1.0)
        if (area_x, area_y) != (1.0, 1.0):
            region = cv2.resize(region, (0, 0), fx=area_x, fy=area_y, interpolation=cv2.INTER_AREA)
        # The remaining up-scale and sub-pixel shift, in pixel-index coordinates (cv2 puts pixel centres at integers).
        rest_x, rest_y = self.scale_x / area_x, self.scale_y / area_y
        matrix = np.array(
            [
                [rest_x, 0.0, 0.5 * rest_x - offset_x * self.scale_x - 0.5],
                [0.0, rest_y, 0.5 * rest_y - offset_y * self.scale_y - 0.5],
            ]
        )
        warped = cv2.warpAffine(region, matrix, (out_width, out_height), flags=cv2.INTER_LINEAR)
        encoded = mask_utils.encode(np.asfortranarray(warped >= 0.5, dtype=np.uint8))
        return {"size": [out_height, out_width], "counts": encoded["counts"].decode("ascii")}


FrameKind = Literal["identity", "rescale", "crop", "orientation_swap", "inconsistent"]


@dataclasses.dataclass(frozen=True)
class FrameResult:
    """What :func:`infer_frame` decided. ``transform`` is None exactly when ``consistent`` is False.

    ``ambiguous`` is True when both a whole-image rescale and the bbox crop fit the sizes but would put the
    annotations in different places; the rescale is chosen and ``reason`` names the other candidate.
    """

    consistent: bool
    kind: FrameKind
    transform: FrameTransform | None
    reason: str
    ambiguous: bool = False


def infer_frame(
    recorded_wh: tuple[int, int],
    disk_wh: tuple[int, int],
    bboxes_xywh: np.ndarray,
    tolerance_px: float = 2.0,
    padding_px: float = 0.0,
) -> FrameResult:
    """Decide how the disk image relates to the recorded frame, from sizes and the recorded ``(N, 4)`` boxes.

    Tried in order: identical size; uniform rescale (aspect ratios agree within ``tolerance_px`` disk pixels);
    width and height exactly swapped (an orientation mismatch, reported as inconsistent); crop to the union of the
    boxes grown by ``padding_px`` recorded pixels a side and clipped to the image, then optionally downscaled (never
    upscaled); swapped aspect ratio. Anything else is inconsistent, with a reason naming the sizes compared.
    """
    recorded_w, recorded_h = _positive_size(recorded_wh, "recorded_wh")
    disk_w, disk_h = _positive_size(disk_wh, "disk_wh")
    boxes = np.asarray(bboxes_xywh, dtype=np.float64).reshape(-1, 4)
    disk = f"{disk_w:g}x{disk_h:g}"
    recorded = f"{recorded_w:g}x{recorded_h:g}"

    crop = _union_crop(boxes, recorded_w, recorded_h, padding_px)
    crop_transform = None
    if crop is not None:
        crop_x, crop_y, crop_w, crop_h = crop
        downscaled = disk_w <= crop_w + tolerance_px and disk_h <= crop_h + tolerance_px
        if downscaled and _aspects_agree(crop_w, crop_h, disk_w, disk_h, tolerance_px):
            crop_transform = FrameTransform(disk_w / crop_w, disk_h / crop_h, crop_x, crop_y)

    if _aspects_agree(recorded_w, recorded_h, disk_w, disk_h, tolerance_px):
        transform = FrameTransform(disk_w / recorded_w, disk_h / recorded_h)
        if transform.is_identity:
            kind, reason = "identity", f"disk {disk} is the recorded size"
        else:
            kind, reason = "rescale", f"disk {disk} is the recorded {recorded} scaled by {transform.scale_x:.4g}"
        ambiguous = crop_transform is not None and _differ(transform, crop_transform, boxes, tolerance_px)
        if ambiguous:
            reason += f"; the bbox crop {_size(crop)} also fits (kept the whole-image {kind})"
        return FrameResult(True, kind, transform, reason, ambiguous)

    if recorded_w != recorded_h and _aspects_agree(recorded_h, recorded_w, disk_w, disk_h, tolerance_px):
        if crop_transform is None or (disk_w, disk_h) == (recorded_h, recorded_w):
            return FrameResult(
                False,
                "orientation_swap",
                None,
                f"width and height swapped: orientation mismatch (disk {disk}, recorded {recorded})",
            )

    if crop_transform is not None:
        reason = f"disk {disk} is the bbox crop {_size(crop)} at ({crop[0]:g}, {crop[1]:g})"
        if (crop_transform.scale_x, crop_transform.scale_y) != (1.0, 1.0):
            reason += f" scaled by {crop_transform.scale_x:.4g}"
        return FrameResult(True, "crop", crop_transform, reason)

    if crop is None:
        reason = f"disk {disk} matches neither the recorded {recorded} nor a bbox crop (no usable boxes)"
    else:
        reason = f"disk {disk} matches neither the recorded {recorded} nor the bbox crop {_size(crop)}"
    return FrameResult(False, "inconsistent", None, reason)


def _positive_size(size_wh: tuple[int, int], name: str) -> tuple[float, float]:
    width, height = (float(value) for value in size_wh)
    if not (width > 0 and height > 0):
        raise ValueError(f"{name} must be two positive numbers, got {size_wh}")
    return width, height


def _aspects_agree(source_w: float, source_h: float, disk_w: float, disk_h: float, tolerance_px: float) -> bool:
    """True when scaling ``source`` to the disk width (or height) predicts the other side within the tolerance."""
    return (
        abs(disk_h - source_h * disk_w / source_w) <= tolerance_px
        and abs(disk_w - source_w * disk_h / source_h) <= tolerance_px
    )


def _union_crop(
    boxes: np.ndarray, image_w: float, image_h: float, padding_px: float
) -> tuple[float, float, float, float] | None:
    """The union of ``boxes`` grown by ``padding_px`` and clipped to the image, as x, y, w, h; None if empty."""
    if len(boxes) == 0:
        return None
    x0 = max(0.0, boxes[:, 0].min() - padding_px)
    y0 = max(0.0, boxes[:, 1].min() - padding_px)
    x1 = min(image_w, (boxes[:, 0] + boxes[:, 2]).max() + padding_px)
    y1 = min(image_h, (boxes[:, 1] + boxes[:, 3]).max() + padding_px)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1 - x0, y1 - y0


def _differ(first: FrameTransform, second: FrameTransform, boxes: np.ndarray, tolerance_px: float) -> bool:
    """True when the two transforms put some box corner more than ``tolerance_px`` disk pixels apart."""
    corners = np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:]])
    return bool(np.abs(first.apply_points(corners) - second.apply_points(corners)).max() > tolerance_px)


def _size(crop: tuple[float, float, float, float]) -> str:
    return f"{crop[2]:.0f}x{crop[3]:.0f}"


def _cut(mask: np.ndarray, left: int, top: int, right: int, bottom: int) -> np.ndarray:
    """``mask[top:bottom, left:right]``, with zeros where the window leaves the mask."""
    window = np.zeros((bottom - top, right - left), mask.dtype)
    x0, y0 = max(left, 0), max(top, 0)
    x1, y1 = min(right, mask.shape[1]), min(bottom, mask.shape[0])
    if x1 > x0 and y1 > y0:
        window[y0 - top : y1 - top, x0 - left : x1 - left] = mask[y0:y1, x0:x1]
    return window


def _decode_rle(rle: dict) -> np.ndarray:
    """Decode a COCO RLE dict (``counts`` as list, str or bytes) into an ``(H, W)`` uint8 mask."""
    height, width = (int(value) for value in rle["size"])
    counts = rle["counts"]
    if isinstance(counts, list):
        rle = mask_utils.frPyObjects(rle, height, width)
    elif isinstance(counts, str):
        rle = {"size": [height, width], "counts": counts.encode("ascii")}
    return mask_utils.decode(rle)
