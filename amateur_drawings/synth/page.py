"""The sheet of paper: plain, lined, graph or coloured paper, the figure(s) laid out on it, a scene around them
(sun, clouds, house, tree, grass, words) and the marks of erasing and smudging.

Scene elements are never part of a figure's footprint; they are placed clear of the figures, except the
ground line or grass that may run through the figures' feet (paper, Discussion: "background objects that
touch the character are drawn with the same pencil or marker").
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from amateur_drawings.synth.config import SynthConfig
from amateur_drawings.synth.figure import detach_a_limb, plan_figure
from amateur_drawings.synth.figure_drawing import DrawnFigure, draw_figure
from amateur_drawings.synth.lettering import WORDS, cursive_line, write_word
from amateur_drawings.synth.strokes import (
    Ink, InkCanvas, ellipse_path, hand_path, loop_stroke, polygon_mask, resample, sample_ink,
)

_PASTEL_PAPERS = [(0.93, 0.86, 0.7), (0.78, 0.88, 0.95), (0.96, 0.82, 0.86), (0.85, 0.93, 0.8), (0.97, 0.94, 0.7)]


@dataclass
class PageRender:
    rgb: np.ndarray  # (H, W, 3) float32 in [0, 1]
    figures: list[DrawnFigure]
    attributes: dict
    unit: float  # page pixels per pixel of a 512-px page


def _low_frequency_noise(rng: np.random.Generator, shape: tuple[int, int], cell_px: int) -> np.ndarray:
    small = rng.standard_normal((max(2, shape[0] // cell_px), max(2, shape[1] // cell_px))).astype(np.float32)
    return cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def paper_texture(rng: np.random.Generator, kind: str, shape: tuple[int, int], unit: float) -> tuple[np.ndarray, np.ndarray]:
    """Paper colour ``(H, W, 3)`` float32 with its printed rules, and the paper's grain ``(H, W)`` in [0, 1]."""
    height, width = shape
    grain = rng.random(shape, dtype=np.float32)
    grain = cv2.GaussianBlur(grain, (0, 0), 0.7 * max(1.0, unit))
    spread = max(float(grain[::4, ::4].std()), 1e-6)
    grain = np.clip((grain - 0.5) * np.float32(0.22 / spread) + 0.5, 0.0, 1.0)
    if kind == "colored":
        base = np.array(_PASTEL_PAPERS[int(rng.integers(len(_PASTEL_PAPERS)))], dtype=np.float32)
    else:
        base = np.array([0.96, 0.955, 0.94], dtype=np.float32) + rng.normal(0, 0.012, 3).astype(np.float32)
    mottle = _low_frequency_noise(rng, shape, int(48 * unit)) * 0.007 + (grain - 0.5) * 0.03
    rgb = np.clip(base[None, None, :] * (1.0 + mottle[..., None]), 0.0, 1.0).astype(np.float32)
    if kind in ("lined", "graph"):
        rules = np.zeros(shape, dtype=np.float32)
        color = np.array([0.55, 0.7, 0.92] if rng.random() < 0.8 else [0.6, 0.6, 0.6], dtype=np.float32)
        thickness = 1
        if kind == "lined":
            spacing = height * rng.uniform(0.028, 0.042)
            for y in np.arange(height * rng.uniform(0.07, 0.12), height, spacing):
                cv2.line(rules, (0, int(y * 8)), (width * 8, int(y * 8)), 0.8, thickness, cv2.LINE_AA, 3)
            if rng.random() < 0.8:
                margin = rng.uniform(0.08, 0.14) * width
                red = np.zeros(shape, np.float32)
                cv2.line(red, (int(margin * 8), 0), (int(margin * 8), height * 8), 0.9, thickness, cv2.LINE_AA, 3)
                rgb *= 1.0 - red[..., None] * (1.0 - np.array([0.9, 0.45, 0.5], np.float32)) * 0.8
        else:
            spacing = width * rng.uniform(0.02, 0.035)
            offset = rng.uniform(0, spacing, 2)
            for x in np.arange(offset[0], width, spacing):
                cv2.line(rules, (int(x * 8), 0), (int(x * 8), height * 8), 0.55, thickness, cv2.LINE_AA, 3)
            for y in np.arange(offset[1], height, spacing):
                cv2.line(rules, (0, int(y * 8)), (width * 8, int(y * 8)), 0.55, thickness, cv2.LINE_AA, 3)
        strength = rng.uniform(0.45, 0.8)
        rgb *= 1.0 - rules[..., None] * (1.0 - color) * strength
    return rgb, grain


def _figure_extent(plan, margin: float) -> np.ndarray:
    points = [plan.head_center - plan.head_radii, plan.head_center + plan.head_radii]
    for limb in plan.arms + plan.legs:
        points.extend(limb.path)
    if plan.torso is not None:
        points.extend(plan.torso.polygon)
    points = np.array(points)
    extent = np.concatenate([points.min(0), points.max(0)])
    extent[:2] -= margin
    extent[2:] += margin
    extent[1] -= plan.head_radii[1] * 0.8  # hair, hats, crowns and ears sit above the head
    return extent


def _boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    return not (a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1])


def _place(rng: np.random.Generator, size: tuple[float, float], area: tuple[float, float, float, float],
           reserved: list[np.ndarray], tries: int = 48) -> np.ndarray | None:
    """A free ``[x0, y0, x1, y1]`` box of ``size`` (or somewhat smaller) inside ``area``, clear of ``reserved``
    boxes, or None. The box found is added to ``reserved``."""
    for scale in (1.0, 0.75, 0.55, 0.4):
        width, height = size[0] * scale, size[1] * scale
        if area[2] - area[0] < width or area[3] - area[1] < height:
            continue
        for _ in range(max(1, tries // 4)):
            x0 = rng.uniform(area[0], area[2] - width)
            y0 = rng.uniform(area[1], area[3] - height)
            box = np.array([x0, y0, x0 + width, y0 + height])
            if not any(_boxes_overlap(box, other) for other in reserved):
                reserved.append(box)
                return box
    return None


class _ScenePainter:
    def __init__(self, canvas: InkCanvas, rng: np.random.Generator, medium: str, shape: tuple[int, int]):
        self.canvas, self.rng, self.medium, self.shape = canvas, rng, medium, shape
        self.unit = canvas.unit
        self.colorful = medium in ("crayon", "marker")

    def ink(self, color: str, width_scale: float = 1.0) -> Ink:
        return sample_ink(self.rng, self.medium, self.unit, color if self.colorful else None, width_scale)

    def outline(self, ideal: np.ndarray, ink: Ink, size: float, fill: Ink | None = None) -> np.ndarray:
        loop = hand_path(ideal, self.rng, min(2.0 * self.unit, 0.06 * size), closed=True, step_px=2 * self.unit)
        if fill is not None:
            self.canvas.scribble_fill(polygon_mask(self.shape, loop), fill, self.rng,
                                      coverage=self.rng.uniform(0.7, 1.0))
        self.canvas.draw_path(loop_stroke(loop, self.rng, 0.6), ink, self.rng)
        return loop

    def line(self, path: np.ndarray, ink: Ink, size: float, width_scale: float = 1.0) -> None:
        self.canvas.draw_path(hand_path(path, self.rng, min(1.5 * self.unit, 0.05 * size), step_px=2 * self.unit), ink,
                              self.rng, overshoot_prob=0.3, width_scale=width_scale)

    def sun(self, box: np.ndarray, corner: bool) -> None:
        rng = self.rng
        radius = (box[2] - box[0]) / 2 / 1.8
        center = (box[:2] + box[2:]) / 2
        if corner:
            center = np.array([0.0 if center[0] < self.shape[1] / 2 else self.shape[1], 0.0])
            radius *= 1.6
        ink = self.ink(str(rng.choice(["yellow", "orange", "yellow", "red"])))
        fill = ink if rng.random() < 0.5 else None
        self.outline(ellipse_path(center, radius, radius, step_px=2.0), ink, radius * 2, fill)
        rays = int(rng.integers(7, 15))
        for angle in np.linspace(0, 2 * np.pi, rays, endpoint=False) + rng.uniform(0, 1):
            direction = np.array([np.cos(angle), np.sin(angle)])
            self.line(np.stack([center + direction * radius * 1.25, center + direction * radius * rng.uniform(1.6, 2.0)]),
                      ink, radius)

    def cloud(self, box: np.ndarray) -> None:
        rng = self.rng
        center = (box[:2] + box[2:]) / 2
        rx, ry = (box[2] - box[0]) / 2 * 0.85, (box[3] - box[1]) / 2 * 0.8
        bumps = int(rng.integers(4, 8))
        t = np.linspace(0, 2 * np.pi, 160, endpoint=False)
        radius = 1.0 + 0.2 * np.abs(np.sin(bumps * t / 2 + rng.uniform(0, 3)))
        ideal = np.stack([center[0] + rx * radius * np.cos(t), center[1] + ry * radius * np.sin(t)], 1)
        ink = self.ink(str(rng.choice(["light_blue", "blue", "black"])))
        fill = self.ink("light_blue") if self.colorful and rng.random() < 0.35 else None
        self.outline(ideal, ink, rx * 2, fill)

    def birds(self, box: np.ndarray) -> None:
        ink = self.ink("black", 0.7)
        for _ in range(int(self.rng.integers(1, 4))):
            center = self.rng.uniform(box[:2], box[2:])
            size = (box[2] - box[0]) * self.rng.uniform(0.08, 0.15)
            left = ellipse_path(center - [size / 2, 0], size / 2, size / 3, 0, np.pi * 1.1, np.pi * 0.8, 1.5)
            right = ellipse_path(center + [size / 2, 0], size / 2, size / 3, 0, np.pi * 1.1, np.pi * 0.8, 1.5)
            self.line(np.vstack([left, right]), ink, size)

    def house(self, box: np.ndarray) -> None:
        rng = self.rng
        x0, y0, x1, y1 = box
        roof_y = y0 + (y1 - y0) * rng.uniform(0.3, 0.45)
        wall = self.ink(str(rng.choice(["red", "brown", "black", "blue", "orange"])))
        wall_shape = np.array([[x0, roof_y], [x1, roof_y], [x1, y1], [x0, y1]])
        self.outline(resample(wall_shape, 3.0, closed=True), wall, x1 - x0,
                     self.ink(str(rng.choice(["yellow", "pink", "light_blue"]))) if self.colorful and rng.random() < 0.3 else None)
        overhang = (x1 - x0) * rng.uniform(0.0, 0.12)
        roof = np.array([[x0 - overhang, roof_y], [(x0 + x1) / 2, y0], [x1 + overhang, roof_y]])
        roof_ink = self.ink(str(rng.choice(["red", "brown", "black", "orange"])))
        self.outline(resample(roof, 3.0, closed=True), roof_ink, x1 - x0, roof_ink if rng.random() < 0.5 else None)
        door_w, door_h = (x1 - x0) * rng.uniform(0.18, 0.28), (y1 - roof_y) * rng.uniform(0.35, 0.55)
        door_x = x0 + (x1 - x0) * rng.uniform(0.2, 0.6)
        door = np.array([[door_x, y1], [door_x, y1 - door_h], [door_x + door_w, y1 - door_h], [door_x + door_w, y1]])
        self.line(resample(door, 3.0), wall, door_h)
        window = (x1 - x0) * rng.uniform(0.15, 0.22)
        wx = x0 + (x1 - x0) * 0.12 if door_x > (x0 + x1) / 2 - door_w / 2 else x1 - (x1 - x0) * 0.12 - window
        wy = roof_y + (y1 - roof_y) * 0.15
        square = np.array([[wx, wy], [wx + window, wy], [wx + window, wy + window], [wx, wy + window]])
        self.outline(resample(square, 2.0, closed=True), wall, window)
        self.line(np.array([[wx + window / 2, wy], [wx + window / 2, wy + window]]), wall, window, 0.7)
        self.line(np.array([[wx, wy + window / 2], [wx + window, wy + window / 2]]), wall, window, 0.7)

    def tree(self, box: np.ndarray) -> None:
        rng = self.rng
        x0, y0, x1, y1 = box
        cx = (x0 + x1) / 2
        crown_bottom = y0 + (y1 - y0) * rng.uniform(0.5, 0.65)
        trunk_half = (x1 - x0) * rng.uniform(0.08, 0.14)
        brown = self.ink("brown")
        trunk = np.array([[cx - trunk_half, y1], [cx - trunk_half, crown_bottom - 2], [cx + trunk_half, crown_bottom - 2],
                          [cx + trunk_half, y1]])
        self.outline(resample(trunk, 3.0, closed=True), brown, y1 - crown_bottom, brown if rng.random() < 0.6 else None)
        rx, ry = (x1 - x0) / 2 * 0.9, (crown_bottom - y0) / 2 * 1.05
        t = np.linspace(0, 2 * np.pi, 140, endpoint=False)
        radius = 1.0 + 0.12 * np.abs(np.sin(int(rng.integers(5, 9)) * t / 2))
        crown = np.stack([cx + rx * radius * np.cos(t), y0 + ry + ry * radius * np.sin(t) * 0.95], 1)
        green = self.ink(str(rng.choice(["green", "dark_green"])))
        self.outline(crown, green, rx * 2, green if rng.random() < 0.7 else None)
        if rng.random() < 0.3:
            red = self.ink("red")
            for _ in range(int(rng.integers(3, 7))):
                angle, dist = rng.uniform(0, 2 * np.pi), rng.uniform(0, 0.7)
                point = np.array([cx + np.cos(angle) * rx * dist, y0 + ry + np.sin(angle) * ry * dist])
                r = rx * 0.08
                self.canvas.draw_path(ellipse_path(point, r, r, step_px=1.0), red, rng, width_scale=1.5)

    def grass(self, y: float, spans: list[tuple[float, float]]) -> None:
        rng = self.rng
        ink = self.ink(str(rng.choice(["green", "dark_green"])))
        height = self.unit * rng.uniform(6, 14)
        zigzag = rng.random() < 0.5
        for a, b in spans:
            if b - a < 4:
                continue
            if zigzag:
                xs = np.arange(a, b, height * rng.uniform(0.4, 0.7))
                ys = np.where(np.arange(len(xs)) % 2 == 0, y, y - height) + rng.normal(0, height * 0.1, len(xs))
                self.line(np.stack([xs, ys], 1), ink, b - a)
            else:
                for x in np.arange(a, b, self.unit * rng.uniform(3, 6)):
                    tip = np.array([x + rng.normal(0, 2) * self.unit, y - height * rng.uniform(0.6, 1.3)])
                    self.canvas.draw_path(np.array([[x, y + rng.normal(0, 1)], tip]), ink, self.rng, width_scale=0.8)

    def ball(self, box: np.ndarray) -> None:
        rng = self.rng
        center, radius = (box[:2] + box[2:]) / 2, (box[2] - box[0]) / 2 * 0.95
        ink = self.ink(str(rng.choice(["red", "blue", "orange", "purple", "green", "black"])))
        fill = self.ink(str(rng.choice(["red", "yellow", "blue", "orange", "pink"]))) \
            if self.colorful and rng.random() < 0.6 else None
        self.outline(ellipse_path(center, radius, radius, step_px=2.0), ink, 2 * radius, fill)
        if rng.random() < 0.5:  # a seam or stripes
            for offset in rng.uniform(-0.5, 0.5, int(rng.integers(1, 3))):
                self.line(ellipse_path(center + [offset * radius, 0], radius * 0.35, radius * 0.9, 0.0,
                                       -np.pi / 2, np.pi, 2.0), ink, radius)

    def animal(self, box: np.ndarray) -> None:
        """A dog or cat side on: an oval body, a round head, four stick or block legs, a tail."""
        rng = self.rng
        x0, y0, x1, y1 = box
        w, h = x1 - x0, y1 - y0
        ink = self.ink(str(rng.choice(["brown", "black", "orange"])))
        fill = ink if self.colorful and rng.random() < 0.4 else None
        body = np.array([x0 + w * 0.5, y0 + h * 0.5])
        self.outline(ellipse_path(body, w * 0.32, h * 0.2, step_px=2.0), ink, w, fill)
        head = np.array([x0 + w * rng.choice([0.15, 0.85]), y0 + h * 0.3])
        self.outline(ellipse_path(head, w * 0.13, w * 0.12, step_px=2.0), ink, w * 0.26, fill)
        for fx in (0.3, 0.42, 0.58, 0.7):
            foot_x = x0 + w * fx
            self.line(np.array([[foot_x, y0 + h * 0.62], [foot_x + rng.normal(0, w * 0.02), y1]]), ink, h * 0.4)
        tail_x = x0 + w * (0.84 if head[0] < body[0] else 0.16)
        self.line(np.array([[tail_x, y0 + h * 0.45], [tail_x + np.sign(tail_x - body[0]) * w * 0.12, y0 + h * 0.2]]),
                  ink, h * 0.3)

    def scribble(self, box: np.ndarray) -> None:
        """A coloured-in blob or a tangle of loops (children fill pages with them)."""
        rng = self.rng
        center = (box[:2] + box[2:]) / 2
        rx, ry = (box[2] - box[0]) / 2 * 0.9, (box[3] - box[1]) / 2 * 0.9
        ink = self.ink(str(rng.choice(["red", "blue", "green", "purple", "orange", "black"])))
        if rng.random() < 0.5:
            t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
            radius = 1.0 + 0.25 * np.sin(int(rng.integers(2, 5)) * t + rng.uniform(0, 6))
            loop = np.stack([center[0] + rx * radius * np.cos(t) * 0.8, center[1] + ry * radius * np.sin(t) * 0.8], 1)
            self.outline(loop, ink, 2 * rx, ink)
        else:
            points = center + rng.normal(0, 0.45, (int(rng.integers(8, 16)), 2)) * [rx, ry]
            points = np.clip(points, box[:2], box[2:])
            self.line(resample(points, 2.0), ink, 2 * rx)

    def ground(self, y: float, x0: float, x1: float) -> None:
        ink = self.ink(str(self.rng.choice(["green", "brown", "black"])))
        xs = np.linspace(x0, x1, 30)
        self.line(np.stack([xs, y + np.cumsum(self.rng.normal(0, 0.3, len(xs)))], 1), ink, x1 - x0)


def _plan_fitted(rng, config: SynthConfig, schema: str, style: str, area: np.ndarray, height: float, unit: float):
    """Plan a figure of about ``height`` in ``area`` ``[x0, y0, x1, y1]``; shrink and move it until it fits.

    The plan is drawn once and then transformed, so that what a figure looks like does not depend on whether
    it fitted (re-drawing until one fits would favour narrow figures, e.g. ones without arms).
    """
    center_x = rng.uniform(area[0] + 0.45 * height, area[2] - 0.45 * height) \
        if area[2] - area[0] > 0.9 * height else (area[0] + area[2]) / 2
    top = rng.uniform(area[1] + 0.18 * height, max(area[1] + 0.18 * height, area[3] - height))
    plan = plan_figure(rng, config.figure, schema, style, center_x, top, height, unit)
    extent = _figure_extent(plan, 0.08 * height)
    size = extent[2:] - extent[:2]
    room = area[2:] - area[:2]
    factor = min(1.0, float(np.min(room / np.maximum(size, 1e-6))))
    about = (extent[:2] + extent[2:]) / 2
    low, high = about - size * factor / 2, about + size * factor / 2
    offset = np.maximum(0.0, area[:2] - low) - np.maximum(0.0, high - area[2:])
    if factor < 1.0 or offset.any():
        plan = plan.scaled(factor, about, offset)
    detach_a_limb(plan, rng, config.figure, unit)
    return plan


def render_page(rng: np.random.Generator, config: SynthConfig, page_width: int, page_height: int,
                negative: str | None = None) -> PageRender:
    """Draw a whole page; figures first so that the scene can keep clear of them. ``negative`` (``"blank"`` or
    ``"scenery"``, :meth:`PageConfig.negative_kind`) draws a page without any figure instead."""
    shape = (page_height, page_width)
    unit = max(page_width, page_height) / 512.0
    page_cfg, figure_cfg = config.page, config.figure
    paper = page_cfg.paper_weights.sample(rng)
    rgb, grain = paper_texture(rng, paper, shape, unit)
    canvas = InkCanvas(shape, unit)
    if negative is not None:
        return _render_negative(rng, config, canvas, rgb, grain, paper, negative)

    num_figures = 2 if rng.random() < figure_cfg.second_figure_prob else 1
    margin = 0.03 * min(shape)
    page_box = np.array([margin, margin, page_width - margin, page_height - margin])
    figures: list[DrawnFigure] = []
    medium = config.strokes.medium_weights.sample(rng)
    small = rng.random() < figure_cfg.small_figure_prob
    for k in range(num_figures):
        schema = figure_cfg.schema_weights.sample(rng)
        style = figure_cfg.style_weights.sample(rng)
        figure_medium = medium if (k == 0 or rng.random() < figure_cfg.second_figure_same_medium_prob) \
            else config.strokes.medium_weights.sample(rng)
        if num_figures == 1:
            fraction = figure_cfg.small_height_fraction if small else figure_cfg.large_height_fraction
            height = rng.uniform(*fraction) * page_height
            area = page_box
        else:
            height = rng.uniform(0.38, 0.6) * page_height
            half = (page_box[0] + page_box[2]) / 2
            area = np.array([page_box[0], page_box[1], half, page_box[3]]) if k == 0 else \
                np.array([half, page_box[1], page_box[2], page_box[3]])
        height = min(height, (area[2] - area[0]) * 1.05)
        plan = _plan_fitted(rng, config, schema, style, area, height, unit)
        figures.append(draw_figure(canvas, plan, rng, figure_cfg, config.strokes, figure_medium))

    boxes = []
    for figure in figures:
        x, y, w, h = cv2.boundingRect(figure.footprint)
        boxes.append(np.array([x, y, x + w, y + h], dtype=np.float64))
    scene: list[str] = []
    if rng.random() < page_cfg.scene_prob:
        scene = _draw_scene(canvas, rng, config, shape, boxes, medium if rng.random() < 0.6
                            else config.strokes.medium_weights.sample(rng), paper)

    if rng.random() < page_cfg.objects_prob:
        heights = [box[3] - box[1] for box in boxes]
        scene += _draw_objects(canvas, rng, config, shape, boxes, max(heights), medium)
    rgb, marks = _finish_page(rng, config, canvas, rgb, grain, medium, boxes, unit)
    attributes = {"paper": paper, "scene": scene, **marks, "page_kind": "figure"}
    return PageRender(rgb=rgb, figures=figures, attributes=attributes, unit=unit)


def _finish_page(rng: np.random.Generator, config: SynthConfig, canvas: InkCanvas, rgb: np.ndarray,
                 grain: np.ndarray, medium: str, boxes: list, unit: float) -> tuple[np.ndarray, dict]:
    """The ink composited onto the paper (faint for some pencil and pen pages) and the marks of erasing and
    smudging around ``boxes``: the page and its ``eraser_marks`` / ``smudges`` / ``faint_strokes`` attributes."""
    strength = 1.0
    if medium in ("pencil", "pen") and rng.random() < config.strokes.faint_prob:
        strength = float(rng.uniform(*config.strokes.faint_strength))
    rgb = canvas.composite(rgb, grain, strength)
    eraser = rng.random() < config.page.eraser_marks_prob
    smudge = rng.random() < config.page.smudge_prob
    if eraser or smudge:
        _erasing_and_smudges(rng, rgb, boxes, unit, eraser, smudge, grain)
    return rgb, {"eraser_marks": eraser, "smudges": smudge, "faint_strokes": strength < 1.0}


def _render_negative(rng: np.random.Generator, config: SynthConfig, canvas: InkCanvas, rgb: np.ndarray,
                     grain: np.ndarray, paper: str, kind: str) -> PageRender:
    """A hard negative: a page without a figure. ``"blank"``: the paper alone (its rules, eraser marks, smudges).
    ``"scenery"``: a scene (ground, sun, clouds, house, tree, words: every element at its usual probability) and,
    on 3 pages in 4, 1-3 drawn objects as large as a figure would be (:func:`_draw_objects`), anywhere on the
    sheet, the middle included: nothing on it may be taken for the figure."""
    shape = rgb.shape[:2]
    height, width = shape
    figure_cfg = config.figure
    medium = config.strokes.medium_weights.sample(rng)
    fraction = figure_cfg.small_height_fraction if rng.random() < figure_cfg.small_figure_prob \
        else figure_cfg.large_height_fraction
    figure_height = rng.uniform(*fraction) * height
    # Where a figure would have stood: the marks of erasing and smudging gather there.
    centre = np.array([rng.uniform(0.35, 0.65) * width, rng.uniform(0.4, 0.6) * height])
    half = np.array([0.3 * figure_height, 0.5 * figure_height])
    stand_in = np.concatenate([centre - half, centre + half]).clip(0, [width, height, width, height])
    scene: list[str] = []
    if kind == "scenery":
        scene = _draw_scene(canvas, rng, config, shape, [], medium, paper)
        if rng.random() < 0.75 or not scene:
            scene += _draw_objects(canvas, rng, config, shape, [], figure_height, medium)
    rgb, marks = _finish_page(rng, config, canvas, rgb, grain, medium, [stand_in], canvas.unit)
    attributes = {"paper": paper, "scene": scene, **marks, "page_kind": kind, "medium": medium}
    return PageRender(rgb=rgb, figures=[], attributes=attributes, unit=canvas.unit)


def _draw_scene(canvas: InkCanvas, rng: np.random.Generator, config: SynthConfig, shape: tuple[int, int],
                figure_boxes: list[np.ndarray], medium: str, paper: str) -> list[str]:
    page_cfg = config.page
    height, width = shape
    unit = canvas.unit
    painter = _ScenePainter(canvas, rng, medium, shape)
    pad = 0.03 * min(shape)
    reserved = [box + [-pad, -pad, pad, pad] for box in figure_boxes]
    drawn: list[str] = []
    if figure_boxes:
        feet_y = max(box[3] for box in figure_boxes)
        touches = rng.random() < page_cfg.scene_touches_figure_prob
    else:  # a page of scenery only: the ground line where feet would stand
        feet_y, touches = rng.uniform(0.7, 0.9) * height, False
    ground_y = feet_y - rng.uniform(0.0, 0.02) * height if touches else \
        min(height - pad, feet_y + rng.uniform(0.02, 0.08) * height)
    if rng.random() < page_cfg.grass_prob:
        spans = [(pad, width - pad)]
        if not touches:
            spans = [(pad, width - pad)] if ground_y > feet_y + 4 * unit else []
        painter.grass(ground_y, spans)
        drawn.append("grass")
    elif touches and rng.random() < 0.5:
        painter.ground(ground_y, pad, width - pad)
        drawn.append("ground")
    if touches and drawn:
        drawn.append("touching_figure")
    if rng.random() < page_cfg.sun_prob:
        size = min(shape) * rng.uniform(0.14, 0.22)
        corner = rng.random() < 0.3
        box = _place(rng, (size, size), (pad, pad, width - pad, height * 0.4), reserved)
        if box is not None or corner:
            painter.sun(box if box is not None else np.array([0, 0, size, size]), corner)
            drawn.append("sun")
    if rng.random() < page_cfg.clouds_prob:
        for _ in range(int(rng.integers(1, 4))):
            size = min(shape) * rng.uniform(0.15, 0.3)
            box = _place(rng, (size, size * 0.5), (pad, pad, width - pad, height * 0.35), reserved)
            if box is not None:
                painter.cloud(box)
                if "clouds" not in drawn:
                    drawn.append("clouds")
        if rng.random() < 0.3:
            box = _place(rng, (min(shape) * 0.25, min(shape) * 0.12), (pad, pad, width - pad, height * 0.4), reserved)
            if box is not None:
                painter.birds(box)
                drawn.append("birds")
    ground_area_bottom = min(height - pad, ground_y + 2 * unit)
    # (what, its probability, its width over the page's short side, its height over its width, the highest its top
    # may stand over the page's height): each stands on the ground
    for kind, probability, widths, aspects, top in (("house", page_cfg.house_prob, (0.25, 0.4), (0.9, 1.2), 0.25),
                                                    ("tree", page_cfg.tree_prob, (0.2, 0.32), (1.3, 1.8), 0.2)):
        if rng.random() < probability:
            size = min(shape) * rng.uniform(*widths)
            box = _place(rng, (size, size * rng.uniform(*aspects)), (pad, height * top, width - pad, ground_area_bottom),
                         reserved)
            if box is not None:
                getattr(painter, kind)(box)
                drawn.append(kind)
    if rng.random() < page_cfg.text_prob:
        word = str(rng.choice(WORDS))
        letter = min(shape) * rng.uniform(0.04, 0.07)
        text_width = letter * 0.95 * len(word)
        box = _place(rng, (text_width, letter * 1.4), (pad, pad, width - pad, height - pad), reserved, tries=60)
        if box is not None:
            ink = painter.ink(str(rng.choice(["black", "blue", "red", "purple", "green"])), 0.8)
            write_word(canvas, word, box[:2] + [0, letter * 0.2], letter, ink, rng)
            drawn.append("text")
        if paper == "lined" and rng.random() < 0.5:
            pen = sample_ink(rng, str(rng.choice(["pen", "pencil"])), unit)
            line_height = height * 0.03
            for _ in range(int(rng.integers(1, 4))):
                box = _place(rng, (width * rng.uniform(0.3, 0.6), line_height * 1.3), (pad, pad, width - pad, height - pad), reserved)
                if box is not None:
                    cursive_line(canvas, np.array([box[0], box[3]]), box[2] - box[0], line_height * 0.7, pen, rng)
                    if "handwriting" not in drawn:
                        drawn.append("handwriting")
    return drawn


#: What :func:`_draw_objects` draws beside the figure, and each one's width over its height.
OBJECTS = {"ball": 1.0, "house": 0.95, "tree": 0.65, "animal": 1.5, "scribble": 1.0, "name": None}


def _draw_objects(canvas: InkCanvas, rng: np.random.Generator, config: SynthConfig, shape: tuple[int, int],
                  figure_boxes: list[np.ndarray], figure_height: float, medium: str) -> list[str]:
    """1-3 drawn things as large as the figure (0.5-1.1 of its height) beside it, clear of every figure, half the
    time in another medium (issue 20: a real upload's figure shares its sheet with balls, houses, pets, scribbles
    and names as large as it)."""
    height, width = shape
    pad = 0.02 * min(shape)
    reserved = [box + [-pad, -pad, pad, pad] for box in figure_boxes]
    painter = _ScenePainter(canvas, rng, medium if rng.random() < 0.5 else config.strokes.medium_weights.sample(rng),
                            shape)
    drawn = []
    for _ in range(int(rng.integers(1, 4))):
        kind = str(rng.choice(list(OBJECTS)))
        size = figure_height * rng.uniform(0.5, 1.1)
        if kind == "name":
            word = str(rng.choice(WORDS))
            letter = size * rng.uniform(0.18, 0.3)
            box = _place(rng, (letter * 0.95 * len(word), letter * 1.4), (pad, pad, width - pad, height - pad),
                         reserved, tries=40)
            if box is not None:
                ink = painter.ink(str(rng.choice(["black", "blue", "red", "purple", "green", "orange"])))
                write_word(canvas, word, box[:2] + [0, letter * 0.2], (box[3] - box[1]) / 1.4, ink, rng)
                drawn.append("object_name")
            continue
        box = _place(rng, (size * OBJECTS[kind], size), (pad, pad, width - pad, height - pad), reserved, tries=40)
        if box is not None:
            getattr(painter, kind)(box)
            drawn.append(f"object_{kind}")
    return drawn


def _erasing_and_smudges(rng: np.random.Generator, rgb: np.ndarray, figure_boxes: list[np.ndarray], unit: float,
                         eraser: bool, smudge: bool, grain: np.ndarray) -> None:
    """Ghosts of erased pencil lines near the figure and graphite smears (paper, Discussion: eraser marks)."""
    shape = rgb.shape[:2]
    ghost = InkCanvas(shape, unit)
    pencil = Ink("pencil", (0.35, 0.35, 0.38), 1.6 * unit, 0.9)
    box = figure_boxes[int(rng.integers(len(figure_boxes)))]
    size = max(box[2] - box[0], box[3] - box[1])
    if eraser:
        for _ in range(int(rng.integers(2, 7))):
            start = rng.uniform(box[:2], box[2:])
            angle = rng.uniform(0, 2 * np.pi)
            end = start + np.array([np.cos(angle), np.sin(angle)]) * size * rng.uniform(0.1, 0.35)
            if rng.random() < 0.4:
                r = size * rng.uniform(0.05, 0.12)
                path = ellipse_path(start, r, r * rng.uniform(0.8, 1.2), step_px=2.0)
            else:
                path = np.stack([start, end])
            ghost.draw_path(hand_path(path, rng, 1.5 * unit), Ink("pencil", pencil.color_rgb, pencil.width_px,
                                                                  rng.uniform(0.15, 0.35)), rng)
    if smudge:
        for _ in range(int(rng.integers(1, 3))):
            start = rng.uniform(box[:2] - size * 0.2, box[2:] + size * 0.2)
            end = start + rng.normal(0, size * 0.15, 2)
            ghost.draw_path(np.stack([start, end]), Ink("pencil", pencil.color_rgb, size * rng.uniform(0.04, 0.1),
                                                        rng.uniform(0.08, 0.18)), rng)
    ghost.blur(1.2 * unit)
    ghost.composite(rgb, grain)
    if eraser:
        # The rubbed patch itself: slightly greyer paper where the eraser went.
        center = rng.uniform(box[:2], box[2:])
        patch = np.zeros(shape, np.float32)
        axes = (int(size * rng.uniform(0.08, 0.2)), int(size * rng.uniform(0.05, 0.12)))
        cv2.ellipse(patch, (int(center[0]), int(center[1])), axes, rng.uniform(0, 180), 0, 360, 1.0, -1)
        patch = cv2.GaussianBlur(patch, (0, 0), 4 * unit)
        rgb *= 1.0 - patch[..., None] * rng.uniform(0.03, 0.07)
