"""The figure detector's predictor: one pre-processing (the photo resized to ``detection_long_side_px``, RGB in
[0, 1]) and one post-processing (the figure class, the score threshold, boxes and masks mapped back to the photo),
both read from the model's metadata, over any backend (onnxruntime here, torch in :mod:`training.inference`).

Photo size (the reference implementation resizes to a 1,000 px long side too): detection runs on a copy whose long
side is at most ``detection_long_side_px``; boxes are scaled back by the photo's size over the copy's per axis, so a
box in the copy maps back exactly, and a mask is resampled into the photo only inside its box
(:meth:`Detections.mask`). Segmentation and pose crop the full-resolution photo. Memory stays bounded: the network
never sees more than the copy, and no full-size probability map of every detection is ever made.

A fixed-size export (metadata ``input_hw``, ``amateur-drawings export --fixed-size HxW``) takes one input size: the
copy is fitted into it by :func:`letterbox` (scaled to fit, top left, the rest padded with the ImageNet mean, which
the graph's normalisation turns into torchvision's zero padding); masks are cut back to the fitted copy and boxes
scaled back from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np

from amateur_drawings.coco.schema import CATEGORY_NAME
from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.inference.sessions import ModelError, OnnxBackend, check_task
from amateur_drawings.datasets.heatmaps import IMAGENET_MEAN_RGB
from amateur_drawings.inference.metadata import DETECTOR_INPUT_FORMAT
from amateur_drawings.safety.limits import FIXED_INPUT_MULTIPLE_PX, MAX_FIXED_INPUT_SIDE_PX

#: The reference implementation's long side for detection (AnimatedDrawings resizes photos to 1,000 px).
DEFAULT_DETECTION_LONG_SIDE_PX = 1000
#: Below this many pixels a side, a photo holds no drawing the models can read.
MIN_PHOTO_SIDE_PX = 32
#: A fixed-size export's height and width are multiples of this and at most FIXED_SIZE_MAX_PX
#: (:mod:`amateur_drawings.safety.limits`).
FIXED_SIZE_MULTIPLE, FIXED_SIZE_MAX_PX = FIXED_INPUT_MULTIPLE_PX, MAX_FIXED_INPUT_SIDE_PX


class Backend(Protocol):
    source: str
    metadata: dict

    def run(self, image: np.ndarray) -> dict[str, np.ndarray]: ...


@dataclass(frozen=True, eq=False)
class Detections:
    """Kept detections of one photo: ``boxes_xyxy`` ``(N, 4)`` float64 in photo pixels, ``scores`` ``(N,)``,
    ``mask_probabilities`` ``(N, h, w)`` float32 in the detection copy's frame; ``scale_xy`` is photo pixels per
    copy pixel, ``photo_hw`` the photo's size. :meth:`mask` gives a mask in the photo's frame."""

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    mask_probabilities: np.ndarray
    mask_threshold: float
    photo_hw: tuple[int, int]
    scale_xy: tuple[float, float] = (1.0, 1.0)

    def __len__(self) -> int:
        return len(self.scores)

    def mask(self, index: int, box_xywh: np.ndarray | None = None) -> np.ndarray:
        """Bool ``(H, W)`` mask of detection ``index`` in the photo (``> mask_threshold``), inside ``box_xywh`` when
        given. From a resized copy it is resampled bilinearly inside the detection's box only, grown by one cell of
        the 28 x 28 mask head (Mask R-CNN pastes its mask there) plus two pixels: nothing lies outside."""
        height, width = self.photo_hw
        probabilities = self.mask_probabilities[index]
        sx, sy = self.scale_xy
        resized = not (sx == 1.0 and sy == 1.0)
        if not resized and box_xywh is None:
            return probabilities > self.mask_threshold
        x0, y0, x1, y1 = (float(v) for v in self.boxes_xyxy[index])
        if resized:
            grow_x, grow_y = (x1 - x0) / 28 + 2, (y1 - y0) / 28 + 2
            x0, y0, x1, y1 = x0 - grow_x, y0 - grow_y, x1 + grow_x, y1 + grow_y
        else:
            x0, y0, x1, y1 = 0.0, 0.0, float(width), float(height)
        if box_xywh is not None:
            bx, by, bw, bh = (float(v) for v in box_xywh)
            x0, y0, x1, y1 = max(x0, bx), max(y0, by), min(x1, bx + bw), min(y1, by + bh)
        left, top = max(0, int(np.floor(x0))), max(0, int(np.floor(y0)))
        right, bottom = min(width, int(np.ceil(x1))), min(height, int(np.ceil(y1)))
        out = np.zeros((height, width), bool)
        if right <= left or bottom <= top:
            return out
        if not resized:
            region = probabilities[top:bottom, left:right]
        else:
            # Photo pixel centre X + 0.5 sits at copy position (X + 0.5) / sx (pixel-centre convention of cv2.resize).
            to_copy = np.array([[1.0 / sx, 0.0, (left + 0.5) / sx - 0.5], [0.0, 1.0 / sy, (top + 0.5) / sy - 0.5]])
            region = cv2.warpAffine(probabilities, to_copy, (right - left, bottom - top),
                                    flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REPLICATE)
        out[top:bottom, left:right] = region > self.mask_threshold
        return out

    def union_mask(self, box_xywh: np.ndarray | None = None) -> np.ndarray:
        """Bool ``(H, W)``: the union of every kept detection's mask, inside ``box_xywh`` when given."""
        out = np.zeros(self.photo_hw, bool)
        for index in range(len(self)):
            out |= self.mask(index, box_xywh)
        return out


def check_photo(image: np.ndarray, source: str) -> None:
    """A one-line :class:`ImageLoadError` naming ``source`` for what no model can read: not ``(H, W, 3)`` uint8,
    under :data:`MIN_PHOTO_SIDE_PX` a side, or blank (every pixel the same value)."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ImageLoadError(f"{source}: expected an RGB uint8 (H, W, 3) photo, got {image.dtype} {image.shape}")
    height, width = image.shape[:2]
    if min(height, width) < MIN_PHOTO_SIDE_PX:
        raise ImageLoadError(f"{source}: photo is {width}x{height} px, too small to hold a drawing "
                             f"(at least {MIN_PHOTO_SIDE_PX} px a side)")
    step = max(1, max(height, width) // 1000)  # a strided look is enough to tell a blank photo
    sample = image[::step, ::step]
    if int(sample.max()) == int(sample.min()) and int(image.max()) == int(image.min()):
        raise ImageLoadError(f"{source}: photo is blank (every pixel is {int(image.flat[0])}): no drawing to find")


def resized_for_detection(image: np.ndarray, long_side_px: int | None) -> tuple[np.ndarray, tuple[float, float]]:
    """The copy the detector sees (``image`` itself when it is already small enough) and photo pixels per copy
    pixel, ``(sx, sy)``; the copy is made with area averaging, as a downscale should be."""
    height, width = image.shape[:2]
    if long_side_px is None or max(height, width) <= long_side_px:
        return image, (1.0, 1.0)
    factor = long_side_px / max(height, width)
    size_wh = (max(1, round(width * factor)), max(1, round(height * factor)))
    copy = cv2.resize(image, size_wh, interpolation=cv2.INTER_AREA)
    return copy, (width / size_wh[0], height / size_wh[1])


def check_fixed_hw(input_hw, source: str = "fixed input size") -> tuple[int, int]:
    """``(H, W)`` as ints when both are multiples of :data:`FIXED_SIZE_MULTIPLE` from that to
    :data:`FIXED_SIZE_MAX_PX`; else a one-line :class:`ConfigError` naming ``source``."""
    try:
        height, width = (int(v) for v in input_hw)
    except (TypeError, ValueError):
        raise ConfigError(f"{source}: expected [height, width], got {str(input_hw)[:80]!r}") from None
    for side in (height, width):
        if side % FIXED_SIZE_MULTIPLE or not FIXED_SIZE_MULTIPLE <= side <= FIXED_SIZE_MAX_PX:
            raise ConfigError(f"{source}: {height}x{width}: each side a multiple of {FIXED_SIZE_MULTIPLE} from "
                              f"{FIXED_SIZE_MULTIPLE} to {FIXED_SIZE_MAX_PX}")
    return height, width


def letterbox(image_hwc: np.ndarray, input_hw: tuple[int, int]) -> tuple[np.ndarray, tuple[int, int]]:
    """``image_hwc`` (RGB, uint8 or float in [0, 1]) fitted into a fixed ``(H, W)`` input: float32 ``(3, H, W)`` in
    [0, 1], the image scaled by ``min(H / h, W / w)`` (area averaging down, bilinear up) at the top left and the rest
    the ImageNet mean; and the fitted image's ``(h, w)``."""
    height, width = input_hw
    h, w = image_hwc.shape[:2]
    factor = min(height / h, width / w)
    fitted_wh = (min(width, max(1, round(w * factor))), min(height, max(1, round(h * factor))))
    pixels = np.asarray(image_hwc)
    if (fitted_wh[0], fitted_wh[1]) != (w, h):
        pixels = cv2.resize(pixels, fitted_wh, interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR)
    pixels = pixels.astype(np.float32) / np.float32(255.0) if pixels.dtype == np.uint8 else pixels.astype(np.float32)
    canvas = np.empty((3, height, width), np.float32)
    canvas[:] = np.asarray(IMAGENET_MEAN_RGB, np.float32)[:, None, None]
    canvas[:, :fitted_wh[1], :fitted_wh[0]] = pixels.transpose(2, 0, 1)
    return canvas, (fitted_wh[1], fitted_wh[0])


def _unit(metadata: dict, key: str, source: str) -> float:
    try:
        value = float(metadata[key])
    except (KeyError, TypeError, ValueError):
        value = math.nan
    if not 0.0 <= value <= 1.0:
        raise ModelError(f"{source}: detector metadata {key} must be a number in 0..1, got "
                         f"{str(metadata.get(key))[:80]!r}")
    return value


class DetectorPredictor:
    """``predictor(image_rgb) -> Detections`` (see the module docstring)."""

    def __init__(self, backend: Backend, detection_long_side_px: int | None = DEFAULT_DETECTION_LONG_SIDE_PX):
        check_task(backend.metadata, "detector", backend.source)
        if backend.metadata.get("input_format") != DETECTOR_INPUT_FORMAT:
            raise ModelError(f"{backend.source}: detector input_format {backend.metadata.get('input_format')!r}, "
                             f"this toolkit feeds {DETECTOR_INPUT_FORMAT!r}")
        if detection_long_side_px is not None and detection_long_side_px < MIN_PHOTO_SIDE_PX:
            raise ConfigError(f"detection long side {detection_long_side_px} px: give at least {MIN_PHOTO_SIDE_PX} "
                              "(or none: the photo as it is)")
        self.backend = backend
        self.source = backend.source
        self.detection_long_side_px = detection_long_side_px
        metadata = backend.metadata
        self.score_threshold = _unit(metadata, "score_threshold", self.source)
        self.mask_threshold = _unit(metadata, "mask_threshold", self.source)
        names = metadata.get("class_names")
        if not (isinstance(names, list) and all(isinstance(name, str) for name in names)):
            raise ModelError(f"{self.source}: detector metadata class_names must be a list of names, got "
                             f"{str(names)[:80]}")
        if CATEGORY_NAME not in names:
            raise ModelError(f"{self.source}: class_names {names} lack {CATEGORY_NAME!r}")
        self.figure_label = names.index(CATEGORY_NAME)
        fixed = metadata.get("input_hw")
        self.input_hw = None if fixed is None else check_fixed_hw(fixed, f"{self.source}: detector metadata input_hw")

    @classmethod
    def from_onnx(cls, path, threads: int | None = None, providers=None,
                  detection_long_side_px: int | None = DEFAULT_DETECTION_LONG_SIDE_PX) -> "DetectorPredictor":
        return cls(OnnxBackend(path, "detector", threads, providers), detection_long_side_px)

    def preprocess(self, image_rgb: np.ndarray) -> tuple[np.ndarray, tuple[float, float], tuple[int, int]]:
        """float32 ``(3, h, w)`` RGB in [0, 1] of the detection copy (of a fixed-size model: the copy fitted into its
        input, :func:`letterbox`), ``(sx, sy)`` photo pixels per pixel of the copy the model sees, and that copy's
        ``(h, w)``."""
        image_rgb = np.asarray(image_rgb)
        if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or min(image_rgb.shape[:2]) < 1:
            raise ModelError(f"{self.source}: the detector takes an (H, W, 3) RGB image, got {image_rgb.shape}")
        copy, scale = resized_for_detection(image_rgb, self.detection_long_side_px)
        if self.input_hw is None:
            tensor = np.ascontiguousarray(copy.transpose(2, 0, 1), dtype=np.float32) / np.float32(255.0)
            return tensor, scale, tuple(copy.shape[:2])
        tensor, fitted_hw = letterbox(copy, self.input_hw)
        photo_h, photo_w = image_rgb.shape[:2]
        return tensor, (photo_w / fitted_hw[1], photo_h / fitted_hw[0]), fitted_hw

    def postprocess(self, outputs: dict[str, np.ndarray], copy_hw: tuple[int, int], photo_hw: tuple[int, int],
                    scale_xy: tuple[float, float], input_hw: tuple[int, int] | None = None) -> Detections:
        """``outputs`` of the model on a copy of ``copy_hw`` (inside an input of ``input_hw``, top left, for a
        fixed-size model) to detections in the photo."""
        for name in ("boxes", "labels", "scores", "masks"):
            if name not in outputs:
                raise ModelError(f"{self.source}: detector has no output {name!r}")
        scores = np.asarray(outputs["scores"], dtype=np.float64).reshape(-1)
        boxes = np.asarray(outputs["boxes"], dtype=np.float64).reshape(-1, 4)
        labels = np.asarray(outputs["labels"]).reshape(-1)
        masks = np.asarray(outputs["masks"], dtype=np.float32)
        model_hw = copy_hw if input_hw is None else input_hw
        if masks.size != len(scores) * model_hw[0] * model_hw[1] or not len(boxes) == len(scores) == len(labels):
            raise ModelError(f"{self.source}: detector outputs disagree: {len(scores)} scores, boxes "
                             f"{boxes.shape}, masks {masks.shape} for a {model_hw[1]}x{model_hw[0]} input")
        masks = masks.reshape(len(scores), *model_hw)
        if input_hw is not None:  # the padding holds no photo
            masks = masks[:, :copy_hw[0], :copy_hw[1]]
            boxes = np.clip(boxes, 0.0, np.array([copy_hw[1], copy_hw[0], copy_hw[1], copy_hw[0]], np.float64))
        keep = (labels == self.figure_label) & (scores >= self.score_threshold)
        sx, sy = scale_xy
        return Detections(boxes_xyxy=boxes[keep] * np.array([sx, sy, sx, sy]), scores=scores[keep],
                          mask_probabilities=np.ascontiguousarray(masks[keep]),
                          mask_threshold=self.mask_threshold, photo_hw=tuple(photo_hw), scale_xy=(sx, sy))

    def __call__(self, image_rgb: np.ndarray) -> Detections:
        tensor, scale, copy_hw = self.preprocess(image_rgb)
        outputs = self.backend.run(tensor)
        return self.postprocess(outputs, copy_hw, np.asarray(image_rgb).shape[:2], scale, self.input_hw)
