"""One synthetic sample: a page drawn, photographed, and its figures' exact ground truth in the photo frame.

Everything random comes from ``numpy.random.default_rng([seed, index])``, drawn in a fixed order, so a
sample depends on (seed, index, config) only, never on which worker made it or in what order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from amateur_drawings.coco.masks import mask_bbox_xywh
from amateur_drawings.images.jpeg import jpeg_round_trip
from amateur_drawings.synth.config import SynthConfig
from amateur_drawings.coco.masks import mask_to_polygon, polygon_iou
from amateur_drawings.synth.masks import snap_to_mask, solidify
from amateur_drawings.synth.page import render_page
from amateur_drawings.synth.photo import choose_homography, output_size, photograph

#: Polygon/mask IoU below which the polygon is rebuilt without simplification.
MIN_POLYGON_IOU = 0.95


@dataclass(frozen=True)
class SynthFigure:
    mask: np.ndarray  # (H, W) bool, the filled silhouette, one connected region
    keypoints: np.ndarray  # (17, 3) float32 x, y, v in photo pixels (v = 2 for all)
    bbox_xywh: np.ndarray  # (4,) float64 tight box around the mask, pixel-extent convention
    polygon: np.ndarray  # (2N,) float64 COCO polygon of the mask's outline
    attributes: dict = field(default_factory=dict)

    @property
    def area(self) -> int:
        return int(self.mask.sum())


@dataclass(frozen=True)
class SynthSample:
    index: int
    seed: int
    image: np.ndarray  # (H, W, 3) uint8 RGB
    figures: tuple[SynthFigure, ...]
    attributes: dict


def _page_size(rng: np.random.Generator, out_size: tuple[int, int], framing: str,
               landscape: bool) -> tuple[int, int]:
    # Render the page at about the resolution it will have in the photo, so strokes are neither lost nor blown up.
    aspect = float(rng.choice([1.414, 1.294]))
    long_out = max(out_size)
    if framing == "card_on_desk":
        aspect = float(rng.uniform(1.5, 1.7))  # an index card (5 x 3 in, 6 x 4 in)
    long_page = long_out * {"whole_page": 0.95, "page_fills_frame": 1.15, "close_crop": 1.5,
                            "card_on_desk": 0.7}[framing]
    long_page = int(round(long_page))
    short_page = int(round(long_page / aspect))
    return (long_page, short_page) if landscape else (short_page, long_page)


def generate_sample(index: int, seed: int, config: SynthConfig = SynthConfig()) -> SynthSample:
    """The photo of a child's drawing number ``index`` of the dataset ``seed``, with exact ground truth."""
    rng = np.random.default_rng([seed, index])
    photo_cfg = config.photo
    landscape = rng.random() < config.page.landscape_prob
    portrait_photo = (not landscape) if rng.random() < photo_cfg.orientation_follows_page_prob \
        else rng.random() < photo_cfg.portrait_prob
    out_size = output_size(rng, photo_cfg, portrait_photo)
    framing = photo_cfg.framing_weights.sample(rng)
    page_size = _page_size(rng, out_size, framing, landscape)
    # Hard negatives come from a stream of their own, so turning them on leaves every other page as it was.
    negative = config.page.negative_kind(np.random.default_rng([seed, index, 2]))
    page = render_page(rng, config, *page_size, negative=negative)

    boxes = []
    for figure in page.figures:
        x, y, w, h = cv2.boundingRect(figure.footprint)
        boxes.append([x, y, x + w, y + h])
    if boxes:
        boxes = np.array(boxes, dtype=np.float64)
        union = np.concatenate([boxes[:, :2].min(0), boxes[:, 2:].max(0)])
    else:  # a page without a figure: the camera frames its middle as it would a figure there
        union = np.array([0.25, 0.25, 0.75, 0.75]) * np.tile(page_size, 2)
    homography, camera = choose_homography(rng, photo_cfg, page_size, out_size, framing, union)
    image, photo = photograph(rng, photo_cfg, page.rgb, homography, out_size,
                              table_kind="white" if framing == "card_on_desk" else None)
    nuisances = {**camera, **photo["nuisances"], "eraser_marks": page.attributes["eraser_marks"],
                 "smudges": page.attributes["smudges"], "faint_strokes": page.attributes["faint_strokes"]}
    framing_name = nuisances.pop("framing")
    rotation_deg = nuisances.pop("rotation_deg")

    jpeg = rng.random() < photo_cfg.jpeg_prob
    quality = int(rng.integers(photo_cfg.jpeg_quality_range[0], photo_cfg.jpeg_quality_range[1] + 1)) if jpeg \
        else photo_cfg.clean_jpeg_quality
    nuisances["jpeg"] = jpeg
    pixels = np.round(image * 255.0).astype(np.uint8)
    if jpeg:
        pixels = jpeg_round_trip(pixels, quality)
    pixels = np.ascontiguousarray(pixels)

    scale = float(np.sqrt(abs(np.linalg.det(homography[:2, :2] / homography[2, 2]))))
    figures = []
    for drawn in page.figures:
        figures.append(_ground_truth(drawn, homography, out_size, page.unit, scale))
    failure_modes = {name: any(f.attributes["failure_modes"][name] for f in figures)
                     for name in (figures[0].attributes["failure_modes"] if figures else ())}
    first = figures[0].attributes if figures else \
        {"schema": "none", "style": "none", "medium": page.attributes["medium"]}
    attributes = {
        "schema": first["schema"], "style": first["style"], "medium": first["medium"],
        "page_kind": page.attributes["page_kind"],
        "paper": page.attributes["paper"], "scene": page.attributes["scene"], "table": photo["table"],
        "framing": framing_name, "rotation_deg": rotation_deg, "jpeg_quality": quality,
        "nuisances": nuisances, "failure_modes": failure_modes, "num_figures": len(figures),
        "seed": int(seed), "index": int(index),
    }
    return SynthSample(index=int(index), seed=int(seed), image=pixels, figures=tuple(figures), attributes=attributes)


def _ground_truth(drawn, homography: np.ndarray, out_size: tuple[int, int], unit: float, scale: float) -> SynthFigure:
    """Warp one figure's footprint and keypoints into the photo and make them COCO-ready."""
    footprint = drawn.footprint
    _, _, box_w, box_h = cv2.boundingRect(footprint)
    # Pieces of the figure's own ink (pen lifts, detached parts) are bridged; only true specks are dropped.
    page_mask, page_bridges = solidify(footprint, max(3.0 * unit, 0.02 * max(box_w, box_h)),
                                       max(4, int(0.0005 * cv2.countNonZero(footprint))))
    warped = cv2.warpPerspective(page_mask * 255, homography, out_size, flags=cv2.INTER_LINEAR)
    # A pixel a fifth covered by the figure counts: 1-px pencil lines shrunk by the camera must stay unbroken.
    raster = (warped >= 48).astype(np.uint8)
    mask, photo_bridges = solidify(raster, max(2.0, 3.0 * unit * scale), max(6, int(0.001 * cv2.countNonZero(raster))))
    points = cv2.perspectiveTransform(drawn.keypoints[:, :2].reshape(-1, 1, 2).astype(np.float64), homography)
    keypoints = np.zeros((len(points), 3), dtype=np.float32)
    keypoints[:, :2] = snap_to_mask(points.reshape(-1, 2), mask)
    keypoints[:, 2] = 2
    polygon = mask_to_polygon(mask)
    if polygon_iou(polygon, mask) < MIN_POLYGON_IOU:
        polygon = mask_to_polygon(mask, epsilon_px=0.0)
    attributes = dict(drawn.attributes)
    attributes["mask_bridges"] = page_bridges + photo_bridges
    return SynthFigure(mask=mask.astype(bool), keypoints=keypoints, bbox_xywh=mask_bbox_xywh(mask),
                       polygon=polygon, attributes=attributes)
