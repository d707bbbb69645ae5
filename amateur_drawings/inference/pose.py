"""The pose model's predictor: one pre-processing (the box grown to ``aspect_ratio_wh``, padded by
``bbox_padding``, warped to ``input_size_wh``, RGB in [0, 1] minus ``normalization_mean`` over
``normalization_std``) and one post-processing (the flip test with ``flip_index``, heatmap decoding at
``heatmap_stride``, crop to image), every value read from the model's metadata, over any backend.

The flip test (mmpose's ``test_cfg.flip_test``) averages the heatmaps with the mirrored crop's, flipped back and
their left/right channels swapped; it is on unless the model's metadata says ``"flip_test": false`` or the caller
turns it off.
"""

from __future__ import annotations

import math

import numpy as np

from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.datasets.heatmaps import (
    box_to_center_scale, crop_affine, crop_to_image, heatmaps_to_keypoints, warp_crop,
)
from amateur_drawings.inference.detector import Backend
from amateur_drawings.inference.sessions import ModelError, OnnxBackend, check_task
from amateur_drawings.safety.limits import MAX_MODEL_INPUT_PIXELS, MAX_SIDE_PX
from amateur_drawings.inference.metadata import POSE_INPUT_FORMAT


def _vector(metadata: dict, key: str, length: int, source: str, positive: bool = False) -> np.ndarray:
    value = metadata.get(key)
    if not (isinstance(value, list) and len(value) == length and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and (v > 0 or not positive)
            for v in value)):
        kind = "positive finite numbers" if positive else "finite numbers"
        raise ModelError(f"{source}: pose metadata {key} must be a list of {length} {kind}, got {str(value)[:80]}")
    return np.asarray(value, dtype=np.float64)


def _positive(metadata: dict, key: str, source: str) -> float:
    try:
        value = float(metadata[key])
    except (KeyError, TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ModelError(f"{source}: pose metadata {key} must be a positive finite number, got "
                         f"{str(metadata.get(key))[:80]!r}")
    return value


def pose_crop(image_rgb: np.ndarray, box_xywh: np.ndarray, input_size_wh: tuple[int, int], aspect_ratio_wh: float,
              bbox_padding: float, mean_rgb: np.ndarray, std_rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose pre-processing of one box (the values a model's metadata gives): normalised float32 ``(3, h, w)``
    and the ``(2, 3)`` image-to-crop affine."""
    center, scale = box_to_center_scale(np.asarray(box_xywh, np.float64), aspect_ratio_wh, bbox_padding)
    affine = crop_affine(center, scale, input_size_wh)
    pixels = warp_crop(image_rgb, affine, input_size_wh, antialias=True)
    mean = np.asarray(mean_rgb, np.float32) * 255.0
    inverse_std = 1.0 / (np.asarray(std_rgb, np.float32) * 255.0)
    return np.ascontiguousarray(((pixels.astype(np.float32) - mean) * inverse_std).transpose(2, 0, 1)), affine


class PosePredictor:
    """``predictor(image_rgb, boxes_xywh) -> (N, 17, 3)`` keypoints x, y, score in image pixels (see the module
    docstring); ``boxes_xywh`` ``(N, 4)`` COCO boxes (a single ``(4,)`` box gives ``(17, 3)``)."""

    def __init__(self, backend: Backend, flip_test: bool | None = None, batch_size: int = 8):
        check_task(backend.metadata, "pose", backend.source)
        self.backend = backend
        self.source = source = backend.source
        metadata = backend.metadata
        if metadata.get("input_format") != POSE_INPUT_FORMAT:
            raise ModelError(f"{source}: pose input_format {metadata.get('input_format')!r}, this toolkit feeds "
                             f"{POSE_INPUT_FORMAT!r}")
        if metadata.get("keypoint_names") != list(KEYPOINT_NAMES):
            raise ModelError(f"{source}: keypoint_names {metadata.get('keypoint_names')} are not the 17 COCO "
                             "keypoints in COCO order")
        size = _vector(metadata, "input_size_wh", 2, source, positive=True)
        width, height = (int(v) for v in size)
        if not (np.all(size == np.round(size)) and max(width, height) <= MAX_SIDE_PX
                and width * height <= MAX_MODEL_INPUT_PIXELS):
            raise ModelError(f"{source}: pose metadata input_size_wh {size.tolist()} must be whole numbers of pixels, "
                             f"at most {MAX_MODEL_INPUT_PIXELS:,} of them")
        self.input_size_wh = (width, height)
        self.mean_rgb = _vector(metadata, "normalization_mean", 3, source).astype(np.float32)
        self.std_rgb = _vector(metadata, "normalization_std", 3, source, positive=True).astype(np.float32)
        self.heatmap_stride = _positive(metadata, "heatmap_stride", source)
        self.bbox_padding = _positive(metadata, "bbox_padding", source)
        self.aspect_ratio_wh = _positive(metadata, "aspect_ratio_wh", source)
        flip = metadata.get("flip_index")
        if not (isinstance(flip, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in flip)
                and sorted(flip) == list(range(len(KEYPOINT_NAMES)))):
            raise ModelError(f"{source}: pose metadata flip_index {str(flip)[:80]} is not a permutation of the "
                             f"{len(KEYPOINT_NAMES)} keypoints")
        self.flip_index = np.asarray(flip, dtype=np.int64)
        self.flip_test = bool(metadata.get("flip_test", True)) if flip_test is None else bool(flip_test)
        self.batch_size = int(batch_size)

    @classmethod
    def from_onnx(cls, path, threads: int | None = None, providers=None, flip_test: bool | None = None,
                  batch_size: int = 8) -> "PosePredictor":
        return cls(OnnxBackend(path, "pose", threads, providers), flip_test, batch_size)

    def crop(self, image_rgb: np.ndarray, box_xywh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The normalised float32 ``(3, h, w)`` crop of one box and its ``(2, 3)`` image-to-crop affine."""
        return pose_crop(image_rgb, box_xywh, self.input_size_wh, self.aspect_ratio_wh, self.bbox_padding,
                         self.mean_rgb, self.std_rgb)

    def heatmaps(self, batch: np.ndarray) -> np.ndarray:
        """``(B, 17, h / stride, w / stride)`` of normalised crops ``(B, 3, h, w)``, flip-tested when enabled."""
        heatmaps = self._run(batch)
        if self.flip_test:
            flipped = self._run(np.ascontiguousarray(batch[..., ::-1]))
            heatmaps = 0.5 * (heatmaps + flipped[:, self.flip_index, :, ::-1])
        return heatmaps

    def _run(self, batch: np.ndarray) -> np.ndarray:
        outputs = self.backend.run(batch)
        if "heatmaps" not in outputs:
            raise ModelError(f"{self.source}: pose model has no output 'heatmaps'")
        heatmaps = np.asarray(outputs["heatmaps"], dtype=np.float32)
        if heatmaps.ndim != 4 or heatmaps.shape[:2] != (len(batch), len(KEYPOINT_NAMES)):
            raise ModelError(f"{self.source}: heatmaps have shape {heatmaps.shape}, expected "
                             f"({len(batch)}, {len(KEYPOINT_NAMES)}, h, w)")
        return heatmaps

    def decode(self, heatmaps: np.ndarray, affines: np.ndarray) -> np.ndarray:
        """``(B, 17, 3)`` x, y, score in image pixels from heatmaps and each crop's affine."""
        coords, scores = heatmaps_to_keypoints(heatmaps, stride=self.heatmap_stride)
        points = [crop_to_image(c, a) for c, a in zip(coords.astype(np.float64), affines)]
        return np.concatenate([np.asarray(points).reshape(-1, len(KEYPOINT_NAMES), 2),
                               np.asarray(scores, np.float64)[..., None]], axis=2)

    def __call__(self, image_rgb: np.ndarray, boxes_xywh: np.ndarray) -> np.ndarray:
        boxes = np.asarray(boxes_xywh, dtype=np.float64)
        single = boxes.ndim == 1
        boxes = boxes.reshape(-1, 4)
        out = np.zeros((len(boxes), len(KEYPOINT_NAMES), 3))
        for start in range(0, len(boxes), self.batch_size):
            crops, affines = zip(*(self.crop(image_rgb, box) for box in boxes[start:start + self.batch_size]))
            out[start:start + len(crops)] = self.decode(self.heatmaps(np.stack(crops)), np.stack(affines))
        return out[0] if single else out
