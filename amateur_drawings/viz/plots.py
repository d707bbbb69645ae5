"""Small OpenCV plotting pieces for reports (no matplotlib dependency): a log-x axis over training-set sizes (or any
sizes), its y linear or log-scaled."""

from __future__ import annotations

import math
from typing import Callable, Sequence

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_SIMPLEX
BLACK, GREY = (0, 0, 0), (205, 205, 205)


def draw_log_size_axes(
    image: np.ndarray,
    plot_box: tuple[int, int, int, int],
    sizes: Sequence[float],
    y_max: float = 1.0,
    font_scale: float = 0.42,
    y_log_min: float | None = None,
) -> Callable[[float, float], tuple[int, int]]:
    """Grid, ticks and frame of a plot with log-scaled sizes on x (ticks at 1, 2, 5 × 10^k) and ``0..y_max`` on y
    (log-scaled ``y_log_min..y_max`` with ticks at the powers of ten when ``y_log_min`` is given), inside
    ``plot_box`` = (left, top, right, bottom) pixels. Returns ``to_px(size, value)``; values are clipped to the
    axis. Titles and axis labels are the caller's."""
    left, top, right, bottom = plot_box
    low, high = math.log10(min(sizes)), math.log10(max(sizes))
    if high - low < 1e-9:
        low, high = low - 0.5, high + 0.5
    if y_log_min is not None:
        y_low, y_high = math.floor(math.log10(y_log_min)), math.ceil(math.log10(y_max))
        y_high = max(y_high, y_low + 1)

    def fraction(value: float) -> float:
        if y_log_min is None:
            return value / y_max
        return (math.log10(max(value, 10.0**y_low)) - y_low) / (y_high - y_low)

    def to_px(size: float, value: float) -> tuple[int, int]:
        x = left + (math.log10(size) - low) / (high - low) * (right - left)
        y = bottom - min(max(fraction(value), 0.0), 1.0) * (bottom - top)
        return int(round(x)), int(round(y))

    y_ticks = np.linspace(0, y_max, 6) if y_log_min is None else [10.0**e for e in range(y_low, y_high + 1)]
    for tick in y_ticks:
        _, y = to_px(10**low, tick)
        cv2.line(image, (left, y), (right, y), GREY, 1)
        cv2.putText(image, f"{tick:g}", (left - 42, y + 5), FONT, font_scale, BLACK, 1, cv2.LINE_AA)
    for exponent in range(math.floor(low), math.ceil(high) + 1):
        for mantissa in (1, 2, 5):
            size = mantissa * 10**exponent
            if 10**low - 1e-9 <= size <= 10**high + 1e-9:
                x, _ = to_px(size, 10.0**y_low if y_log_min is not None else 0)
                cv2.line(image, (x, top), (x, bottom), GREY, 1)
                cv2.putText(image, f"{size:g}", (x - 12, bottom + 19), FONT, font_scale, BLACK, 1, cv2.LINE_AA)
    cv2.rectangle(image, (left, top), (right, bottom), BLACK, 1)
    return to_px
