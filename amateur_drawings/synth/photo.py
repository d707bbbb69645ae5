"""Photographing the page with a phone: framing, perspective and rotation (one homography), the table
around the sheet, uneven light and colour casts, a hard shadow of the phone or a hand, blur and noise.

Only the homography moves pixels; the ground truth goes through the same homography (masks are warped as
rasters, keypoints as points), so it stays exact in the final frame. The later nuisances change colours only.
"""

from __future__ import annotations

import cv2
import numpy as np

from amateur_drawings.synth.config import PhotoConfig

_WOODS = [(0.72, 0.53, 0.35), (0.55, 0.36, 0.22), (0.38, 0.25, 0.16), (0.8, 0.68, 0.52), (0.6, 0.55, 0.5)]
_SOLIDS = [(0.92, 0.92, 0.9), (0.75, 0.75, 0.75), (0.25, 0.25, 0.27), (0.12, 0.12, 0.13), (0.85, 0.78, 0.65),
           (0.55, 0.62, 0.7), (0.3, 0.45, 0.35), (0.8, 0.35, 0.3)]


def _low_frequency(rng: np.random.Generator, size: tuple[int, int], cells: tuple[int, int]) -> np.ndarray:
    small = rng.standard_normal(cells).astype(np.float32)
    return cv2.resize(small, size, interpolation=cv2.INTER_CUBIC)


def output_size(rng: np.random.Generator, config: PhotoConfig, portrait: bool) -> tuple[int, int]:
    """(width, height) of the photo: the configured long side and one of the configured aspect ratios."""
    aspect = float(config.aspect_ratios[int(rng.integers(len(config.aspect_ratios)))])
    long_side = config.image_long_side_px
    short_side = int(round(long_side / aspect))
    return (short_side, long_side) if portrait else (long_side, short_side)


def choose_homography(rng: np.random.Generator, config: PhotoConfig, page_size: tuple[int, int],
                      out_size: tuple[int, int], framing: str, figure_box: np.ndarray) -> tuple[np.ndarray, dict]:
    """Homography from page pixels to photo pixels, keeping ``figure_box`` ``[x0, y0, x1, y1]`` in the frame."""
    page_w, page_h = page_size
    out_w, out_h = out_size
    src = np.array([[0, 0], [page_w, 0], [page_w, page_h], [0, page_h]], dtype=np.float64)
    rotation = rng.random() < config.rotation_prob
    angle = float(np.clip(rng.normal(0, config.max_rotation_deg / 2), -config.max_rotation_deg,
                          config.max_rotation_deg)) if rotation else 0.0
    quarter = rng.random() < config.rotation_90_prob
    if quarter:
        angle += float(rng.choice([90.0, -90.0, 180.0]))
    theta = np.deg2rad(angle)
    c, s = np.cos(theta), np.sin(theta)
    rotate = np.array([[c, -s], [s, c]])

    def rotated_size(w: float, h: float) -> tuple[float, float]:
        return abs(c) * w + abs(s) * h, abs(s) * w + abs(c) * h

    fig_w, fig_h = figure_box[2] - figure_box[0], figure_box[3] - figure_box[1]
    if framing in ("whole_page", "card_on_desk"):
        rw, rh = rotated_size(page_w, page_h)
        low, high = (0.72, 0.93) if framing == "whole_page" else (0.45, 0.8)
        scale = min(out_w / rw, out_h / rh) * rng.uniform(low, high)
        anchor = np.array([page_w / 2, page_h / 2])
    elif framing == "page_fills_frame":
        rw, rh = rotated_size(page_w, page_h)
        # From just over the frame to a little under it: a strip of table or floor at one edge.
        scale = max(out_w / rw, out_h / rh) * rng.uniform(0.93, 1.12)
        anchor = np.array([page_w / 2, page_h / 2]) + rng.normal(0, 0.03, 2) * [page_w, page_h]
    else:
        rw, rh = rotated_size(fig_w, fig_h)
        scale = min(out_w / rw, out_h / rh) * rng.uniform(0.55, 0.85)
        anchor = (figure_box[:2] + figure_box[2:]) / 2
    target = np.array([out_w / 2, out_h / 2]) + rng.normal(0, 0.03, 2) * [out_w, out_h]
    dst = target + scale * (src - anchor) @ rotate.T
    perspective = rng.random() < config.perspective_prob
    if perspective:
        size = scale * max(page_w, page_h)
        strength = config.perspective_strength * rng.uniform(0.3, 1.0)
        # Keystone: the edge farther from the camera shrinks towards its middle...
        edge = int(rng.integers(4))
        a, b = edge, (edge + 1) % 4
        middle = (dst[a] + dst[b]) / 2
        shrink = strength * rng.uniform(0.5, 1.0)
        dst[a] += (middle - dst[a]) * shrink
        dst[b] += (middle - dst[b]) * shrink
        # ...and the phone is never held quite square.
        dst += rng.normal(0, strength * 0.25, dst.shape) * size
    homography = cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32)).astype(np.float64)

    # Keep the figure(s) inside the frame with a small margin: shrink about the frame centre, then shift.
    margin = 0.02 * min(out_w, out_h)
    corners = np.array([[figure_box[0], figure_box[1]], [figure_box[2], figure_box[1]],
                        [figure_box[2], figure_box[3]], [figure_box[0], figure_box[3]]], dtype=np.float64)
    for _ in range(4):
        mapped = cv2.perspectiveTransform(corners.reshape(-1, 1, 2), homography).reshape(-1, 2)
        low, high = mapped.min(0), mapped.max(0)
        extent = high - low
        room = np.array([out_w, out_h]) - 2 * margin
        factor = min(1.0, float(np.min(room / np.maximum(extent, 1e-6))))
        center = (low + high) / 2 * factor + (1 - factor) * np.array([out_w / 2, out_h / 2])
        low2 = center - extent * factor / 2
        high2 = center + extent * factor / 2
        shift = np.maximum(0, margin - low2) - np.maximum(0, high2 - (np.array([out_w, out_h]) - margin))
        if factor >= 0.999 and not shift.any():
            break
        frame_center = np.array([out_w / 2, out_h / 2])
        adjust = np.array([[factor, 0, (1 - factor) * frame_center[0] + shift[0]],
                           [0, factor, (1 - factor) * frame_center[1] + shift[1]], [0, 0, 1]])
        homography = adjust @ homography
    attributes = {"perspective": perspective, "rotation": rotation, "rotation_90": quarter,
                  "rotation_deg": round(angle, 2), "framing": framing}
    return homography, attributes


def table_texture(rng: np.random.Generator, kind: str, size: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) float32 wood or plain table top."""
    width, height = size
    if kind == "wood":
        full_size = size
        width, height = size = (max(2, width // 2), max(2, height // 2))
        base = np.array(_WOODS[int(rng.integers(len(_WOODS)))], dtype=np.float32) * rng.uniform(0.9, 1.1)
        theta = rng.choice([0.0, np.pi / 2]) + rng.normal(0, 0.08)
        ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
        straight = -xs * np.sin(theta) + ys * np.cos(theta)
        across = straight + _low_frequency(rng, size, (4, 4)) * rng.uniform(2, 6)
        length = int(np.hypot(width, height) * 2 + 64)
        fine = np.convolve(rng.standard_normal(length), np.ones(3) / 3, "same")
        coarse = np.convolve(rng.standard_normal(length), np.ones(25) / 25, "same") * 4
        profile = (fine * 0.4 + coarse).astype(np.float32)
        index = np.clip(across + length / 2, 0, length - 1).astype(np.int64)
        value = profile[index]
        plank = height * rng.uniform(0.2, 0.5)
        offset = np.mod(straight + rng.uniform(0, plank), plank)
        seam = np.exp(-(np.minimum(offset, plank - offset) / 0.6) ** 2)  # planks are straight; anti-aliased
        shade = 0.86 + 0.1 * np.tanh(value) - 0.3 * seam
        shade = cv2.resize(shade.astype(np.float32), full_size, interpolation=cv2.INTER_LINEAR)
        return np.clip(base[None, None, :] * shade[..., None], 0, 1).astype(np.float32)
    if kind == "white":  # a white or near-white desk: a few grey levels from the sheet (issue 20)
        base = np.full(3, rng.uniform(0.86, 0.97), np.float32) + rng.normal(0, 0.012, 3).astype(np.float32)
    else:
        base = np.array(_SOLIDS[int(rng.integers(len(_SOLIDS)))], dtype=np.float32)
    variation = 1.0 + _low_frequency(rng, size, (6, 6)) * 0.03
    return np.clip(base[None, None, :] * variation[..., None], 0, 1).astype(np.float32)


def _hard_shadow(rng: np.random.Generator, size: tuple[int, int]) -> np.ndarray:
    """A phone, a hand or an arm coming in from one edge: float32 (H, W) in [0, 1]."""
    width, height = size
    mask = np.zeros((height, width), np.uint8)
    edge = int(rng.integers(4))
    along = rng.uniform(0.2, 0.8)
    entry = [np.array([along * width, 0]), np.array([width, along * height]),
             np.array([along * width, height]), np.array([0, along * height])][edge]
    inward = [np.array([0, 1]), np.array([-1, 0]), np.array([0, -1]), np.array([1, 0])][edge]
    inward = inward + rng.normal(0, 0.3, 2)
    inward /= np.hypot(*inward)
    side = np.array([-inward[1], inward[0]])
    depth = rng.uniform(0.25, 0.6) * min(width, height)
    kind = str(rng.choice(["phone", "hand", "arm"]))
    if kind == "phone":
        half = rng.uniform(0.12, 0.22) * min(width, height)
        tip = entry + inward * depth
        corners = [entry - side * half - inward * depth, tip - side * half, tip + side * half, entry + side * half - inward * depth]
        cv2.fillConvexPoly(mask, np.round(np.array(corners)).astype(np.int32), 1, cv2.LINE_AA)
    else:
        thickness = rng.uniform(0.12, 0.25) * min(width, height) * (1.2 if kind == "arm" else 0.9)
        tip = entry + inward * depth
        cv2.line(mask, tuple(int(v) for v in entry - inward * depth), tuple(int(v) for v in tip), 1, int(thickness))
        if kind == "hand":
            for offset in np.linspace(-0.4, 0.4, 4):
                start = tip + side * offset * thickness
                end = start + (inward + side * offset * 0.3) * thickness * rng.uniform(0.6, 1.0)
                cv2.line(mask, tuple(int(v) for v in start), tuple(int(v) for v in end), 1, max(2, int(thickness * 0.18)))
        else:
            cv2.circle(mask, tuple(int(v) for v in tip), int(thickness * 0.6), 1, -1)
    softness = rng.uniform(1.0, 4.0) * min(width, height) / 512
    return cv2.GaussianBlur(mask.astype(np.float32), (0, 0), softness)


def photograph(rng: np.random.Generator, config: PhotoConfig, page_rgb: np.ndarray, homography: np.ndarray,
               out_size: tuple[int, int], table_kind: str | None = None) -> tuple[np.ndarray, dict]:
    """The photo of ``page_rgb`` (float32, page pixels) as float32 ``(H, W, 3)`` in [0, 1], and its nuisances;
    ``table_kind`` overrides the table drawn from ``config.table_weights`` (a card always lies on a white desk)."""
    width, height = out_size
    sampled = config.table_weights.sample(rng)
    table_kind = table_kind or sampled
    warped = cv2.warpPerspective(page_rgb, homography, out_size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                 borderValue=0)
    # The sheet's coverage of each photo pixel: its warped outline, anti-aliased (cheaper than warping a channel).
    page_h, page_w = page_rgb.shape[:2]
    corners = cv2.perspectiveTransform(np.array([[[0, 0]], [[page_w, 0]], [[page_w, page_h]], [[0, page_h]]],
                                                np.float64), homography).reshape(-1, 2)
    coverage = np.zeros((height, width), np.uint8)
    cv2.fillConvexPoly(coverage, np.round((corners - 0.5) * 16).astype(np.int32), 255, cv2.LINE_AA, 4)
    alpha = (coverage.astype(np.float32) * np.float32(1 / 255))[..., None]
    table_visible = bool(coverage.min() < 128)
    if table_visible:
        table = table_texture(rng, table_kind, out_size)
        # The sheet lifts a little off the table: a soft shadow along its edges.
        offset = rng.normal(0, 2.0, 2) * width / 512
        shift = np.float32([[1, 0, offset[0]], [0, 1, offset[1]]])
        shadow = cv2.warpAffine(alpha[..., 0], shift, out_size)
        shadow = cv2.GaussianBlur(shadow, (0, 0), rng.uniform(2, 6) * width / 512)
        table *= 1.0 - rng.uniform(0.15, 0.4) * shadow[..., None]
        image = table * (1.0 - alpha) + warped * alpha
    else:
        image = warped
        table_kind = None
    nuisances = {"table": table_visible}

    uneven = rng.random() < config.uneven_lighting_prob
    exposure = rng.uniform(0.82, 0.98)
    if uneven:
        # Light varies slowly: compute it on a coarse grid and upsample.
        grid = (max(2, height // 16), max(2, width // 16))
        ys, xs = np.mgrid[0:grid[0], 0:grid[1]].astype(np.float32)
        ys, xs = ys / (grid[0] - 1) - 0.5, xs / (grid[1] - 1) - 0.5
        direction = rng.normal(0, 1, 2)
        direction /= np.hypot(*direction)
        coarse = exposure * (1.0 + rng.uniform(0.1, 0.35) * (xs * direction[0] + ys * direction[1])
                             - rng.uniform(0.0, 0.5) * (xs ** 2 + ys ** 2)
                             + cv2.resize(rng.standard_normal((3, 3)).astype(np.float32), grid[::-1],
                                          interpolation=cv2.INTER_CUBIC) * 0.04)
        gain = cv2.resize(coarse.astype(np.float32), out_size, interpolation=cv2.INTER_LINEAR)
    else:
        gain = np.full((height, width), exposure, np.float32)
    nuisances["uneven_lighting"] = uneven
    cast = rng.random() < config.color_cast_prob
    tint = np.ones(3, np.float32)
    if cast:
        # Warm bulb, cool daylight, greenish fluorescent tube, slightly pink phone white balance.
        tint = np.array([[1.0, 0.96, 0.87], [0.92, 0.97, 1.03], [0.97, 1.0, 0.93], [1.02, 0.98, 0.95]][int(rng.integers(4))],
                        np.float32) * rng.uniform(0.97, 1.03, 3).astype(np.float32)
    nuisances["color_cast"] = cast
    image *= gain[..., None] * tint[None, None, :]
    shadow = rng.random() < config.shadow_prob
    if shadow:
        darkness = rng.uniform(0.3, 0.55)
        shade = _hard_shadow(rng, out_size)
        shadow_color = np.array([0.92, 0.96, 1.05], np.float32)
        image *= 1.0 - shade[..., None] * darkness * (2.0 - shadow_color)
    nuisances["shadow"] = shadow
    blur = rng.random() < config.blur_prob
    if blur:
        scale = width / 512
        if rng.random() < config.motion_blur_share:
            length = int(rng.integers(3, 8))
            kernel = np.zeros((length, length), np.float32)
            kernel[length // 2, :] = 1.0 / length
            rotation = cv2.getRotationMatrix2D(((length - 1) / 2, (length - 1) / 2), rng.uniform(0, 180), 1.0)
            kernel = cv2.warpAffine(kernel, rotation, (length, length))
            image = cv2.filter2D(image, -1, kernel / max(kernel.sum(), 1e-6))
        else:
            image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.6, 1.6) * max(scale, 0.5))
    elif rng.random() < config.sharpen_prob:
        # Phones sharpen: a mild unsharp mask.
        soft = cv2.GaussianBlur(image, (0, 0), 1.2)
        image = cv2.addWeighted(image, 1.4, soft, -0.4, 0)
    nuisances["blur"] = blur
    noise = rng.random() < config.noise_prob
    if noise:
        sigma = rng.uniform(0.008, 0.03)
        # Uniform noise of the same standard deviation: a third of the cost of normal draws, and looks alike.
        image += (rng.random(image.shape, dtype=np.float32) - 0.5) * np.float32(sigma * 3.46)
        chroma = cv2.resize(rng.random((height // 4, width // 4, 3), dtype=np.float32) - 0.5, out_size)
        image += chroma * np.float32(sigma * 2.0)
    nuisances["noise"] = noise
    np.clip(image, 0.0, 1.0, out=image)
    return image, {"nuisances": nuisances, "table": table_kind}
