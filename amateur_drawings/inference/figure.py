"""Which detection is the figure, and its box from its mask.

A photo of a drawing often holds more than the figure: other drawn objects as large as it (a house, a sun, a ball),
a second figure, the edge of the card. Taking one box around every detection (what the pipeline did before) gave a
box around the figure and those objects, and its rig put the neck on one of them. Two steps replace it, used by
every path that turns a photo into a character (``animate PHOTO``, ``eval real``: both call
:func:`amateur_drawings.animate.pipeline.character_from_photo`):

1. :func:`choose_figure`: one detection is the figure, ranked by its **figure score**, the product of

   * the detector's score;
   * **size**: ``(area / largest detection's area) ** 0.25`` (the figure is usually the largest thing drawn, but
     a confident smaller figure still beats a large, doubtful box);
   * **centrality**: ``1 - 0.5 * d``, ``d`` the distance of the box's centre from the photo's centre over half the
     photo's diagonal (people centre what they photograph);
   * **mask fill**: ``min(1, fill / 0.15)`` kept in ``[0.2, 1]``, ``fill`` the share of the box the detection's
     own mask covers (a box round a whole page whose mask holds a small figure is not the figure's box; real
     figures fill about 35% of their box, char1-3's median, stick figures 10-20%).

   Detections whose box meets the chosen one's, at most :data:`FRAGMENT_MAX_AREA` times its area and with at least
   :data:`FRAGMENT_MIN_SCORE` of its figure score, may be parts of the same figure (a figure found as two halves, a
   head found alone): the segmentation searches their boxes too (never a much larger box's, such as a page's: the
   crop would shrink a small figure's strokes away), but only the chosen detection's mask says which region is the
   figure. Every detection stays a **candidate**, in figure-score order, that a person can switch to
   (``animate PHOTO --figure RANK``; beside a saved character, ``candidates.json`` is a COCO file of them that the
   editor opens).

   **Degenerate boxes are no figure**: a detection whose box, clipped to the photo, is under
   :data:`MIN_FIGURE_SIDE_PX` wide or high (a zero-width or sub-pixel box, or one lying outside the photo, whose crop
   holds no image: an untrained or random detector gives them) is never chosen, searched or listed as a candidate.
   When the rule's choice segments no figure (step 2 finds no closed region in its crop, or only a speck under
   :data:`MIN_FIGURE_SIDE_PX` a side), the photo path takes the next candidate in figure-score order
   (:func:`figure_choices`); a candidate picked by rank (``--figure``) is never replaced.

   **No detection, no figure**: the page is never taken for the figure. With nothing detected (a blank page, a
   page of scenery only: the generator's hard negatives, ``synth.page.blank_page_prob`` / ``scenery_page_prob``,
   which the default models are trained on) the photo path stops with "the detector found no figure"; it used to
   segment the whole photo, which on 16 of 16 such generator pages (seed 1) made a "figure" of the sheet, the table
   or a drawn house. A drawn object is kept from the figure by the detector, trained on those pages, and by the
   ranking above (the figure score), never by a rule about what objects look like.

2. :func:`segment_figure` and :func:`refine_box`: the box the pose model and the character's crop use is the
   **figure mask's** box, not the detector's. The mask is segmented inside the search box, keeping the region the
   chosen detection's mask meets most (one connected region). The search box is not grown in advance (a grown crop
   takes in a card's or a sheet's edge, whose filled region then outgrows the figure); it grows by
   :data:`GROW_STEP` on a side where the region reaches its edge (a box drawn too tight cut the figure), at most
   :data:`GROW_ROUNDS` times. A region that is a sheet (it fills :data:`SHEET_CROP_SHARE` of the crop and
   :data:`SHEET_RECTANGULARITY` of its smallest rectangle: a loose box round a card on a desk) is segmented again
   inside the detector's mask grown by :data:`SHEET_GROW` (or the sheet's box inset by :data:`SHEET_INSET`).
   A **separate part** (a detached head, an arm drawn apart) joins the box when it is a region of the
   segmentation's candidates (or of the detector's mask) of at least :data:`PART_MIN_AREA` of the figure's area, at
   most :data:`PART_MAX_GAP` of the figure's longer side away from it, lying whole within three times that of the
   figure's box and, when the detector gave a mask, at least half covered by it. The detected box is kept instead
   when the mask cannot be trusted: no mask, or one that holds under :data:`MIN_DETECTOR_SHARE` of the chosen
   detection's own mask while under :data:`MIN_INSIDE_DETECTOR` of it lies in that mask (the segmentation found
   something else), or when the mask's box is under :data:`MIN_FIGURE_SIDE_PX` a side (a speck, whose crop holds no
   figure).

Both boxes are reported (``PhotoResult.detected_box_xywh`` and ``.bbox_xywh``), and ``eval real`` scores both.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from amateur_drawings.inference.detector import Detections

#: A detection whose box meets the chosen one's, at most this many times as large and with at least
#: FRAGMENT_MIN_SCORE of its figure score, may be part of the figure.
FRAGMENT_MAX_AREA = 2.0
FRAGMENT_MIN_SCORE = 0.25
#: A segmented region that fills this share of the crop and of its own smallest enclosing rectangle is a sheet or a
#: card whose edge lies in the crop (its outline encloses the figure), not the figure: the crop is taken inside it.
#: (An ellipse fills 79% of its rectangle; a figure with limbs far less.)
SHEET_CROP_SHARE, SHEET_RECTANGULARITY = 0.45, 0.9
#: The second crop inside a sheet: the detector's mask of the figure grown by SHEET_GROW of its size, else the
#: sheet's box inset by SHEET_INSET of its size (the threshold turns a band along a sheet's edge into ink).
SHEET_GROW, SHEET_INSET = 0.1, 0.1
#: A crop whose figure region reaches its edge grows by this share of its size on those sides, at most so often.
GROW_STEP, GROW_ROUNDS = 0.25, 3
#: A separate region joins the figure's box when it is at least this fraction of the figure's area...
PART_MIN_AREA = 0.02
#: ... and at most this fraction of the figure's longer side away from it.
PART_MAX_GAP = 0.12
#: The mask's box replaces the detector's when the mask holds at least MIN_DETECTOR_SHARE of the chosen detection's
#: own mask pixels or at least MIN_INSIDE_DETECTOR of the mask lies in that mask (a loose detector mask round a
#: right figure mask).
MIN_DETECTOR_SHARE, MIN_INSIDE_DETECTOR = 0.25, 0.5
#: Mask fill (mask pixels / box area) at and above which a detection counts as figure-like.
FIGURE_FILL = 0.15
#: A box (a detection's clipped to the photo, or a figure mask's) under this many pixels wide or high holds no figure
#: to animate: such a detection is skipped, such a mask's box not used.
MIN_FIGURE_SIDE_PX = 4


@dataclass(frozen=True, eq=False)
class FigureChoice:
    """``index``: the chosen detection (-1 when there is none); ``box_xywh``: its box, clipped to the photo (the
    whole photo when nothing was detected); ``members``: the detections whose boxes the segmentation searches (the
    chosen and those overlapping it), ``members_box_xywh`` their box; ``ranking``: every usable detection, best
    figure score first; ``figure_scores`` per detection; ``degenerate``: the detections skipped for a box under
    :data:`MIN_FIGURE_SIDE_PX` a side."""

    index: int
    members: tuple[int, ...]
    box_xywh: np.ndarray
    members_box_xywh: np.ndarray
    ranking: tuple[int, ...]
    figure_scores: np.ndarray
    degenerate: tuple[int, ...] = ()

    def candidates(self, detections: Detections) -> list[dict]:
        """One dict per usable detection in ranking order: ``box_xywh``, ``score``, ``figure_score``, ``chosen``."""
        out = []
        for rank, index in enumerate(self.ranking):
            x0, y0, x1, y1 = (float(v) for v in detections.boxes_xyxy[index])
            out.append({"rank": rank, "box_xywh": [round(v, 1) for v in (x0, y0, x1 - x0, y1 - y0)],
                        "score": round(float(detections.scores[index]), 4),
                        "figure_score": round(float(self.figure_scores[index]), 4),
                        "chosen": index == self.index})
        return out


def _clip_box_xywh(box_xyxy: np.ndarray, width: int, height: int) -> np.ndarray | None:
    """``box_xyxy`` clipped to the photo as ``[x, y, w, h]``; None when not finite or under
    :data:`MIN_FIGURE_SIDE_PX` a side."""
    if not np.isfinite(box_xyxy).all():
        return None
    x0, y0 = max(0.0, float(box_xyxy[0])), max(0.0, float(box_xyxy[1]))
    x1, y1 = min(float(width), float(box_xyxy[2])), min(float(height), float(box_xyxy[3]))
    if x1 - x0 < MIN_FIGURE_SIDE_PX or y1 - y0 < MIN_FIGURE_SIDE_PX:
        return None
    return np.array([x0, y0, x1 - x0, y1 - y0])


def mask_fill(detections: Detections) -> np.ndarray:
    """Per detection, the share of its box (in the detection copy's frame) its own mask covers."""
    sx, sy = detections.scale_xy
    out = np.zeros(len(detections))
    for index in range(len(detections)):
        x0, y0, x1, y1 = detections.boxes_xyxy[index] / np.array([sx, sy, sx, sy])
        area = max(1.0, (x1 - x0) * (y1 - y0))
        out[index] = float(np.count_nonzero(detections.mask_probabilities[index] > detections.mask_threshold)) / area
    return np.clip(out, 0.0, 1.0)


def figure_scores(detections: Detections) -> np.ndarray:
    """The module docstring's figure score of each detection."""
    if len(detections) == 0:
        return np.zeros(0)
    height, width = detections.photo_hw
    finite = np.isfinite(detections.boxes_xyxy).all(axis=1)
    boxes = np.where(finite[:, None], detections.boxes_xyxy, 0.0)  # a non-finite box: no area, so no score
    areas = np.maximum(boxes[:, 2] - boxes[:, 0], 0) * np.maximum(boxes[:, 3] - boxes[:, 1], 0)
    size = (areas / max(float(areas.max()), 1e-9)) ** 0.25
    centres = (boxes[:, :2] + boxes[:, 2:]) / 2
    distance = np.linalg.norm(centres - np.array([width / 2, height / 2]), axis=1) / (0.5 * np.hypot(width, height))
    centrality = 1.0 - 0.5 * np.clip(distance, 0.0, 1.0)
    fill = np.clip(mask_fill(detections) / FIGURE_FILL, 0.2, 1.0)
    return detections.scores * size * centrality * fill


def choose_figure(detections: Detections, pick: int | None = None) -> FigureChoice:
    """The figure among ``detections`` (the module docstring's rule; detections with a degenerate box skipped);
    ``pick`` takes the candidate of that rank instead (0 = the rule's choice), as ``animate --figure N``. Raises
    ``IndexError`` for a rank past the last."""
    ranked = _Ranked(detections)
    if not ranked.ranking:
        if pick:
            raise IndexError(f"figure {pick}: the detector found no figure")
        return ranked.none()
    rank = 0 if pick is None else int(pick)
    if not 0 <= rank < len(ranked.ranking):
        raise IndexError(f"figure {rank}: the detector found {len(ranked.ranking)} candidate(s), "
                         f"0-{len(ranked.ranking) - 1}")
    return ranked.at(rank)


def figure_choices(detections: Detections) -> Iterator[FigureChoice]:
    """What :func:`choose_figure` gives at ranks 0, 1, ... in turn, every usable candidate once (nothing when none
    is usable): the photo path goes on to the next when a candidate's crop segments no figure."""
    ranked = _Ranked(detections)
    for rank in range(len(ranked.ranking)):
        yield ranked.at(rank)


class _Ranked:
    """The figure scores, the usable detections' ranking and their clipped boxes, computed once for every rank."""

    def __init__(self, detections: Detections):
        self.detections = detections
        height, width = self.photo_hw = detections.photo_hw
        self.scores = figure_scores(detections)
        self.clipped = [_clip_box_xywh(box, width, height) for box in detections.boxes_xyxy]
        self.degenerate = tuple(index for index, box in enumerate(self.clipped) if box is None)
        self.ranking = tuple(int(i) for i in np.argsort(-self.scores, kind="stable")
                             if self.clipped[int(i)] is not None)

    def none(self) -> FigureChoice:
        height, width = self.photo_hw
        whole = np.array([0.0, 0.0, float(width), float(height)])
        return FigureChoice(-1, (), whole, whole, (), self.scores, self.degenerate)

    def at(self, rank: int) -> FigureChoice:
        scores, boxes = self.scores, self.detections.boxes_xyxy
        chosen = self.ranking[rank]
        box = boxes[chosen]
        members, union = [chosen], box.copy()
        box_area = max(1e-9, (box[2] - box[0]) * (box[3] - box[1]))
        for index in self.ranking:
            if index == chosen:
                continue
            other = boxes[index]
            area = max(1e-9, (other[2] - other[0]) * (other[3] - other[1]))
            overlap = max(0.0, min(other[2], box[2]) - max(other[0], box[0])) * \
                max(0.0, min(other[3], box[3]) - max(other[1], box[1]))
            if overlap > 0 and area <= FRAGMENT_MAX_AREA * box_area and \
                    scores[index] >= FRAGMENT_MIN_SCORE * scores[chosen]:
                members.append(index)
                union = np.concatenate([np.minimum(union[:2], other[:2]), np.maximum(union[2:], other[2:])])
        height, width = self.photo_hw
        # The union holds the chosen box, so it clips to at least as large a box.
        return FigureChoice(chosen, tuple(members), self.clipped[chosen], _clip_box_xywh(union, width, height),
                            self.ranking, scores, self.degenerate)


def figure_detector_mask(detections: Detections, choice: FigureChoice, box_xywh: np.ndarray | None = None
                         ) -> np.ndarray | None:
    """Bool ``(H, W)``: the chosen detection's mask (inside ``box_xywh`` when given); None without a detection."""
    return None if choice.index < 0 else detections.mask(choice.index, box_xywh)


def sheet_like(mask: np.ndarray, crop_xywh) -> bool:
    """Whether ``mask`` (bool, the photo's frame) is a sheet or card filling the crop rather than a figure."""
    area = int(np.count_nonzero(mask))
    _, _, w, h = (float(v) for v in crop_xywh)
    if area < SHEET_CROP_SHARE * w * h:
        return False
    contours, _ = cv2.findContours(np.ascontiguousarray(mask, np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return False
    (_, _), (rect_w, rect_h), _ = cv2.minAreaRect(np.concatenate(contours))
    return rect_w * rect_h > 0 and area / (rect_w * rect_h) >= SHEET_RECTANGULARITY


def _cut_sides(mask: np.ndarray, crop_xywh: np.ndarray, photo_hw: tuple[int, int]) -> list[int]:
    """Sides (0 left, 1 top, 2 right, 3 bottom) where the region reaches the crop's edge inside the photo: the crop
    cut the figure there."""
    x, y, w, h = _mask_box_xywh(mask)
    cx, cy, cw, ch = (float(v) for v in crop_xywh)
    height, width = photo_hw
    reach = 3.0
    sides = []
    if x <= cx + reach and cx > 0.5:
        sides.append(0)
    if y <= cy + reach and cy > 0.5:
        sides.append(1)
    if x + w >= cx + cw - reach and cx + cw < width - 0.5:
        sides.append(2)
    if y + h >= cy + ch - reach and cy + ch < height - 0.5:
        sides.append(3)
    return sides


def segment_figure(image: np.ndarray, params, crop_xywh: np.ndarray, prefer: np.ndarray | None):
    """:func:`amateur_drawings.segment.image_processing.segment` of the figure in ``crop_xywh`` (the region
    ``prefer`` meets most), with two corrections of the crop:

    * a region that reaches the crop's edge was cut by a box drawn too tight: the crop grows by
      :data:`GROW_STEP` of its size on those sides and the figure is segmented again, up to :data:`GROW_ROUNDS`
      times (the growth stops at the photo's edge and at a sheet);
    * a region that is a sheet (:func:`sheet_like`) is segmented once more inside ``prefer``'s box grown by
      :data:`SHEET_GROW` (without ``prefer``: the sheet's box inset by :data:`SHEET_INSET`), the second result kept
      when it is no sheet.

    Raises ``SegmentationError`` as ``segment`` does."""
    from amateur_drawings.errors import SegmentationError
    from amateur_drawings.segment.image_processing import segment

    height, width = image.shape[:2]
    crop = np.asarray(crop_xywh, np.float64)
    result = segment(image, params, bbox_xywh=crop, prefer=prefer)
    for _ in range(GROW_ROUNDS):
        mask = result.mask > 0
        sides = _cut_sides(mask, crop, (height, width))
        if not sides or sheet_like(mask, crop):
            break
        x0, y0, x1, y1 = crop[0], crop[1], crop[0] + crop[2], crop[1] + crop[3]
        grow_x, grow_y = GROW_STEP * crop[2], GROW_STEP * crop[3]
        x0, y0 = (max(0.0, x0 - grow_x) if 0 in sides else x0), (max(0.0, y0 - grow_y) if 1 in sides else y0)
        x1 = min(float(width), x1 + grow_x) if 2 in sides else x1
        y1 = min(float(height), y1 + grow_y) if 3 in sides else y1
        grown = np.array([x0, y0, x1 - x0, y1 - y0])
        try:
            again = segment(image, params, bbox_xywh=grown, prefer=prefer)
        except SegmentationError:
            break
        if sheet_like(again.mask > 0, grown):
            break
        crop, result = grown, again
    mask = result.mask > 0
    if not sheet_like(mask, crop):
        return result
    if prefer is not None and prefer.any():
        x, y, w, h = _mask_box_xywh(prefer)
        inner = np.array([x - SHEET_GROW * w, y - SHEET_GROW * h, (1 + 2 * SHEET_GROW) * w, (1 + 2 * SHEET_GROW) * h])
    else:
        x, y, w, h = _mask_box_xywh(mask)
        inner = np.array([x + SHEET_INSET * w, y + SHEET_INSET * h, (1 - 2 * SHEET_INSET) * w,
                          (1 - 2 * SHEET_INSET) * h])
    x0, y0 = max(inner[0], crop[0]), max(inner[1], crop[1])
    x1, y1 = min(inner[0] + inner[2], crop[0] + crop[2]), min(inner[1] + inner[3], crop[1] + crop[3])
    inner = np.array([x0, y0, x1 - x0, y1 - y0])
    if inner[2] < 8 or inner[3] < 8:
        return result
    try:
        again = segment(image, params, bbox_xywh=inner, prefer=prefer)
    except SegmentationError:
        return result
    return result if sheet_like(again.mask > 0, inner) else again


@dataclass(frozen=True, eq=False)
class RefinedBox:
    """``box_xywh``: the box the pipeline uses; ``source``: ``"mask"`` (the figure mask's, with ``parts`` separate
    parts joined) or ``"detector"`` (the mask was not trusted: ``reason``)."""

    box_xywh: np.ndarray
    source: str
    parts: int = 0
    reason: str = ""


def _mask_box_xywh(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1 - xs.min(), ys.max() + 1 - ys.min()], np.float64)


def refine_box(figure_mask: np.ndarray, detected_box_xywh: np.ndarray, candidates: np.ndarray | None = None,
               detector_mask: np.ndarray | None = None) -> RefinedBox:
    """The figure's box from its mask (the module docstring's rule). ``figure_mask``: bool ``(H, W)``, the one
    region that gets animated; ``candidates``: bool ``(H, W)`` regions the separate parts may come from (the
    segmentation's every filled region, or the detector's mask); ``detector_mask``: the chosen detection's own mask
    (None when the detector gave none)."""
    detected = np.asarray(detected_box_xywh, np.float64)
    figure_mask = np.asarray(figure_mask, bool)
    if not figure_mask.any():
        return RefinedBox(detected, "detector", reason="no figure mask")
    if detector_mask is not None and detector_mask.any():
        both = np.count_nonzero(figure_mask & detector_mask)
        share, inside = both / np.count_nonzero(detector_mask), both / np.count_nonzero(figure_mask)
        if share < MIN_DETECTOR_SHARE and inside < MIN_INSIDE_DETECTOR:
            return RefinedBox(detected, "detector",
                              reason=f"the mask holds {share:.0%} of the detector's mask (< {MIN_DETECTOR_SHARE:.0%}) "
                                     f"and {inside:.0%} of it lies in it (< {MIN_INSIDE_DETECTOR:.0%})")
    box = _mask_box_xywh(figure_mask)
    if box[2] < MIN_FIGURE_SIDE_PX or box[3] < MIN_FIGURE_SIDE_PX:
        return RefinedBox(detected, "detector", reason=f"the mask's box is {box[2]:.0f} x {box[3]:.0f} px "
                                                       f"(< {MIN_FIGURE_SIDE_PX} a side)")
    parts = 0
    if candidates is not None:
        gap = max(2, int(round(PART_MAX_GAP * max(box[2], box[3]))))
        x, y, w, h = (int(v) for v in box)
        height, width = figure_mask.shape
        others = np.asarray(candidates, bool) & ~figure_mask
        count, labels, stats, _ = cv2.connectedComponentsWithStats(others.view(np.uint8), connectivity=8)
        if count > 1:
            # Only the figure's box grown by the gap can meet a part: dilate in that window.
            x0, y0, x1, y1 = max(0, x - gap), max(0, y - gap), min(width, x + w + gap), min(height, y + h + gap)
            near = cv2.dilate(figure_mask[y0:y1, x0:x1].view(np.uint8), np.ones((2 * gap + 1, 2 * gap + 1), np.uint8))
            touching = np.bincount(labels[y0:y1, x0:x1][near > 0], minlength=count)
            covered = np.bincount(labels[detector_mask], minlength=count) \
                if detector_mask is not None and detector_mask.any() else None
            figure_area = np.count_nonzero(figure_mask)
            # A part lies whole within three times the gap of the figure's box (a long band, a sheet's edge, does not).
            fx0, fy0, fx1, fy1 = x - 3 * gap, y - 3 * gap, x + w + 3 * gap, y + h + 3 * gap
            chosen = [label for label in range(1, count)
                      if stats[label, cv2.CC_STAT_AREA] >= PART_MIN_AREA * figure_area and touching[label] > 0
                      and (covered is None or covered[label] >= 0.5 * stats[label, cv2.CC_STAT_AREA])
                      and stats[label, 0] >= fx0 and stats[label, 1] >= fy0
                      and stats[label, 0] + stats[label, 2] <= fx1 and stats[label, 1] + stats[label, 3] <= fy1]
            parts = len(chosen)
            for label in chosen:
                px, py, pw, ph = (int(v) for v in stats[label, :4])
                x0, y0 = min(box[0], px), min(box[1], py)
                box = np.array([x0, y0, max(box[0] + box[2], px + pw) - x0, max(box[1] + box[3], py + ph) - y0],
                               np.float64)
    return RefinedBox(box, "mask", parts)
