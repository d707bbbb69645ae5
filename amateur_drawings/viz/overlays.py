"""Ground truth and predictions drawn on images, and captioned galleries of them (numpy + OpenCV only, no torch).

Images are RGB ``(H, W, 3)`` uint8 in and out. Figures are drawn as a translucent mask fill with an outline, the
box, and the COCO skeleton with the figure's left limbs blue, its right limbs red and the centre line green (the
figure's left faces the viewer, at the image's right). Line widths scale with the image, so draw at the size the
image will be looked at: :func:`render_dataset_gallery` shrinks each image to its tile first, then draws.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Mapping, Sequence

import cv2
import numpy as np

from amateur_drawings.coco.dataset import Annotation, CocoDataset
from amateur_drawings.coco.schema import KEYPOINT_NAMES, SKELETON
from amateur_drawings.datasets import load_dataset_image
from amateur_drawings.util.fileio import atomic_path

# RGB. Instance colours for masks and boxes; side colours for the skeleton.
INSTANCE_COLORS: tuple[tuple[int, int, int], ...] = (
    (156, 39, 176), (0, 150, 136), (255, 179, 0), (233, 30, 99), (63, 81, 181), (121, 85, 72), (0, 188, 212),
)
LEFT_COLOR = (30, 110, 255)
RIGHT_COLOR = (235, 40, 40)
CENTER_COLOR = (20, 170, 60)
_OUTLINE = (20, 20, 20)


def _side(name: str) -> int:
    return 1 if name.startswith("left_") else -1 if name.startswith("right_") else 0


def _pair_color(a: int, b: int) -> tuple[int, int, int]:
    sides = {_side(KEYPOINT_NAMES[a]), _side(KEYPOINT_NAMES[b])} - {0}
    if sides == {1}:
        return LEFT_COLOR
    if sides == {-1}:
        return RIGHT_COLOR
    return CENTER_COLOR


_JOINT_COLORS = tuple(
    LEFT_COLOR if _side(n) > 0 else RIGHT_COLOR if _side(n) < 0 else CENTER_COLOR for n in KEYPOINT_NAMES
)
_PAIR_COLORS = tuple(_pair_color(a, b) for a, b in SKELETON)


def _as_rgb(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"expected a uint8 image, got {image.dtype}")
    if image.ndim == 2:
        return np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an RGB (H, W, 3) image, got shape {image.shape}")
    return np.ascontiguousarray(image)


def draw_figures(
    image: np.ndarray,
    boxes_xyxy: np.ndarray | None = None,
    masks: np.ndarray | None = None,
    keypoints: np.ndarray | None = None,
    *,
    show_box: bool = True,
    show_mask: bool = True,
    show_skeleton: bool = True,
    keypoint_threshold: float = 0.0,
    mask_alpha: float = 0.4,
    line_px: int | None = None,
) -> np.ndarray:
    """A copy of ``image`` with figures given as arrays: boxes ``(N, 4)`` x0, y0, x1, y1; masks ``(N, H, W)``
    (bool or 0/1); keypoints ``(N, 17, 3)`` x, y and visibility or score (joints with a third value above
    ``keypoint_threshold`` are drawn, a limb when both ends are). ``line_px`` defaults to 2 px per 256 px of the
    image's longer side."""
    canvas = _as_rgb(image).copy()
    height, width = canvas.shape[:2]
    line_px = line_px or max(1, round(2 * max(height, width) / 256))
    if show_mask and masks is not None and len(masks):
        masks = np.asarray(masks).astype(bool)
        if masks.shape[1:] != (height, width):
            raise ValueError(f"masks have shape {masks.shape}, the image {(height, width)}")
        for index, mask in enumerate(masks):
            color = np.array(INSTANCE_COLORS[index % len(INSTANCE_COLORS)], dtype=np.float32)
            pixels = canvas[mask].astype(np.float32)
            canvas[mask] = np.round(pixels * (1.0 - mask_alpha) + color * mask_alpha).astype(np.uint8)
            contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(canvas, contours, -1, tuple(int(c) for c in color), max(1, line_px // 2), cv2.LINE_AA)
    if show_box and boxes_xyxy is not None:
        for index, (x0, y0, x1, y1) in enumerate(np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)):
            color = INSTANCE_COLORS[index % len(INSTANCE_COLORS)]
            # Box edges to the pixels just inside them.
            top_left = (int(round(x0)), int(round(y0)))
            bottom_right = (int(round(x1)) - 1, int(round(y1)) - 1)
            cv2.rectangle(canvas, top_left, bottom_right, color, line_px, cv2.LINE_AA)
    if show_skeleton and keypoints is not None:
        _draw_skeletons(canvas, np.asarray(keypoints, dtype=np.float64).reshape(-1, len(KEYPOINT_NAMES), 3),
                        keypoint_threshold, line_px)
    return canvas


def _draw_skeletons(canvas: np.ndarray, keypoints: np.ndarray, threshold: float, line_px: int) -> None:
    shift = 4  # cv2 draws at sub-pixel positions in fixed point with this many fractional bits
    scale = 1 << shift
    for figure in keypoints:
        shown = figure[:, 2] > threshold
        if not shown.any():
            continue
        # Thinner limbs and smaller joints on small figures, so their skeleton stays readable.
        extent = float(np.ptp(figure[shown, :2], axis=0).max())
        width = int(np.clip(round(extent / 50), 1, line_px))
        radius = int(np.clip(round(extent / 35), 1, max(2, round(1.5 * line_px))))
        points = [(int(round(x * scale)), int(round(y * scale))) for x, y in figure[:, :2]]
        # Limbs on a dark underlay so they read on white paper and on coloured ink alike.
        for (a, b), color in zip(SKELETON, _PAIR_COLORS):
            if shown[a] and shown[b]:
                cv2.line(canvas, points[a], points[b], _OUTLINE, width + 2, cv2.LINE_AA, shift)
                cv2.line(canvas, points[a], points[b], color, width, cv2.LINE_AA, shift)
        for index in np.flatnonzero(shown):
            cv2.circle(canvas, points[index], (radius + 1) * scale, _OUTLINE, -1, cv2.LINE_AA, shift)
            cv2.circle(canvas, points[index], radius * scale, _JOINT_COLORS[index], -1, cv2.LINE_AA, shift)


def annotations_to_arrays(annotations: Sequence[Annotation], height: int, width: int) -> dict[str, np.ndarray]:
    """``boxes_xyxy (N, 4)``, ``masks (N, H, W)`` bool and ``keypoints (N, 17, 3)`` (zeros where absent)."""
    count = len(annotations)
    keypoints = np.zeros((count, len(KEYPOINT_NAMES), 3))
    for index, annotation in enumerate(annotations):
        if annotation.keypoints is not None:
            keypoints[index] = annotation.keypoints
    return {
        "boxes_xyxy": np.array([a.bbox_xyxy for a in annotations]).reshape(count, 4),
        "masks": np.array([a.mask(height, width) for a in annotations], dtype=bool).reshape(count, height, width),
        "keypoints": keypoints,
    }


def draw_annotations(
    image: np.ndarray,
    annotations: Sequence[Annotation] | Mapping[str, np.ndarray],
    show_box: bool = True,
    show_mask: bool = True,
    show_skeleton: bool = True,
    **style,
) -> np.ndarray:
    """A copy of ``image`` with ``annotations`` drawn: :class:`Annotation` records, or a mapping of the arrays
    :func:`draw_figures` takes (``boxes_xyxy``, ``masks``, ``keypoints``; predictions, say). ``style`` goes to
    :func:`draw_figures`."""
    image = _as_rgb(image)
    arrays = (
        dict(annotations) if isinstance(annotations, Mapping)
        else annotations_to_arrays(annotations, *image.shape[:2])
    )
    return draw_figures(image, **arrays, show_box=show_box, show_mask=show_mask, show_skeleton=show_skeleton, **style)


# --- galleries -------------------------------------------------------------------------------------------------
_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _wrap(text: str, width_px: int, font_scale: float) -> list[str]:
    """Greedy word wrap to ``width_px``; words longer than a line are cut. cv2 draws ASCII only."""
    lines = []
    for paragraph in text.encode("ascii", "replace").decode("ascii").split("\n"):
        line = ""
        for word in paragraph.split(" "):
            candidate = f"{line} {word}" if line else word
            if cv2.getTextSize(candidate, _FONT, font_scale, 1)[0][0] <= width_px or not line:
                line = candidate
            else:
                lines.append(line)
                line = word
            while cv2.getTextSize(line, _FONT, font_scale, 1)[0][0] > width_px and len(line) > 1:
                cut = len(line) - 1
                while cut > 1 and cv2.getTextSize(line[:cut], _FONT, font_scale, 1)[0][0] > width_px:
                    cut -= 1
                lines.append(line[:cut])
                line = line[cut:]
        lines.append(line)
    return lines


def _fit(tile: np.ndarray, size: int, background: tuple[int, int, int]) -> np.ndarray:
    """``tile`` scaled to fit a ``size`` square, aspect kept, centred on ``background``."""
    tile = _as_rgb(tile)
    height, width = tile.shape[:2]
    factor = size / max(height, width)
    if factor != 1.0:
        new_size = (max(1, round(width * factor)), max(1, round(height * factor)))
        tile = cv2.resize(tile, new_size, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)
    out = np.empty((size, size, 3), dtype=np.uint8)
    out[:] = background
    top, left = (size - tile.shape[0]) // 2, (size - tile.shape[1]) // 2
    out[top:top + tile.shape[0], left:left + tile.shape[1]] = tile
    return out


def make_gallery(
    tiles: Sequence[np.ndarray],
    captions: Sequence[str],
    columns: int = 4,
    tile_size: int = 256,
    gap_px: int = 6,
    max_caption_lines: int = 4,
) -> np.ndarray:
    """The tiles on a grid, each fitted into a ``tile_size`` square above its caption (word-wrapped, ``\\n``
    breaks lines, at most ``max_caption_lines``).

    Size: ``min(columns, len(tiles))`` columns and ``ceil(len / columns)`` rows of ``tile_size`` x
    ``tile_size + caption height`` cells, with ``gap_px`` between and around them; the caption height fits the
    longest caption's lines.
    """
    if not tiles:
        raise ValueError("make_gallery: no tiles")
    if len(captions) != len(tiles):
        raise ValueError(f"make_gallery: {len(tiles)} tiles but {len(captions)} captions")
    if columns < 1 or tile_size < 16:
        raise ValueError(f"make_gallery: need columns >= 1 and tile_size >= 16, got {columns} and {tile_size}")
    columns = min(columns, len(tiles))
    rows = math.ceil(len(tiles) / columns)
    font_scale = 0.45 * max(1.0, tile_size / 256)
    (_, text_h), baseline = cv2.getTextSize("Ag", _FONT, font_scale, 1)
    line_h = text_h + baseline + 4
    margin = 4
    wrapped = []
    for caption in captions:
        lines = _wrap(caption, tile_size - 2 * margin, font_scale)
        if len(lines) > max_caption_lines:
            lines = lines[:max_caption_lines]
            lines[-1] = lines[-1][: max(1, len(lines[-1]) - 3)] + "..."
        wrapped.append(lines)
    caption_h = max(len(lines) for lines in wrapped) * line_h + 2 * margin
    cell_h = tile_size + caption_h
    gallery = np.full(
        (rows * cell_h + (rows + 1) * gap_px, columns * tile_size + (columns + 1) * gap_px, 3), 90, dtype=np.uint8
    )
    for index, (tile, lines) in enumerate(zip(tiles, wrapped)):
        row, column = divmod(index, columns)
        top = gap_px + row * (cell_h + gap_px)
        left = gap_px + column * (tile_size + gap_px)
        gallery[top:top + tile_size, left:left + tile_size] = _fit(tile, tile_size, (205, 205, 205))
        gallery[top + tile_size:top + cell_h, left:left + tile_size] = 255
        for number, line in enumerate(lines):
            origin = (left + margin, top + tile_size + margin + number * line_h + text_h + 2)
            cv2.putText(gallery, line, origin, _FONT, font_scale, (0, 0, 0), 1, cv2.LINE_AA)
    return gallery


def save_png(path: str | os.PathLike, image: np.ndarray) -> Path:
    """Write an RGB (or greyscale) uint8 image as PNG, atomically; returns the path."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"{path}: expected a uint8 image, got {image.dtype}")
    pixels = image[:, :, ::-1] if image.ndim == 3 else image
    with atomic_path(path, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(pixels)):
            raise OSError(f"{path}: OpenCV could not write the PNG")
    return Path(path)


# --- the `data show` gallery -----------------------------------------------------------------------------------
def image_caption(image_id: int, num_figures: int, attributes: dict) -> str:
    """Gallery caption lines: id and figure count; schema/style; medium, paper, scene, framing; failure modes."""
    lines = [f"id {image_id}  ({num_figures} figure{'s' if num_figures != 1 else ''})"]
    kind = "/".join(str(attributes[key]) for key in ("schema", "style") if attributes.get(key) is not None)
    if kind:
        lines.append(kind)
    shown = [
        str(attributes[key]) for key in ("medium", "paper", "scene", "framing")
        if isinstance(attributes.get(key), (str, int, float)) and not isinstance(attributes.get(key), bool)
    ]
    if shown:
        lines.append(", ".join(shown))
    failures = attributes.get("failure_modes")
    if isinstance(failures, dict):
        flagged = [name for name, value in failures.items() if value is True]
        if flagged:
            lines.append("! " + ", ".join(flagged))
    return "\n".join(lines)


def render_tile(dataset: CocoDataset, images_dir: str | os.PathLike, image_id: int, tile_size: int = 256) -> np.ndarray:
    """Image ``image_id`` shrunk to fit ``tile_size``, with its ground truth drawn at that size."""
    image = load_dataset_image(dataset, images_dir, image_id)
    height, width = image.shape[:2]
    factor = min(1.0, tile_size / max(height, width))
    annotations = dataset.annotations_for(image_id)
    arrays = annotations_to_arrays(annotations, height, width)
    if factor < 1.0:
        size = (max(1, round(width * factor)), max(1, round(height * factor)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        arrays["masks"] = np.array(
            [cv2.resize(m.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) for m in arrays["masks"]],
            dtype=bool,
        ).reshape(len(annotations), size[1], size[0])
        arrays["boxes_xyxy"] = arrays["boxes_xyxy"] * factor
        # Keypoints are pixel indices (pixel i centred on i); boxes are edges.
        arrays["keypoints"][:, :, :2] = (arrays["keypoints"][:, :, :2] + 0.5) * factor - 0.5
    return draw_figures(image, **arrays)


def render_dataset_gallery(
    dataset: CocoDataset,
    images_dir: str | os.PathLike,
    out_png: str | os.PathLike,
    num: int = 16,
    seed: int = 0,
    columns: int = 4,
    tile_size: int = 256,
    image_ids: Sequence[int] | None = None,
) -> Path:
    """A PNG gallery of ``num`` images drawn at random (``seed``; in dataset order) from ``image_ids`` (default:
    all), with their ground truth overlaid and a caption of the id, the figure count and the image's synthetic
    ``attributes`` when present (schema/style, medium, paper, scene, framing, failure modes). Returns ``out_png``.
    Raises :class:`ImageLoadError` naming the file and image id of an image that cannot be read."""
    ids = dataset.image_ids if image_ids is None else [int(i) for i in image_ids]
    if not ids:
        raise ValueError(f"{dataset.source}: no images to show")
    if num < len(ids):
        positions = np.sort(np.random.default_rng(seed).choice(len(ids), size=num, replace=False))
        ids = [ids[p] for p in positions]
    tiles, captions = [], []
    for image_id in ids:
        tiles.append(render_tile(dataset, images_dir, image_id, tile_size))
        record = dataset.image(image_id)
        captions.append(image_caption(image_id, len(dataset.annotation_rows(image_id)), record.attributes))
    return save_png(out_png, make_gallery(tiles, captions, columns=columns, tile_size=tile_size))
