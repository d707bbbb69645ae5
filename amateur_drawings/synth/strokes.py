"""Hand-drawn strokes in four media, accumulated on an ink canvas and composited onto paper.

A stroke is a polyline in page pixels. :func:`hand_path` makes an ideal shape look hand-drawn (wobble,
tremor); :meth:`InkCanvas.draw_path` adds pressure (width and darkness along the stroke), overshoots, pen
lifts and gaps, and records which pixels the ink covers so that ground-truth masks follow the ink exactly.

Ink is composited multiplicatively (transmittance ``T ** coverage``), which is order-independent and makes
overlapping marker passes darker, as translucent marker ink does. Crayon and pencil coverage is thresholded
against the paper's grain, so light pressure leaves the paper's tooth white.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MEDIA = ("crayon", "marker", "pencil", "pen")

#: Colours children reach for, RGB in [0, 1].
BRIGHT_COLORS: dict[str, tuple[float, float, float]] = {
    "red": (0.85, 0.12, 0.12),
    "orange": (0.96, 0.5, 0.1),
    "yellow": (0.97, 0.85, 0.15),
    "green": (0.15, 0.62, 0.2),
    "dark_green": (0.1, 0.4, 0.15),
    "light_blue": (0.35, 0.65, 0.95),
    "blue": (0.12, 0.25, 0.8),
    "purple": (0.42, 0.18, 0.65),
    "pink": (0.95, 0.45, 0.7),
    "brown": (0.5, 0.3, 0.15),
    "black": (0.1, 0.1, 0.1),
    "peach": (0.98, 0.72, 0.55),
    "tan": (0.8, 0.6, 0.4),
}
GRAPHITE = (0.33, 0.33, 0.36)
PEN_COLORS = {"black": (0.08, 0.08, 0.1), "blue": (0.1, 0.15, 0.45), "red": (0.65, 0.1, 0.12)}

# Nominal stroke widths at a 512-px page, (min, max); scaled by the page's size.
_WIDTH_PX = {"crayon": (3.0, 5.5), "marker": (2.6, 4.8), "pencil": (1.1, 1.8), "pen": (1.2, 2.0)}
_OPACITY = {"crayon": (0.75, 0.92), "marker": (0.82, 0.95), "pencil": (0.45, 0.75), "pen": (0.85, 0.97)}


@dataclass(frozen=True)
class Ink:
    medium: str
    color_rgb: tuple[float, float, float]
    width_px: float
    opacity: float

    @property
    def key(self) -> tuple:
        return (self.medium, self.color_rgb, round(self.opacity, 3))


def sample_ink(rng: np.random.Generator, medium: str, unit: float, color: str | None = None,
               width_scale: float = 1.0) -> Ink:
    """An ink of ``medium``; ``color`` names a colour of :data:`BRIGHT_COLORS` or :data:`PEN_COLORS`."""
    if medium == "pencil":
        rgb = GRAPHITE
    elif medium == "pen":
        rgb = PEN_COLORS[color] if color in PEN_COLORS else PEN_COLORS[str(rng.choice(["black", "black", "blue"]))]
    else:
        name = color if color in BRIGHT_COLORS else str(rng.choice(list(BRIGHT_COLORS)))
        rgb = BRIGHT_COLORS[name]
        # A little variation between brands and sticks.
        rgb = tuple(min(1.0, max(0.0, c + d)) for c, d in zip(rgb, rng.normal(0, 0.03, 3).tolist()))
    low, high = _WIDTH_PX[medium]
    width = float(rng.uniform(low, high)) * unit * width_scale
    opacity = float(rng.uniform(*_OPACITY[medium]))
    return Ink(medium=medium, color_rgb=tuple(round(c, 3) for c in rgb), width_px=width, opacity=opacity)


def resample(path: np.ndarray, step_px: float, closed: bool = False) -> np.ndarray:
    """Points every ``step_px`` along a polyline ``(N, 2)`` (a closed one returns to near its start)."""
    path = np.asarray(path, dtype=np.float64)
    if closed:
        path = np.vstack([path, path[:1]])
    seg = np.hypot(*np.diff(path, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = arc[-1]
    if total < 1e-6:
        return path[:1].copy()
    count = max(2, int(np.ceil(total / step_px)) + 1)
    positions = np.linspace(0.0, total, count)
    if closed:
        positions = positions[:-1]
    return np.stack([np.interp(positions, arc, path[:, 0]), np.interp(positions, arc, path[:, 1])], axis=1)


def _normals(path: np.ndarray, closed: bool) -> np.ndarray:
    if closed:
        tangent = np.roll(path, -1, axis=0) - np.roll(path, 1, axis=0)
    else:
        tangent = np.gradient(path, axis=0) if len(path) > 1 else np.array([[1.0, 0.0]])
    length = np.maximum(np.hypot(tangent[:, 0], tangent[:, 1]), 1e-9)
    return np.stack([-tangent[:, 1], tangent[:, 0]], axis=1) / length[:, None]


def _smooth_noise(rng: np.random.Generator, count: int, sigma: float, correlation: int, closed: bool) -> np.ndarray:
    """1-D noise of standard deviation about ``sigma`` correlated over ``correlation`` samples."""
    correlation = max(1, correlation)
    controls = max(2, count // correlation + 2)
    values = rng.normal(0.0, sigma, controls)
    if closed:
        values[-1] = values[0]
    x = np.arange(count) * ((controls - 1.0) / max(count - 1, 1))
    base = np.minimum(x.astype(np.int64), controls - 2)
    t = x - base
    t = t * t * (3.0 - 2.0 * t)  # smoothstep: no kinks at the control points
    return values[base] * (1.0 - t) + values[base + 1] * t


def hand_path(path: np.ndarray, rng: np.random.Generator, wobble_px: float, closed: bool = False,
              step_px: float = 2.0, wavelength_px: float = 45.0) -> np.ndarray:
    """Make an ideal polyline look hand-drawn: slow wobble perpendicular to it plus a faint tremor."""
    points = resample(path, step_px, closed=closed)
    if len(points) < 3 or wobble_px <= 0:
        return points
    correlation = max(2, int(wavelength_px / step_px))
    offset = _smooth_noise(rng, len(points), wobble_px, correlation, closed)
    offset += _smooth_noise(rng, len(points), wobble_px * 0.12, 2, closed)
    if not closed:
        # Strokes start where the hand put the pen: keep the ends close to their targets.
        ramp = np.minimum(1.0, np.minimum(np.arange(len(points)), np.arange(len(points))[::-1]) / 4.0)
        offset *= 0.35 + 0.65 * ramp
    return points + _normals(points, closed) * offset[:, None]


def ellipse_path(center, radius_x: float, radius_y: float, angle_rad: float = 0.0, start_rad: float = 0.0,
                 sweep_rad: float = 2 * np.pi, step_px: float = 2.0) -> np.ndarray:
    """Points on an (arc of an) ellipse, about ``step_px`` apart."""
    perimeter = np.pi * (3 * (radius_x + radius_y) - np.sqrt((3 * radius_x + radius_y) * (radius_x + 3 * radius_y)))
    count = max(8, int(abs(sweep_rad) / (2 * np.pi) * perimeter / step_px))
    t = start_rad + np.linspace(0.0, sweep_rad, count, endpoint=abs(sweep_rad) < 2 * np.pi - 1e-6)
    x, y = radius_x * np.cos(t), radius_y * np.sin(t)
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.stack([center[0] + c * x - s * y, center[1] + s * x + c * y], axis=1)


def loop_stroke(loop: np.ndarray, rng: np.random.Generator, overshoot_prob: float) -> np.ndarray:
    """The pen path that draws a closed ``loop``: it either runs past the start or stops a little short."""
    count = len(loop)
    start = int(rng.integers(count))
    ordered = np.roll(loop, -start, axis=0)
    if rng.random() < overshoot_prob:
        extra = int(count * rng.uniform(0.02, 0.12))
        tail = ordered[:extra].copy()
        if len(tail):
            # Overshoot drifts off the line it retraces.
            drift = np.linspace(0.0, rng.uniform(1.0, 4.0), len(tail))[:, None]
            tail += _normals(ordered, True)[:extra] * drift * rng.choice([-1.0, 1.0])
        return np.vstack([ordered, ordered[:1], tail])
    keep = count - int(count * rng.uniform(0.0, 0.04))
    return ordered[:max(3, keep)]


def remove_gap(path: np.ndarray, rng: np.random.Generator, fraction: tuple[float, float]) -> list[np.ndarray]:
    """Split a path by removing a run of ``fraction`` of its points (an outline left open)."""
    count = len(path)
    gap = max(2, int(count * rng.uniform(*fraction)))
    if count - gap < 6:
        return [path]
    start = int(rng.integers(2, count - gap - 2))
    pieces = [path[:start], path[start + gap:]]
    return [p for p in pieces if len(p) >= 2]


def polygon_mask(shape: tuple[int, int], polygon: np.ndarray) -> np.ndarray:
    """uint8 raster (0/1) of a filled polygon in page pixels."""
    mask = np.zeros(shape, dtype=np.uint8)
    cv2.fillPoly(mask, [np.round(polygon * 8).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=3)
    return mask


class _Layer:
    __slots__ = ("ink", "coverage", "x0", "y0", "x1", "y1")

    def __init__(self, ink: Ink, shape: tuple[int, int]):
        self.ink = ink
        self.coverage = np.zeros(shape, dtype=np.float32)
        self.x0, self.y0, self.x1, self.y1 = shape[1], shape[0], 0, 0


class InkCanvas:
    """Accumulates ink per (medium, colour) over a page of ``shape`` = (height, width)."""

    def __init__(self, shape: tuple[int, int], unit: float):
        self.shape = shape
        self.unit = unit
        self._layers: dict[tuple, _Layer] = {}

    def _roi(self, points: np.ndarray, pad: float):
        height, width = self.shape
        x0 = int(max(0, np.floor(points[:, 0].min() - pad)))
        y0 = int(max(0, np.floor(points[:, 1].min() - pad)))
        x1 = int(min(width, np.ceil(points[:, 0].max() + pad) + 1))
        y1 = int(min(height, np.ceil(points[:, 1].max() + pad) + 1))
        return x0, y0, x1, y1

    def draw_path(self, path: np.ndarray, ink: Ink, rng: np.random.Generator, *, footprint: np.ndarray | None = None,
                  clip_out: np.ndarray | None = None, clip_in: np.ndarray | None = None, overshoot_prob: float = 0.0,
                  pen_lift_prob: float = 0.0, width_scale: float = 1.0, taper: bool = True) -> None:
        """Draw one stroke along ``path`` ``(N, 2)``.

        ``footprint`` (uint8, page-sized) receives 1 where the ink lands; ``clip_out`` / ``clip_in`` (uint8,
        page-sized) remove the ink inside / outside their non-zero pixels (a limb outline stopping at the body).
        """
        path = np.asarray(path, dtype=np.float64)
        if len(path) < 2:
            return
        width = max(0.8, ink.width_px * width_scale)
        if overshoot_prob and rng.random() < overshoot_prob:
            direction = path[-1] - path[-2]
            norm = np.hypot(*direction)
            if norm > 1e-6:
                extra = direction / norm * rng.uniform(2.0, 6.0) * self.unit
                path = np.vstack([path, path[-1] + extra * 0.5, path[-1] + extra])
        step = max(1.5, width * 0.7)
        points = resample(path, step)
        pieces = [points]
        if pen_lift_prob and len(points) > 12 and rng.random() < pen_lift_prob:
            cut = int(rng.integers(4, len(points) - 4))
            gap = max(1, int(rng.uniform(1.5, 4.0) * self.unit / step))
            pieces = [points[:cut], points[cut + gap:]]
        x0, y0, x1, y1 = self._roi(points, width + 2)
        if x1 <= x0 or y1 <= y0:
            return
        scratch = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        variable = ink.medium in ("crayon", "pencil")
        for piece in pieces:
            count = len(piece)
            if count < 2:
                continue
            pressure = 0.8 + _smooth_noise(rng, count, 0.12, 8, False)
            if taper:
                ends = np.minimum(np.arange(count), np.arange(count)[::-1])
                pressure *= 0.6 + 0.4 * np.minimum(1.0, ends / 3.0)
            pressure = np.minimum(np.maximum(pressure, 0.35), 1.1)
            widths = np.maximum(1, np.round(width * (0.7 + 0.35 * pressure))).astype(np.int64)
            alpha = pressure if variable else np.minimum(1.0, 0.6 + 0.5 * pressure)
            values = (np.minimum(np.maximum(alpha * 255, 40), 255) // 12 * 12).astype(np.int64)
            fixed = np.round((piece - (x0, y0)) * 8).astype(np.int32)
            # Runs of segments with the same width and darkness go in one polylines call.
            keys = (widths * 256 + values)[:-1]
            cuts = np.flatnonzero(np.diff(keys)) + 1
            starts = np.concatenate([[0], cuts])
            ends = np.concatenate([cuts, [count - 1]])
            for a, b in zip(starts.tolist(), ends.tolist()):
                cv2.polylines(scratch, [fixed[a:b + 1]], False, int(values[a]), int(widths[a]), cv2.LINE_AA, 3)
        if clip_out is not None:
            scratch[clip_out[y0:y1, x0:x1] > 0] = 0
        if clip_in is not None:
            scratch[clip_in[y0:y1, x0:x1] == 0] = 0
        self._accumulate(ink, scratch, x0, y0, x1, y1)
        if footprint is not None:
            # Any real ink counts (a faint 1-px pencil line is mostly anti-aliased edge).
            footprint[y0:y1, x0:x1] |= (scratch > 24).astype(np.uint8)

    def _accumulate(self, ink: Ink, scratch: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> None:
        layer = self._layers.get(ink.key)
        if layer is None:
            layer = self._layers[ink.key] = _Layer(ink, self.shape)
        cv2.scaleAdd(scratch.astype(np.float32), 1.0 / 255.0, layer.coverage[y0:y1, x0:x1],
                     dst=layer.coverage[y0:y1, x0:x1])
        layer.x0, layer.y0 = min(layer.x0, x0), min(layer.y0, y0)
        layer.x1, layer.y1 = max(layer.x1, x1), max(layer.y1, y1)

    def scribble_fill(self, region: np.ndarray, ink: Ink, rng: np.random.Generator, *, footprint: np.ndarray | None = None,
                      clip_out: np.ndarray | None = None, spacing_scale: float = 1.0, overflow_px: float = 2.0,
                      coverage: float = 1.0) -> None:
        """Colour in ``region`` (uint8 page mask) with back-and-forth strokes, as a child fills a shape.

        Lines run at a random angle; each one reaches the region's edge give or take a little, and with
        ``coverage`` < 1 some lines are skipped, leaving paper showing through.
        """
        bx, by, bw, bh = cv2.boundingRect(region)
        if bw == 0 or bh == 0:
            return
        ys, xs = np.nonzero(region[by:by + bh, bx:bx + bw])
        if len(xs) < 4:
            return
        xs, ys = xs + bx, ys + by
        angle = rng.uniform(0, np.pi)
        c, s = np.cos(angle), np.sin(angle)
        along = xs * c + ys * s
        across = -xs * s + ys * c
        # Markers are laid down edge to edge (overlaps show as darker streaks); crayon and pencil leave gaps.
        density = {"marker": (0.4, 0.75), "crayon": (0.55, 1.05), "pencil": (1.0, 2.2), "pen": (1.3, 2.8)}[ink.medium]
        spacing = max(1.5, ink.width_px * rng.uniform(*density) * spacing_scale)
        line = ((across - across.min()) / spacing).astype(np.int64)
        count = int(line.max()) + 1
        low = np.full(count, np.inf)
        high = np.full(count, -np.inf)
        np.minimum.at(low, line, along)
        np.maximum.at(high, line, along)
        points = []
        forward = True
        for j in range(count):
            if not np.isfinite(low[j]) or (coverage < 1 and rng.random() > coverage):
                continue
            a = low[j] + rng.uniform(-overflow_px, overflow_px * 0.6) * self.unit
            b = high[j] + rng.uniform(-overflow_px * 0.6, overflow_px) * self.unit
            n = across.min() + (j + 0.5) * spacing
            ends = [(a, n), (b, n)] if forward else [(b, n), (a, n)]
            forward = not forward
            for t, m in ends:
                points.append((t * c - m * s, t * s + m * c))
        if len(points) < 2:
            return
        path = np.array(points)
        # Break the zigzag into a few strokes: children lift the crayon now and then.
        splits = np.sort(rng.choice(np.arange(2, len(path) - 1), size=min(len(path) // 12, 3), replace=False)) \
            if len(path) > 24 else np.array([], dtype=int)
        allowed = None
        if overflow_px > 0:
            grow = max(1, int(round(overflow_px * self.unit)))
            x0, y0 = max(0, bx - grow - 2), max(0, by - grow - 2)
            x1, y1 = min(self.shape[1], bx + bw + grow + 2), min(self.shape[0], by + bh + grow + 2)
            allowed = np.zeros(self.shape, dtype=np.uint8)
            allowed[y0:y1, x0:x1] = cv2.dilate(region[y0:y1, x0:x1], np.ones((2 * grow + 1,) * 2, np.uint8))
        else:
            allowed = region
        for piece in np.split(path, splits):
            if len(piece) < 2:
                continue
            wobbly = hand_path(piece, rng, 0.6 * self.unit, step_px=max(3.0, spacing * 2))
            self.draw_path(wobbly, ink, rng, footprint=footprint, clip_out=clip_out, clip_in=allowed, taper=False,
                           width_scale=rng.uniform(1.0, 1.3))

    def blur(self, sigma_px: float) -> None:
        """Soften every layer (ghosts of erased lines, graphite smudges)."""
        pad = int(3 * sigma_px) + 1
        height, width = self.shape
        for layer in self._layers.values():
            if layer.x1 <= layer.x0:
                continue
            layer.x0, layer.y0 = max(0, layer.x0 - pad), max(0, layer.y0 - pad)
            layer.x1, layer.y1 = min(width, layer.x1 + pad), min(height, layer.y1 + pad)
            ys, xs = slice(layer.y0, layer.y1), slice(layer.x0, layer.x1)
            layer.coverage[ys, xs] = cv2.GaussianBlur(layer.coverage[ys, xs], (0, 0), sigma_px)

    def composite(self, paper_rgb: np.ndarray, grain: np.ndarray, strength: float = 1.0) -> np.ndarray:
        """Multiply every layer onto ``paper_rgb`` (float32 ``(H, W, 3)`` in [0, 1], modified and returned);
        ``strength`` below 1 draws every stroke fainter (its ink's log-transmittance scaled)."""
        for layer in self._layers.values():
            if layer.x1 <= layer.x0:
                continue
            ys, xs = slice(layer.y0, layer.y1), slice(layer.x0, layer.x1)
            coverage = layer.coverage[ys, xs]
            medium = layer.ink.medium
            if medium == "crayon":
                effective = np.clip(coverage * 1.5 - grain[ys, xs] * 0.95, 0.0, 1.8)
            elif medium == "pencil":
                effective = np.clip(coverage * 1.3 - grain[ys, xs] * 0.6, 0.0, 1.6)
            elif medium == "marker":
                effective = np.minimum(coverage, 2.4)
            else:
                effective = np.minimum(coverage, 1.3)
            transmittance = 1.0 - layer.ink.opacity * (1.0 - np.asarray(layer.ink.color_rgb, dtype=np.float32))
            log_t = np.log(np.maximum(transmittance, 0.02)).astype(np.float32)
            paper_rgb[ys, xs] *= np.exp(effective[..., None] * (log_t * np.float32(strength)))
        return paper_rgb
