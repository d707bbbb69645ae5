"""Classical figure segmentation of a cropped drawing (paper, section "Figure Segmentation").

The pipeline: grayscale -> Gaussian adaptive threshold (dark ink becomes foreground) -> morphological closing,
then dilation, with square kernels -> flood fill of the background from seed points along the crop's border
(whatever the flood cannot reach is figure, so closed outlines become solid) -> keep the single region with the
largest *filled* area -> fill its holes. The result is one hole-free polygon, which the rig's textured mesh needs.

Paper text versus reference implementation
------------------------------------------
The paper says: resize the crop to a width of 400 px, convert to grayscale, threshold with "a distance of 8 pixels
to define the neighborhood and a value of 115 for C". The published reference implementation (AnimatedDrawings,
``examples/image_to_annotations.py``, ``segment``) instead

* does not resize;
* uses the per-pixel *minimum over the colour channels* as "grayscale" (a coloured crayon line stays dark in at
  least one channel, where a luminance conversion can make it nearly as bright as the paper);
* calls ``cv2.adaptiveThreshold`` with ``blockSize=115`` and ``C=8``: the text's two numbers, swapped.

:meth:`SegmentationParams.reference` (the default) follows the reference implementation; it reproduces the
reference's masks shipped in ``shared/characters/char{1,2,3}`` exactly (IoU 1.0). :meth:`SegmentationParams.paper`
follows the text as literally as OpenCV allows: OpenCV needs an odd block size >= 3, so "a distance of 8 pixels"
becomes a 17 x 17 window (8 px either side of the centre, ``2 * 8 + 1``), and C = 115 is applied to the 0-255
image, i.e. only pixels at least 115 grey levels darker than their Gaussian-weighted neighbourhood count as ink.
Read that way, the threshold finds no ink at all on the three shared characters (pencil and crayon lines are rarely
115 levels darker than their 17 px surroundings), which suggests the text transposed the two numbers. It works on
high-contrast drawings (black pen on white paper).

Other facts made explicit as parameters rather than hidden defaults: OpenCV's Gaussian window has
sigma = 0.3 * ((block_size - 1) / 2 - 1) + 0.8; the reference's ``cv2.floodFill`` is 4-connected and a seed that
lands on ink fills nothing; seeds sit every 10 px along each border (``range(0, side - 1, step)``); the 1-px
border of the crop is forced to background before the regions are measured.

Implementation notes
--------------------
The reference floods once per seed and then rasterises *every* contour into a fresh full-size array to count its
pixels, which takes up to seconds on a 1000 px photo with specks and texture. Here the flood is one
connected-components labelling of the non-ink pixels (a region is background when any seed lands in it), holes are
filled by one flood from outside a 1-px frame, and the largest region is one ``connectedComponentsWithStats`` call.
"Largest by filled area" matches the reference: a hollow outline figure counts with everything it encloses, not
with its ink pixels. Exact ties go to the region met first in raster order (the reference keeps the first contour
its contour finder returns).

Conventions: colour input is RGB (numpy / PIL order; only ``grayscale="luminance"`` depends on it); masks are
``uint8`` arrays of 0 and 255 (what ``mask.png`` holds); polygons are ``(K, 2)`` float arrays of x, y pixel
centres in the input image's frame; bounding boxes are ``[x, y, width, height]`` (COCO order).
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from numbers import Real
from typing import Literal, Sequence

import cv2
import numpy as np
from pydantic import Field, field_validator

from amateur_drawings.config.base import StrictModel
from amateur_drawings.errors import SegmentationError
from amateur_drawings.segment.mask_shape import REACHED, flood_from_outside
from amateur_drawings.util.fileio import atomic_path

__all__ = ["SegmentationParams", "SegmentationResult", "segment", "save_mask_png"]

logger = logging.getLogger(__name__)

_INTERPOLATIONS = {"area": cv2.INTER_AREA, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


class SegmentationParams(StrictModel):
    """Every knob of the segmentation. Use :meth:`reference` (the default) or :meth:`paper`, or override fields.

    Sizes are in pixels of the image the threshold sees, i.e. after the optional resize.
    """

    #: ``"min_channel"``: per-pixel minimum of R, G, B (reference); ``"luminance"``: 0.299 R + 0.587 G + 0.114 B.
    grayscale: Literal["min_channel", "luminance"] = "min_channel"
    #: Side of the Gaussian adaptive-threshold window (``cv2.adaptiveThreshold`` blockSize); odd, >= 3.
    threshold_block_size_px: int = Field(115, ge=3)
    #: Subtracted from the Gaussian-weighted local mean (0-255 scale); pixels at or below ``mean - C`` are ink.
    threshold_offset_c: float = 8.0
    #: Side of the square (all-ones) structuring element of the closing and the dilation; odd.
    kernel_size_px: int = Field(3, ge=1)
    #: ``iterations`` of ``cv2.morphologyEx(MORPH_CLOSE)``: that many dilations followed by that many erosions.
    close_iterations: int = Field(2, ge=0)
    #: Dilations after the closing.
    dilate_iterations: int = Field(2, ge=0)
    #: Spacing of the flood-fill seeds along each border, starting at the corner (reference: 10).
    border_seed_step_px: int = Field(10, ge=1)
    #: 4 or 8: how the background flood spreads (reference ``cv2.floodFill`` default: 4).
    flood_connectivity: Literal[4, 8] = 4
    #: 4 or 8: how figure pixels join into one region; holes are then background regions of the other kind.
    #: 8 is OpenCV's contour convention, so the mask's outer boundary is exactly one contour.
    figure_connectivity: Literal[4, 8] = 8
    #: Width the crop is resized to (aspect ratio kept) before thresholding; ``None`` = no resize. The mask is
    #: returned at the input resolution either way.
    resize_width_px: int | None = Field(None, ge=8)
    #: Interpolation of that resize (``"area"`` suits shrinking). The mask is scaled back (bilinear when enlarging,
    #: area when shrinking) and cut at 50 %, then its largest region is re-selected and hole-filled.
    resize_interpolation: Literal["area", "linear", "cubic"] = "area"

    @field_validator("threshold_block_size_px")
    @classmethod
    def _block_size_odd(cls, value: int) -> int:
        if value % 2 == 0:
            raise ValueError(f"threshold_block_size_px must be odd (OpenCV requirement), got {value}")
        return value

    @field_validator("kernel_size_px")
    @classmethod
    def _kernel_size_odd(cls, value: int) -> int:
        if value % 2 == 0:
            raise ValueError(f"kernel_size_px must be odd so the kernel has a centre, got {value}")
        return value

    @classmethod
    def reference(cls) -> "SegmentationParams":
        """The published AnimatedDrawings implementation: no resize, min-channel gray, blockSize 115, C 8."""
        return cls()

    @classmethod
    def paper(cls) -> "SegmentationParams":
        """The paper's text: width 400, luminance gray, 8 px neighbourhood (blockSize 2 * 8 + 1 = 17), C = 115.

        The text does not give iteration counts or seed spacing; those keep the reference's values.
        """
        return cls(grayscale="luminance", threshold_block_size_px=17, threshold_offset_c=115.0, resize_width_px=400)

    @classmethod
    def reference_resized(cls) -> "SegmentationParams":
        """The reference's thresholds on a crop resized to the paper's 400 px width: the evaluation baseline.

        The reference's fixed-size kernels assume crops a few hundred pixels wide; on small photos its dilation
        swallows the background (``eval segmentation`` on 80 synthetic 256-px photos: 0% success unresized, 24%
        resized). The paper's text resizes every crop to 400 px, so the evaluation does too.
        """
        return cls(resize_width_px=400)


@dataclass(frozen=True, eq=False)  # eq=False: element-wise array comparison has no single truth value
class SegmentationResult:
    """One figure mask. The arrays are read-only (the result is a value); copy them to edit."""

    #: ``(H, W)`` uint8, 255 on the figure and 0 elsewhere, in the frame of the whole input image.
    mask: np.ndarray
    #: ``(K, 2)`` float64, x, y of the mask's outer boundary pixels (centres) in order, in image coordinates.
    polygon: np.ndarray
    #: Number of figure pixels in ``mask``.
    area_px: int
    #: ``(x, y, width, height)`` of the crop that was segmented (the whole image when no box was given).
    bounding_box_xywh: tuple[int, int, int, int]
    #: ``(H, W)`` bool, every filled region the threshold found in the crop (the chosen one among them), in the
    #: whole image's frame: the candidates for a figure's separate parts (:func:`amateur_drawings.inference.figure`).
    regions: np.ndarray | None = None


def segment(
    image: np.ndarray,
    params: SegmentationParams | None = None,
    bbox_xywh: Sequence[float] | None = None,
    prefer: np.ndarray | None = None,
) -> SegmentationResult:
    """Segment the drawn figure in ``image`` (or in its ``bbox_xywh`` crop) into one hole-free region.

    ``prefer``: an optional ``(H, W)`` bool mask in the image's frame (a detector's mask of the chosen figure). The
    region that holds most of its pixels is kept instead of the largest (ties: the larger); when no region meets it,
    the largest, as without it. A crop that holds the figure and other drawn objects then keeps the figure.

    ``image``: ``(H, W)`` gray, ``(H, W, 3)`` RGB or ``(H, W, 4)`` RGBA, uint8. Alpha is composited over white
    paper, so fully transparent pixels count as blank background (an opaque RGBA image segments like its RGB).
    ``params``: defaults to :meth:`SegmentationParams.reference`.
    ``bbox_xywh``: ``[x, y, width, height]`` in pixels; fractional values are rounded to the nearest pixel edge
    (``round(x)``, ``round(x + width)``, as the reference crops). Only the crop is segmented (its border seeds the
    background flood); the mask is pasted back into a full-size array.

    Raises ``TypeError`` / ``ValueError`` for malformed input and :class:`SegmentationError` when no figure is found.
    """
    params = SegmentationParams.reference() if params is None else params
    if not isinstance(params, SegmentationParams):
        raise TypeError(f"params must be a SegmentationParams, got {type(params).__name__}")
    gray = _to_gray(_validated_image(image), params.grayscale)
    height, width = gray.shape
    x0, y0, x1, y1 = _validated_box(bbox_xywh, width, height)
    crop = np.ascontiguousarray(gray[y0:y1, x0:x1])
    if min(crop.shape) < 3:
        raise ValueError(f"segment: the crop is {crop.shape[1]}x{crop.shape[0]} px; at least 3x3 is needed")

    prefer_crop = None
    if prefer is not None:
        prefer = np.asarray(prefer, bool)
        if prefer.shape != (height, width):
            raise ValueError(f"segment: prefer is {prefer.shape[1]}x{prefer.shape[0]}, the image {width}x{height}")
        prefer_crop = np.ascontiguousarray(prefer[y0:y1, x0:x1])
    crop_mask, crop_regions = _segment_gray(crop, params, prefer_crop)
    if crop_mask is None:
        raise SegmentationError(
            f"segment: no figure found in the {crop.shape[1]}x{crop.shape[0]} px crop at (x={x0}, y={y0}) "
            f"(grayscale={params.grayscale}, block={params.threshold_block_size_px}, C={params.threshold_offset_c}): "
            "the threshold left no closed region inside the border (blank or too faint image?)"
        )

    mask = np.zeros((height, width), np.uint8)
    mask[y0:y1, x0:x1] = crop_mask
    regions = np.zeros((height, width), bool)
    regions[y0:y1, x0:x1] = crop_regions
    regions |= mask > 0
    regions.setflags(write=False)
    polygon = _outer_polygon(crop_mask) + np.array([x0, y0], dtype=np.float64)
    area_px = int(np.count_nonzero(crop_mask))
    mask.setflags(write=False)
    polygon.setflags(write=False)
    logger.debug("segment: figure of %d px, polygon of %d points, crop %s", area_px, len(polygon), (x0, y0, x1, y1))
    return SegmentationResult(mask=mask, polygon=polygon, area_px=area_px, bounding_box_xywh=(x0, y0, x1 - x0, y1 - y0),
                              regions=regions)


def save_mask_png(path: str | os.PathLike, mask: np.ndarray) -> None:
    """Write ``mask`` (``(H, W)`` bool, or uint8 where nonzero is figure) atomically as a 0/255 8-bit PNG."""
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.size == 0:
        raise ValueError(f"save_mask_png: mask must be a non-empty (H, W) array, got shape {mask.shape}")
    if mask.dtype != np.bool_ and mask.dtype != np.uint8:
        raise TypeError(f"save_mask_png: mask must be bool or uint8, got {mask.dtype}")
    png = np.where(mask != 0, np.uint8(255), np.uint8(0))
    # suffix=".png": cv2.imwrite picks the format from the temporary file's name, whatever ``path`` is called.
    with atomic_path(path, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), png):
            raise OSError(f"save_mask_png: OpenCV could not write {path}")


# --- steps ---------------------------------------------------------------------------------------------------------


def _validated_image(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray):
        raise TypeError(f"segment: image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise TypeError(f"segment: image must be uint8 (0-255), got dtype {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] in (3, 4))):
        raise ValueError(f"segment: image must be (H, W), (H, W, 3) RGB or (H, W, 4) RGBA, got shape {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"segment: image is empty, shape {image.shape}")
    return image


def _to_gray(image: np.ndarray, mode: str) -> np.ndarray:
    if image.ndim == 2:
        return np.ascontiguousarray(image)
    rgb = image[:, :, :3]
    if image.shape[2] == 4:
        alpha = image[:, :, 3]
        if not np.all(alpha == 255):
            # Composite over white paper so transparent pixels read as background, not as black ink.
            a = alpha.astype(np.uint16)[:, :, None]
            rgb = ((rgb.astype(np.uint16) * a + 255 * (255 - a) + 127) // 255).astype(np.uint8)
    if mode == "min_channel":
        # Two elementwise minima: ~20x faster than rgb.min(axis=2), which reduces along the 3-long inner axis.
        return np.minimum(np.minimum(rgb[:, :, 0], rgb[:, :, 1]), rgb[:, :, 2])
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)


def _validated_box(bbox_xywh: Sequence[float] | None, width: int, height: int) -> tuple[int, int, int, int]:
    if bbox_xywh is None:
        return 0, 0, width, height
    values = bbox_xywh.ravel().tolist() if isinstance(bbox_xywh, np.ndarray) else list(bbox_xywh)
    if len(values) != 4 or not all(isinstance(v, Real) and math.isfinite(v) for v in values):
        raise ValueError(f"segment: bbox_xywh must be 4 finite numbers [x, y, width, height], got {bbox_xywh!r}")
    x, y, w, h = (float(v) for v in values)
    x0, y0, x1, y1 = round(x), round(y), round(x + w), round(y + h)
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise ValueError(
            f"segment: bbox_xywh {list(bbox_xywh)} (pixels x {x0}..{x1}, y {y0}..{y1}) must have positive size and lie "
            f"inside the {width}x{height} image"
        )
    return x0, y0, x1, y1


def _segment_gray(gray: np.ndarray, params: SegmentationParams, prefer: np.ndarray | None = None
                  ) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The paper's steps on one grayscale crop: a uint8 0/255 mask of the crop's size (None when empty) and a bool
    map of every filled region (the figure's candidates), both at the crop's size."""
    height, width = gray.shape
    work, work_prefer = gray, prefer
    if params.resize_width_px is not None and params.resize_width_px != width:
        new_height = max(3, round(height * params.resize_width_px / width))
        interpolation = _INTERPOLATIONS[params.resize_interpolation]
        work = cv2.resize(gray, (params.resize_width_px, new_height), interpolation=interpolation)
        if prefer is not None:
            work_prefer = cv2.resize(prefer.view(np.uint8), (work.shape[1], work.shape[0]),
                                     interpolation=cv2.INTER_NEAREST).astype(bool)

    figure = _figure_pixels(work, params)
    mask, regions = _largest_filled_region(figure, params.figure_connectivity, work_prefer, with_regions=True)
    if mask is None:
        return None, None
    if work.shape != gray.shape:
        shrink = work.shape[1] > width
        scaled = cv2.resize(mask, (width, height), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
        # Re-select after scaling: interpolation can pinch a thin limb or open a one-pixel hole.
        mask = _largest_filled_region(scaled >= 128, params.figure_connectivity, prefer)
        regions = cv2.resize(regions.view(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST).astype(bool)
    return mask, regions


def _figure_pixels(gray: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """Threshold, morphology and border flood: True where the flood from the border cannot reach."""
    threshold = cv2.adaptiveThreshold(
        gray, 255, cv2.ADAPTIVE_THRESH_GAUSSIAN_C, cv2.THRESH_BINARY,
        params.threshold_block_size_px, params.threshold_offset_c,
    )
    ink = cv2.bitwise_not(threshold)
    kernel = np.ones((params.kernel_size_px, params.kernel_size_px), np.uint8)
    if params.close_iterations:
        ink = cv2.morphologyEx(ink, cv2.MORPH_CLOSE, kernel, iterations=params.close_iterations)
    if params.dilate_iterations:
        ink = cv2.dilate(ink, kernel, iterations=params.dilate_iterations)

    # One labelling replaces one floodFill per seed: a non-ink region is background when any seed lands in it.
    # Label 0 is ink, and a seed on ink fills nothing, as in cv2.floodFill with the ink as its barrier mask.
    height, width = ink.shape
    count, labels = cv2.connectedComponents((ink == 0).view(np.uint8), connectivity=params.flood_connectivity)
    step = params.border_seed_step_px
    xs = np.arange(0, width - 1, step)
    ys = np.arange(0, height - 1, step)
    seeded = np.zeros(count, bool)
    seeded[labels[0, xs]] = seeded[labels[height - 1, xs]] = True
    seeded[labels[ys, 0]] = seeded[labels[ys, width - 1]] = True
    seeded[0] = False
    figure = ~seeded[labels]
    # The reference forces the 1-px border to background, so no region touches the edge.
    figure[0, :] = figure[-1, :] = figure[:, 0] = figure[:, -1] = False
    return figure


def _largest_filled_region(figure: np.ndarray, connectivity: int, prefer: np.ndarray | None = None,
                           with_regions: bool = False):
    """Fill every hole, then keep the region with the most pixels; uint8 0/255, or None when there is none. With
    ``prefer`` (bool, same shape) the region holding most of its pixels is kept when any does (ties: the larger).
    ``with_regions`` also returns the bool map of every filled region.

    Filling first makes a region's pixel count its filled area, so a hollow outline outranks a solid blob with more
    ink but less extent, and nothing nested inside a region can beat it.
    """
    # Holes: background (of the complementary connectivity) that a flood from outside the image cannot reach.
    filled = (flood_from_outside(figure, 4 if connectivity == 8 else 8) != REACHED).view(np.uint8)

    count, labels, stats, _ = cv2.connectedComponentsWithStats(filled, connectivity=connectivity)
    if count <= 1:
        return (None, None) if with_regions else None
    areas = stats[1:, cv2.CC_STAT_AREA]
    chosen = 1 + int(np.argmax(areas))
    if prefer is not None and prefer.any():
        overlap = np.bincount(labels[prefer], minlength=count)[1:]
        if overlap.max() > 0:
            # lexsort: the last key is the primary one; argmax of equal keys would take the first, so sort instead.
            chosen = 1 + int(np.lexsort((areas, overlap))[-1])
    mask = (labels == chosen).view(np.uint8) * np.uint8(255)
    return (mask, filled.astype(bool)) if with_regions else mask


def _outer_polygon(mask: np.ndarray) -> np.ndarray:
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    # The mask is one hole-free region, so there is exactly one outer contour.
    contour = max(contours, key=len)
    return contour.reshape(-1, 2).astype(np.float64)
