"""A child's block capitals as polylines, for names and words written on the page.

Glyphs live in a unit box (x right, y down); a few get mirrored, as young children often write them.
"""

from __future__ import annotations

import numpy as np

from amateur_drawings.synth.strokes import Ink, InkCanvas, hand_path


def _arc(start_deg: float, end_deg: float, cx: float = 0.5, cy: float = 0.5, rx: float = 0.5, ry: float = 0.5):
    t = np.deg2rad(np.linspace(start_deg, end_deg, 14))
    return list(zip(cx + rx * np.cos(t), cy + ry * np.sin(t)))


GLYPHS: dict[str, list[list[tuple[float, float]]]] = {
    "A": [[(0, 1), (0.5, 0), (1, 1)], [(0.22, 0.6), (0.78, 0.6)]],
    "B": [[(0, 0), (0, 1)], [(0, 0), (0.6, 0), (0.8, 0.22), (0.6, 0.48), (0, 0.48)],
          [(0, 0.48), (0.7, 0.5), (0.9, 0.75), (0.7, 1), (0, 1)]],
    "C": [_arc(-45, -315)],
    "D": [[(0, 0), (0, 1)], [(0, 0), (0.5, 0), (0.9, 0.3), (0.9, 0.7), (0.5, 1), (0, 1)]],
    "E": [[(0.9, 0), (0, 0), (0, 1), (0.9, 1)], [(0, 0.5), (0.7, 0.5)]],
    "F": [[(0.9, 0), (0, 0), (0, 1)], [(0, 0.5), (0.7, 0.5)]],
    "G": [_arc(-45, -315), [(0.55, 0.6), (0.95, 0.6), (0.95, 0.85)]],
    "H": [[(0, 0), (0, 1)], [(1, 0), (1, 1)], [(0, 0.5), (1, 0.5)]],
    "I": [[(0.5, 0), (0.5, 1)]],
    "J": [[(0.8, 0), (0.8, 0.75), (0.55, 1), (0.2, 0.9)]],
    "K": [[(0, 0), (0, 1)], [(0.9, 0), (0, 0.55)], [(0.3, 0.38), (1, 1)]],
    "L": [[(0, 0), (0, 1), (0.8, 1)]],
    "M": [[(0, 1), (0, 0), (0.5, 0.6), (1, 0), (1, 1)]],
    "N": [[(0, 1), (0, 0), (1, 1), (1, 0)]],
    "O": [_arc(0, 360)],
    "P": [[(0, 1), (0, 0), (0.7, 0), (0.9, 0.25), (0.7, 0.5), (0, 0.5)]],
    "R": [[(0, 1), (0, 0), (0.7, 0), (0.9, 0.25), (0.7, 0.5), (0, 0.5)], [(0.35, 0.5), (1, 1)]],
    "S": [[(0.9, 0.15), (0.6, 0), (0.2, 0.05), (0.1, 0.3), (0.5, 0.5), (0.9, 0.7), (0.8, 0.95), (0.4, 1), (0.05, 0.85)]],
    "T": [[(0, 0), (1, 0)], [(0.5, 0), (0.5, 1)]],
    "U": [[(0, 0), (0, 0.75), (0.3, 1), (0.7, 1), (1, 0.75), (1, 0)]],
    "V": [[(0, 0), (0.5, 1), (1, 0)]],
    "W": [[(0, 0), (0.25, 1), (0.5, 0.4), (0.75, 1), (1, 0)]],
    "X": [[(0, 0), (1, 1)], [(1, 0), (0, 1)]],
    "Y": [[(0, 0), (0.5, 0.5), (1, 0)], [(0.5, 0.5), (0.5, 1)]],
    "Z": [[(0, 0), (1, 0), (0, 1), (1, 1)]],
    "*": [[(0.5, 1), (0.05, 0.45), (0.05, 0.2), (0.25, 0.02), (0.5, 0.2), (0.75, 0.02), (0.95, 0.2), (0.95, 0.45), (0.5, 1)]],
}
GLYPH_WIDTH = {"I": 0.3, "M": 0.9, "W": 1.0, "*": 0.9}

WORDS = ("MOM", "DAD", "ME", "LOVE", "ANNA", "LEO", "SAM", "MAX", "MIA", "ZOE", "TOM", "LILY", "BEN", "EMMA",
         "NOAH", "JACK", "MY FAMILY", "HAPPY", "I * MOM", "I * DAD", "KATE", "LUKE", "RUBY", "ELLA", "ME AND MOM")


def write_word(canvas: InkCanvas, word: str, origin: np.ndarray, height_px: float, ink: Ink,
               rng: np.random.Generator) -> np.ndarray:
    """Write ``word`` with its top-left at ``origin``; returns the ``[x0, y0, x1, y1]`` box it used."""
    x, y = float(origin[0]), float(origin[1])
    slope = rng.normal(0, 0.04)
    for char in word:
        if char == " ":
            x += height_px * 0.6
            continue
        size = height_px * rng.uniform(0.85, 1.15)
        width = size * GLYPH_WIDTH.get(char, 0.7)
        mirror = rng.random() < 0.08
        top = y + slope * (x - origin[0]) + rng.normal(0, 0.06 * height_px)
        for stroke in GLYPHS.get(char, []):
            points = np.array(stroke, dtype=np.float64)
            if mirror:
                points[:, 0] = 1.0 - points[:, 0]
            points = points * [width, size] + [x, top]
            canvas.draw_path(hand_path(points, rng, 0.04 * size, step_px=1.5), ink, rng, overshoot_prob=0.2)
        x += width + height_px * rng.uniform(0.2, 0.4)
    return np.array([origin[0], origin[1] - height_px * 0.2, x, y + height_px * 1.3 + abs(slope) * (x - origin[0])])


def cursive_line(canvas: InkCanvas, start: np.ndarray, length_px: float, height_px: float, ink: Ink,
                 rng: np.random.Generator) -> None:
    """A line of grown-up handwriting seen from afar: loops of varying height along a baseline."""
    count = int(length_px / 1.5)
    t = np.linspace(0, 1, count)
    loops = length_px / (height_px * rng.uniform(0.5, 0.8))
    phase = 2 * np.pi * loops * t
    amplitude = height_px * (0.5 + 0.4 * np.abs(np.sin(phase * rng.uniform(0.13, 0.3) + rng.uniform(0, 6))))
    x = start[0] + t * length_px + np.sin(phase) * height_px * 0.25
    y = start[1] - amplitude * (0.5 - 0.5 * np.cos(phase))
    canvas.draw_path(hand_path(np.stack([x, y], 1), rng, 0.5, step_px=1.5), ink, rng)

