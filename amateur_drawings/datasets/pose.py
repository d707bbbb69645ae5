"""Top-down pose samples: one crop per annotated figure, with Gaussian heatmap targets (paper, Pose Estimation).

The paper trains a ResNet-50 heatmap model in mmpose with its SimpleBaseline defaults on 192x256 crops of the
figure boxes. A sample is built the way mmpose's ``TopDownAffine`` builds it: the box is padded to the input's 3:4
aspect (and by ``padding``), optionally scaled, rotated and mirrored (training), then warped to the input size in
one ``cv2.warpAffine``. The geometry lives in :mod:`amateur_drawings.datasets.heatmaps` (torch-free, shared with
the ONNX path); this module adds the sampling, the augmentation draws and the tensors.

A flip mirrors the image *and* swaps left/right keypoints (``flip_index()``): COCO's ``left_wrist`` is the figure's
left, which faces the viewer at the image's right, and stays so after a mirror. The returned ``affine`` includes
the flip, so :func:`~amateur_drawings.datasets.heatmaps.crop_to_image` maps crop points back to where they are in the
image; for flip test-time augmentation reorder the predictions by ``flip_index()`` first.

Photo augmentation (``photo_prob``, issue 20): the training photos already carry the generator's photo conditions,
drawn once per photo; with probability ``photo_prob`` a crop gets fresh ones on top, each on its own draw (see
:func:`photo_augment`), so the pose model sees each figure under many lights, blurs and compressions.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import torch

from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.coco.schema import flip_index
from amateur_drawings.datasets import load_dataset_image
from amateur_drawings.images.jpeg import jpeg_round_trip
from amateur_drawings.datasets.heatmaps import (
    DEFAULT_INPUT_SIZE,
    DEFAULT_PADDING,
    apply_affine,
    box_to_center_scale,
    compose_affines,
    crop_affine,
    horizontal_flip_affine,
    keypoints_to_heatmaps,
    normalize_image,
    warp_crop,
)

_FLIP_INDEX = np.asarray(flip_index())


def photo_augment(crop_rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A phone photo's conditions on a uint8 RGB crop, each with its own probability: a colour cast (per-channel
    gain 0.85-1.15, p 0.5), low contrast (toward the crop's mean by 0-60% and a brightness shift of up to 25 grey
    levels: faint pencil, a dim room; p 0.5), grey (p 0.1), Gaussian blur (sigma 0.3-1.2 crop pixels, p 0.3),
    sensor noise (sigma 2-8 grey levels, p 0.3) and a JPEG round trip (quality 15-70, p 0.3). Geometry is
    untouched, so the keypoints and heatmaps stay as they are."""
    image = crop_rgb.astype(np.float32)
    if rng.random() < 0.5:
        image *= rng.uniform(0.85, 1.15, 3).astype(np.float32)
    if rng.random() < 0.5:
        keep = rng.uniform(0.4, 1.0)
        image = image * keep + image.mean(axis=(0, 1)) * (1.0 - keep) + rng.uniform(-25.0, 25.0)
    if rng.random() < 0.1:
        image[:] = image.mean(axis=2, keepdims=True)
    if rng.random() < 0.3:
        image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.3, 1.2))
    if rng.random() < 0.3:
        image += rng.normal(0.0, rng.uniform(2.0, 8.0), image.shape).astype(np.float32)
    out = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    if rng.random() < 0.3:
        out = jpeg_round_trip(out, int(rng.integers(15, 71)))
    return out


class DrawingsPoseDataset(torch.utils.data.Dataset):
    """One sample per annotation that has at least one labelled keypoint and a box of positive size.

    A sample is a dict: ``image`` float32 ``(3, H, W)`` (ImageNet-normalised, see ``heatmaps.normalize_image``),
    ``heatmaps`` float32 ``(17, H / stride, W / stride)``, ``target_weight`` float32 ``(17,)``, ``keypoints``
    float32 ``(17, 3)`` in crop pixels (x, y, visibility; x = y = 0 where v = 0), ``affine`` float64 ``(2, 3)``
    image-to-crop, ``image_id`` and ``annotation_id``.

    Training augmentation (``train=True``), SimpleBaseline's: zoom ``clip(N(1, scale_factor), 1 -/+ scale_factor)``,
    with probability ``rotation_prob`` a rotation ``clip(N(0, rotation_factor_deg), -/+ 2 rotation_factor_deg)`` and
    with probability ``flip_prob`` a mirror, and with probability ``photo_prob`` :func:`photo_augment`. Draws use
    torch's generator, which DataLoader seeds per worker.
    """

    def __init__(
        self,
        dataset: CocoDataset,
        images_dir: str | os.PathLike,
        input_size: tuple[int, int] = DEFAULT_INPUT_SIZE,
        heatmap_stride: int = 4,
        sigma: float = 2.0,
        train: bool = False,
        flip_prob: float = 0.5,
        scale_factor: float = 0.35,
        rotation_factor_deg: float = 40.0,
        rotation_prob: float = 0.6,
        padding: float = DEFAULT_PADDING,
        pad_value: int = 0,
        photo_prob: float = 0.0,
        image_ids: Sequence[int] | None = None,
    ):
        width, height = input_size
        if width % heatmap_stride or height % heatmap_stride:
            raise ValueError(f"input_size {input_size} is not a multiple of heatmap_stride {heatmap_stride}")
        self.dataset = dataset
        self.images_dir = Path(images_dir)
        self.input_size = (int(width), int(height))
        self.heatmap_stride = int(heatmap_stride)
        self.sigma = float(sigma)
        self.train = train
        self.flip_prob = flip_prob
        self.scale_factor = scale_factor
        self.rotation_factor_deg = rotation_factor_deg
        self.rotation_prob = rotation_prob
        self.padding = padding
        self.pad_value = pad_value
        self.photo_prob = photo_prob

        table = dataset.annotations
        ids = dataset.image_ids if image_ids is None else [int(i) for i in image_ids]
        rows = np.concatenate([dataset.annotation_rows(i) for i in ids] or [np.zeros(0, dtype=np.int64)])
        rows = rows.astype(np.int64)
        labelled = (table.keypoints[rows, :, 2] > 0).any(axis=1) & table.has_keypoints[rows]
        sized = (table.bbox_xywh[rows, 2] > 0) & (table.bbox_xywh[rows, 3] > 0)
        #: Annotation-table rows of the samples, in image order.
        self.rows = rows[labelled & sized & ~table.iscrowd[rows]]

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, index: int) -> dict:
        table = self.dataset.annotations
        row = int(self.rows[index])
        image_id = int(table.image_ids[row])
        image = load_dataset_image(self.dataset, self.images_dir, image_id)

        center, scale = box_to_center_scale(table.bbox_xywh[row], self.input_size[0] / self.input_size[1], self.padding)
        rotation_deg, flip = 0.0, False
        if self.train:
            draws = torch.rand(3)
            noise = torch.randn(2)
            scale = scale * float(np.clip(1.0 + self.scale_factor * noise[0].item(), 1 - self.scale_factor, 1 + self.scale_factor))
            if draws[0].item() < self.rotation_prob:
                limit = 2.0 * self.rotation_factor_deg
                rotation_deg = float(np.clip(self.rotation_factor_deg * noise[1].item(), -limit, limit))
            flip = draws[1].item() < self.flip_prob

        keypoints = table.keypoints[row].copy()
        if flip:
            mirror = horizontal_flip_affine(image.shape[1])
            center = apply_affine(center, mirror)
            affine = compose_affines(crop_affine(center, scale, self.input_size, rotation_deg), mirror)
        else:
            affine = crop_affine(center, scale, self.input_size, rotation_deg)

        crop = warp_crop(image, affine, self.input_size, self.pad_value, antialias=True)
        if self.train and self.photo_prob > 0 and draws[2].item() < self.photo_prob:
            crop = photo_augment(crop, np.random.default_rng(int(torch.randint(0, 2 ** 62, ()).item())))
        keypoints = apply_affine(keypoints, affine)
        if flip:
            keypoints = keypoints[_FLIP_INDEX]
        keypoints[keypoints[:, 2] <= 0, :2] = 0.0
        heatmaps, target_weight = keypoints_to_heatmaps(keypoints, self.input_size, self.heatmap_stride, self.sigma)
        return {
            "image": torch.from_numpy(normalize_image(crop)),
            "heatmaps": torch.from_numpy(heatmaps),
            "target_weight": torch.from_numpy(target_weight),
            "keypoints": torch.from_numpy(keypoints.astype(np.float32)),
            "affine": torch.from_numpy(affine),
            "image_id": image_id,
            "annotation_id": int(table.ids[row]),
        }
