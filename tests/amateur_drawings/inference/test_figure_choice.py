"""Which detection is the figure, and its box from its mask (issue 20, item 3): amateur_drawings.inference.figure."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from amateur_drawings.inference import Detections
from amateur_drawings.inference.figure import MIN_FIGURE_SIDE_PX, choose_figure, figure_choices, refine_box
from amateur_drawings.segment.image_processing import SegmentationParams, segment

HW = (400, 600)


def _detections(boxes_xyxy, scores, masks=None) -> Detections:
    boxes = np.asarray(boxes_xyxy, np.float64).reshape(-1, 4)
    if masks is None:  # each detection's mask fills its box
        masks = np.zeros((len(boxes), *HW), np.float32)
        for index, (x0, y0, x1, y1) in enumerate(boxes.astype(int)):
            masks[index, y0:y1, x0:x1] = 1.0
    return Detections(boxes_xyxy=boxes, scores=np.asarray(scores, np.float64),
                      mask_probabilities=np.asarray(masks, np.float32), mask_threshold=0.5, photo_hw=HW)


def test_one_figure_is_chosen_by_score_size_centrality_and_fill_and_the_rest_are_candidates():
    # The figure in the middle; a house as large at the edge with a lower score; a small confident blob.
    figure, house, blob = [230, 100, 370, 300], [0, 150, 150, 350], [500, 20, 540, 60]
    choice = choose_figure(_detections([house, figure, blob], [0.7, 0.9, 0.95]))
    assert choice.index == 1 and choice.ranking[0] == 1
    np.testing.assert_allclose(choice.box_xywh, [230, 100, 140, 200])
    candidates = choice.candidates(_detections([house, figure, blob], [0.7, 0.9, 0.95]))
    assert [c["chosen"] for c in candidates] == [True, False, False] and len(candidates) == 3
    # Switching: rank 1 is the next best candidate; past the last is refused.
    assert choose_figure(_detections([house, figure, blob], [0.7, 0.9, 0.95]), pick=1).index == choice.ranking[1]
    with pytest.raises(IndexError, match="3 candidate"):
        choose_figure(_detections([house, figure, blob], [0.7, 0.9, 0.95]), pick=3)


def test_a_page_box_whose_mask_is_a_small_figure_loses_to_the_figure_box():
    page, figure = [5, 5, 595, 395], [250, 120, 330, 280]
    masks = np.zeros((2, *HW), np.float32)
    masks[:, 120:280, 250:330] = 1.0  # the page detection's mask is the figure: 5% of its box
    choice = choose_figure(_detections([page, figure], [0.9, 0.85], masks))
    assert choice.index == 1
    # The page box is never searched with the figure (it is larger than the figure's box).
    assert choice.members == (1,)


def test_a_figure_found_as_two_halves_is_searched_as_one():
    top, bottom, apart = [200, 50, 400, 210], [210, 200, 390, 380], [480, 50, 590, 150]
    choice = choose_figure(_detections([top, bottom, apart], [0.9, 0.8, 0.7]))
    assert choice.index == 0 and set(choice.members) == {0, 1}
    np.testing.assert_allclose(choice.members_box_xywh, [200, 50, 200, 330])


def test_nothing_detected_is_the_whole_photo():
    choice = choose_figure(_detections(np.zeros((0, 4)), np.zeros(0), np.zeros((0, *HW))))
    assert choice.index == -1 and choice.ranking == ()
    np.testing.assert_allclose(choice.box_xywh, [0, 0, 600, 400])


def test_degenerate_boxes_are_never_the_figure_nor_a_candidate():
    """What an untrained detector gives (the paper-size test's random one chose a 1 x 1 px box): zero-width,
    sub-pixel and few-pixel boxes, a box outside the photo, a NaN box; each scores higher than the figure."""
    figure = [230, 100, 370, 300]
    degenerate = [[300, 200, 300, 260],  # zero width
                  [100, 100, 101, 101],  # 1 x 1 px
                  [400, 50, 400.3, 250],  # a 0.3-px sliver
                  [10, 10, 10 + MIN_FIGURE_SIDE_PX - 0.5, 200],  # just under the limit
                  [620, 100, 700, 200],  # right of the 600-px photo: its crop is empty
                  [float("nan")] * 4]
    boxes, scores = degenerate + [figure], [0.99] * len(degenerate) + [0.6]
    masks = np.zeros((len(boxes), *HW), np.float32)
    masks[:, 100:300, 230:370] = 1.0  # every detection's mask on the figure: only the boxes differ
    detections = _detections(boxes, scores, masks)
    choice = choose_figure(detections)
    assert choice.index == 6 and choice.ranking == (6,) and choice.members == (6,)
    assert choice.degenerate == (0, 1, 2, 3, 4, 5)
    np.testing.assert_allclose(choice.box_xywh, [230, 100, 140, 200])
    assert [c["box_xywh"] for c in choice.candidates(detections)] == [[230, 100, 140, 200]]
    with pytest.raises(IndexError, match="1 candidate"):
        choose_figure(detections, pick=1)
    # Exactly at the limit a box is usable; a box reaching past the photo is clipped to it.
    edges = _detections([[10, 10, 10 + MIN_FIGURE_SIDE_PX, 200], [590, 0, 640, 50]], [0.9, 0.8])
    edge = choose_figure(edges)
    assert set(edge.ranking) == {0, 1} and edge.degenerate == ()
    outside = choose_figure(edges, pick=edge.ranking.index(1))
    assert outside.index == 1
    np.testing.assert_allclose(outside.box_xywh, [590, 0, 10, 50])
    # Nothing usable left: no figure (the photo path's "the detector found no figure"), never the whole photo's box
    # taken for a figure.
    none = choose_figure(_detections(degenerate, [0.99] * len(degenerate), masks[:len(degenerate)]))
    assert none.index == -1 and none.ranking == () and none.members == () and len(none.degenerate) == 6
    assert list(figure_choices(_detections(degenerate, [0.99] * len(degenerate), masks[:len(degenerate)]))) == []


def test_figure_choices_are_choose_figure_at_each_rank():
    figure, house, blob, speck = [230, 100, 370, 300], [0, 150, 150, 350], [500, 20, 540, 60], [50, 50, 51, 52]
    detections = _detections([house, figure, blob, speck], [0.7, 0.9, 0.95, 1.0])
    choices = list(figure_choices(detections))
    assert [c.index for c in choices] == list(choose_figure(detections).ranking) and len(choices) == 3
    for rank, choice in enumerate(choices):
        picked = choose_figure(detections, pick=rank)
        assert (choice.index, choice.members) == (picked.index, picked.members)
        np.testing.assert_allclose(choice.members_box_xywh, picked.members_box_xywh)


def test_a_speck_of_a_mask_keeps_the_detected_box():
    speck = np.zeros(HW, bool)
    speck[200, 300] = True
    detected = np.array([230.0, 100.0, 140.0, 200.0])
    refined = refine_box(speck, detected, speck, speck)
    assert refined.source == "detector" and "1 x 1 px" in refined.reason
    np.testing.assert_allclose(refined.box_xywh, detected)


def _disc(center, radius) -> np.ndarray:
    out = np.zeros(HW, np.uint8)
    cv2.circle(out, center, radius, 1, -1)
    return out.astype(bool)


def test_the_box_is_the_mask_s_box_and_a_detached_head_near_it_joins():
    body = np.zeros(HW, bool)
    body[150:300, 260:340] = True
    head = _disc((300, 125), 18)  # 7 px above the body: a separate region
    ball = _disc((520, 300), 25)  # far away
    candidates = body | head | ball
    detector_mask = np.zeros(HW, bool)
    detector_mask[100:305, 250:350] = True  # covers body and head, not the ball
    loose = np.array([100.0, 50.0, 500.0, 330.0])
    refined = refine_box(body, loose, candidates, detector_mask)
    assert refined.source == "mask" and refined.parts == 1
    np.testing.assert_allclose(refined.box_xywh, [260, 107, 80, 193])
    # Without the detector's mask over it, a region near the figure is another drawn object: not joined.
    refined = refine_box(body, loose, candidates, body.copy())
    assert refined.parts == 0
    np.testing.assert_allclose(refined.box_xywh, [260, 150, 80, 150])


def test_the_detected_box_is_kept_when_the_mask_is_not_the_detector_s_figure():
    detector_mask = np.zeros(HW, bool)
    detector_mask[100:300, 200:400] = True
    stray = np.zeros(HW, bool)
    stray[300:320, 420:440] = True  # something else, beside the detector's figure
    box = np.array([200.0, 100.0, 200.0, 200.0])
    refined = refine_box(stray, box, None, detector_mask)
    assert refined.source == "detector" and "holds 0%" in refined.reason and "0% of it" in refined.reason
    # A small right mask inside a loose detector mask is trusted: all of it lies in the detector's mask.
    inside = np.zeros(HW, bool)
    inside[150:200, 250:300] = True
    assert refine_box(inside, box, None, detector_mask).source == "mask"
    np.testing.assert_allclose(refined.box_xywh, box)
    assert refine_box(np.zeros(HW, bool), box).source == "detector"


def test_segment_keeps_the_region_the_detector_s_mask_meets_not_the_largest():
    image = np.full((*HW, 3), 250, np.uint8)
    cv2.rectangle(image, (40, 60), (260, 340), (30, 30, 30), 3)  # a large house outline
    cv2.circle(image, (430, 200), 60, (30, 30, 30), 3)  # a smaller round figure
    params = SegmentationParams.reference()
    largest = segment(image, params).mask > 0
    assert largest[200, 150] and not largest[200, 430]
    prefer = _disc((430, 200), 40)
    chosen = segment(image, params, prefer=prefer)
    assert chosen.mask[200, 430] and not chosen.mask[200, 150]
    assert chosen.regions[200, 150] and chosen.regions[200, 430]  # both regions are candidates
    # A preference that meets no region changes nothing.
    far = np.zeros(HW, bool)
    far[5:10, 5:10] = True
    np.testing.assert_array_equal(segment(image, params, prefer=far).mask, segment(image, params).mask)


def test_a_box_drawn_too_tight_grows_until_the_figure_is_whole():
    from amateur_drawings.inference.figure import segment_figure

    image = np.full((*HW, 3), 250, np.uint8)
    cv2.ellipse(image, (300, 200), (120, 150), 0, 0, 360, (40, 40, 40), 3)  # a round figure, 240 x 300
    params = SegmentationParams.reference()
    tight = np.array([200.0, 120.0, 200.0, 160.0])  # cuts the figure on every side
    cut = segment(image, params, bbox_xywh=tight).mask > 0
    assert cut.sum() < 0.5 * np.pi * 120 * 150
    whole = segment_figure(image, params, tight, None).mask > 0
    ys, xs = np.nonzero(whole)
    assert xs.min() <= 182 and xs.max() >= 418 and ys.min() <= 52 and ys.max() >= 348


def test_a_sheet_in_the_crop_is_not_taken_for_the_figure():
    from amateur_drawings.inference.figure import segment_figure, sheet_like

    image = np.full((*HW, 3), 215, np.uint8)  # a light desk
    cv2.rectangle(image, (120, 60), (480, 340), (250, 250, 250), -1)  # a card on it, a little lighter
    cv2.circle(image, (300, 200), 50, (30, 30, 30), 3)  # the figure drawn on the card
    params = SegmentationParams.reference_resized()
    loose = np.array([100.0, 40.0, 400.0, 320.0])  # the whole card and some desk
    plain = segment(image, params, bbox_xywh=loose).mask > 0
    assert sheet_like(plain, loose)  # the card's outline encloses the figure: one filled card-shaped region
    figure = segment_figure(image, params, loose, None).mask > 0
    ys, xs = np.nonzero(figure)
    assert 240 <= xs.min() and xs.max() <= 360 and 140 <= ys.min() and ys.max() <= 260
