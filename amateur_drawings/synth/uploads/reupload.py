"""Re-uploads of a drawing (:data:`DUPLICATE_TRANSFORMS`): JPEG re-compression, a resize, a rotation, other light,
a crop, a second photo of the sheet, a photo of a screen showing it and the file turned by a right angle (a phone
saving a sideways photo upright, or not: :data:`RIGHT_ANGLE_TRANSFORMS`, off in the stream's default mix). Each returns the new image and the
``(3, 3)`` homography from the old image's pixels to the new one's (so the figure's box can follow)."""

from __future__ import annotations

import cv2
import numpy as np

from amateur_drawings.images.jpeg import jpeg_round_trip

RIGHT_ANGLE_TRANSFORMS = ("rotate_90", "rotate_180", "rotate_270")
DUPLICATE_TRANSFORMS = ("exact", "jpeg", "resize", "rotate", "light", "crop", "rephotograph", "screen_photo",
                        *RIGHT_ANGLE_TRANSFORMS)


def _relight(rng: np.random.Generator, image: np.ndarray, strength: float) -> np.ndarray:
    """Other light: gamma, gain, a colour cast and a left-right gradient."""
    light = image.astype(np.float32) / 255.0
    light = light ** rng.uniform(1 - 0.3 * strength, 1 + 0.3 * strength)
    light *= rng.uniform(1 - 0.2 * strength, 1 + 0.1 * strength) * rng.uniform(1 - 0.08 * strength,
                                                                               1 + 0.08 * strength, 3)
    gradient = np.linspace(1 - 0.15 * strength * rng.random(), 1.0, light.shape[1], dtype=np.float32)
    light *= gradient[None, :, None] if rng.random() < 0.5 else gradient[::-1][None, :, None]
    return np.clip(light * 255, 0, 255).astype(np.uint8)


def rephotograph(rng: np.random.Generator, image: np.ndarray, strength: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The same drawing photographed again: perspective, light (gain, gamma, colour cast, gradient), crop, JPEG.

    ``strength`` scales every nuisance (1.0 is a casual second photo of the same sheet). Returns the new image
    and the ``(3, 3)`` homography from the old image's pixels to the new one's.
    """
    height, width = image.shape[:2]
    corners = np.float32([[0, 0], [width, 0], [width, height], [0, height]])
    jitter = rng.uniform(-0.06, 0.06, (4, 2)) * strength * np.array([width, height])
    warp = cv2.getPerspectiveTransform(corners, (corners + jitter).astype(np.float32))
    out = cv2.warpPerspective(image, warp, (width, height), borderMode=cv2.BORDER_REPLICATE)
    crop = rng.uniform(0, 0.08 * strength, 4)
    x0, x1 = int(crop[0] * width), int(width - crop[1] * width)
    y0, y1 = int(crop[2] * height), int(height - crop[3] * height)
    out = out[y0:y1, x0:x1]
    scale = rng.uniform(0.8, 1.2)
    crop_h, crop_w = out.shape[:2]
    new_w, new_h = max(16, int(crop_w * scale)), max(16, int(crop_h * scale))
    out = cv2.resize(out, (new_w, new_h), interpolation=cv2.INTER_AREA)
    homography = np.diag([new_w / crop_w, new_h / crop_h, 1.0]) @ np.array(
        [[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], np.float64) @ warp
    out = _relight(rng, out, strength)
    return jpeg_round_trip(out, int(rng.integers(40, 86))), homography


def rotate(rng: np.random.Generator, image: np.ndarray, max_deg: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Turned by 2 to ``max_deg`` degrees either way about the centre (a phone held askew), same frame size; the
    corners show the replicated border."""
    height, width = image.shape[:2]
    angle = float(rng.uniform(2, max_deg)) * (1 if rng.random() < 0.5 else -1)
    affine = cv2.getRotationMatrix2D((width / 2, height / 2), angle, 1.0)
    out = cv2.warpAffine(image, affine, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return jpeg_round_trip(out, int(rng.integers(70, 95))), np.vstack([affine, [0, 0, 1]])


def rotate_right_angle(rng: np.random.Generator, image: np.ndarray, quarter_turns: int) -> tuple[np.ndarray, np.ndarray]:
    """Turned by ``quarter_turns`` x 90 degrees counter-clockwise (``np.rot90``: no pixel lost or invented) and
    saved again as a JPEG by the phone that turned it."""
    height, width = image.shape[:2]
    homography = np.eye(3)
    for turn in range(quarter_turns % 4):  # one quarter turn: (x, y) -> (y, w - x), w the width before it
        turn_width = width if turn % 2 == 0 else height
        homography = np.array([[0, 1, 0], [-1, 0, turn_width], [0, 0, 1]], np.float64) @ homography
    out = np.ascontiguousarray(np.rot90(image, quarter_turns))
    return jpeg_round_trip(out, int(rng.integers(70, 95))), homography


def crop(rng: np.random.Generator, image: np.ndarray, max_fraction: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Cropped by up to ``max_fraction`` of the side on each side."""
    height, width = image.shape[:2]
    cut = rng.uniform(0, max_fraction, 4)
    x0, x1 = int(cut[0] * width), width - int(cut[1] * width)
    y0, y1 = int(cut[2] * height), height - int(cut[3] * height)
    return image[y0:y1, x0:x1].copy(), np.array([[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], np.float64)


def resize(rng: np.random.Generator, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scaled by 0.5 to 1.6 (a thumbnail, an upscaled copy) and re-compressed."""
    height, width = image.shape[:2]
    scale = float(rng.choice([rng.uniform(0.5, 0.85), rng.uniform(1.2, 1.6)]))
    new_w, new_h = max(16, int(round(width * scale))), max(16, int(round(height * scale)))
    out = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_CUBIC)
    return jpeg_round_trip(out, int(rng.integers(60, 92))), np.diag([new_w / width, new_h / height, 1.0])


def photograph_screen(rng: np.random.Generator, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A photo of a screen showing the image: the screen's sub-pixel grid photographed at an angle (moire, from
    sampling the grid, plus interference fringes), a dark bezel, perspective, glare, blur, a cool colour cast,
    noise and JPEG."""
    height, width = image.shape[:2]
    grid = 3
    screen = cv2.resize(image, (width * grid, height * grid), interpolation=cv2.INTER_NEAREST).astype(np.float32)
    subpixel = np.full((grid, 3), float(rng.uniform(0.6, 0.8)), np.float32)
    subpixel[np.arange(3), np.arange(3)] = 1.0  # R, G, B stripes
    screen *= np.tile(subpixel, (width, 1))[None, :, :]  # R, G, B column stripes, one triple per pixel
    screen *= np.tile(np.array([1.0, 1.0, 0.8], np.float32), height)[:, None, None]  # dark rows between pixels
    screen *= 1.3
    out_w, out_h = width, height
    inset = rng.uniform(0.02, 0.08, (4, 2)) * np.array([out_w, out_h])
    target = np.float32([[inset[0, 0], inset[0, 1]], [out_w - inset[1, 0], inset[1, 1]],
                         [out_w - inset[2, 0], out_h - inset[2, 1]], [inset[3, 0], out_h - inset[3, 1]]])
    source = np.float32([[0, 0], [width * grid, 0], [width * grid, height * grid], [0, height * grid]])
    warp = cv2.getPerspectiveTransform(source, target)
    bezel = float(rng.uniform(10, 45))
    out = cv2.warpPerspective(screen, warp, (out_w, out_h), flags=cv2.INTER_LINEAR, borderValue=(bezel,) * 3)
    ys, xs = np.mgrid[0:out_h, 0:out_w].astype(np.float32)
    angle, period = rng.uniform(0, np.pi), rng.uniform(3, 9)
    fringes = 1 + rng.uniform(0.04, 0.12) * np.sin((xs * np.cos(angle) + ys * np.sin(angle)) * 2 * np.pi / period
                                                   + 0.02 * xs * np.sin(angle))
    out *= fringes[..., None]
    gx, gy = rng.uniform(0.2, 0.8) * out_w, rng.uniform(0.2, 0.8) * out_h
    sigma = rng.uniform(0.1, 0.3) * max(out_w, out_h)
    out += rng.uniform(25, 80) * np.exp(-((xs - gx) ** 2 + (ys - gy) ** 2) / (2 * sigma ** 2))[..., None]  # glare
    out *= np.array([rng.uniform(0.85, 0.95), rng.uniform(0.95, 1.0), 1.0], np.float32)  # a cool screen
    out = cv2.GaussianBlur(out, (0, 0), rng.uniform(0.4, 1.2))
    out = np.clip(out + rng.normal(0, rng.uniform(2, 6), out.shape), 0, 255).astype(np.uint8)
    homography = warp @ np.diag([grid, grid, 1.0])
    return jpeg_round_trip(out, int(rng.integers(50, 86))), homography


def reupload(rng: np.random.Generator, image: np.ndarray, transform: str) -> tuple[np.ndarray, np.ndarray]:
    """``image`` re-uploaded by ``transform`` (one of :data:`DUPLICATE_TRANSFORMS` except ``exact``, which
    :func:`amateur_drawings.synth.uploads.stream.render_record` writes as the original's bytes) and the homography from its pixels to the new ones."""
    if transform == "jpeg":
        return jpeg_round_trip(image, int(rng.integers(20, 60))), np.eye(3)
    if transform == "light":
        return jpeg_round_trip(_relight(rng, image, 1.5), int(rng.integers(70, 95))), np.eye(3)
    functions = {"resize": resize, "rotate": rotate, "crop": crop, "rephotograph": rephotograph,
                 "screen_photo": photograph_screen}
    if transform in RIGHT_ANGLE_TRANSFORMS:
        return rotate_right_angle(rng, image, int(transform.rpartition("_")[2]) // 90)
    if transform not in functions:
        raise ValueError(f"unknown re-upload transform {transform!r}; choose from {DUPLICATE_TRANSFORMS}")
    return functions[transform](rng, image)


def box_through(homography: np.ndarray, bbox_xywh: np.ndarray, width: int, height: int) -> np.ndarray:
    x, y, w, h = bbox_xywh
    corners = np.array([[x, y, 1], [x + w, y, 1], [x + w, y + h, 1], [x, y + h, 1]], np.float64) @ homography.T
    corners = corners[:, :2] / corners[:, 2:]
    x0, y0 = np.clip(corners.min(0), 0, [width, height])
    x1, y1 = np.clip(corners.max(0), 0, [width, height])
    return np.array([x0, y0, x1 - x0, y1 - y0])
