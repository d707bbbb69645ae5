"""segment/mask_shape.py: holes, the flood's connectivity and pieces, on masks drawn here."""

import numpy as np

from amateur_drawings.segment.mask_shape import HOLE, ON_MASK, REACHED, count_pieces, flood_from_outside, holes


def test_a_ring_has_its_inside_as_holes_and_a_c_shape_none():
    ring = np.zeros((12, 12), bool)
    ring[2:10, 2:10] = True
    ring[4:8, 4:8] = False
    assert holes(ring).sum() == 16 and holes(ring)[4:8, 4:8].all()
    c_shape = ring.copy()
    c_shape[5:7, 8:10] = False  # opened to the right: the inside is reached from outside
    assert not holes(c_shape).any()
    flood = flood_from_outside(ring)
    assert set(np.unique(flood)) == {REACHED, ON_MASK, HOLE} and (flood == ON_MASK).sum() == ring.sum()


def test_a_diagonal_gap_lets_an_8_connected_flood_in_and_not_a_4_connected_one():
    ring = np.zeros((7, 7), np.uint8)
    ring[1:6, 1:6] = 255
    ring[2:5, 2:5] = 0
    ring[1, 1] = ring[2, 2] = 0  # inside touches outside at one corner only
    assert (flood_from_outside(ring, 4) == HOLE).sum() == 9  # the 3x3 inside
    assert (flood_from_outside(ring, 8) == HOLE).sum() == 0


def test_pieces_are_8_connected_and_small_ones_can_be_left_out():
    mask = np.zeros((10, 10), bool)
    mask[1:4, 1:4] = True
    mask[4, 4] = True  # touches the square at a corner: the same piece
    mask[7:9, 7:9] = True
    assert count_pieces(mask) == 2
    assert count_pieces(mask, min_area_px=4) == 1  # the 2x2 square is not larger than 4 px
    assert count_pieces(np.zeros((3, 3), bool)) == 0
