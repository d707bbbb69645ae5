"""Training samples built on the COCO data model: detection (Mask R-CNN) and top-down pose (heatmaps).

Importing this package does not import torch: the torch datasets load on first use of their names, while
:mod:`amateur_drawings.datasets.heatmaps` (crop geometry, heatmap encoding and decoding) is numpy + OpenCV only,
for the ONNX animation path.
"""

from __future__ import annotations

import os

import numpy as np

from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.errors import ImageLoadError
from amateur_drawings.images.load import image_path, load_image
from amateur_drawings.util.lazy_exports import lazy_exports

_LAZY = {
    "DrawingsDetectionDataset": "amateur_drawings.datasets.detection",
    "RandomHorizontalFlip": "amateur_drawings.datasets.detection",
    "collate_detection": "amateur_drawings.datasets.detection",
    "detection_transforms": "amateur_drawings.datasets.detection",
    "DrawingsPoseDataset": "amateur_drawings.datasets.pose",
}

__all__ = sorted([*_LAZY, "load_dataset_image"])


def load_dataset_image(dataset: CocoDataset, images_dir: str | os.PathLike, image_id: int) -> np.ndarray:
    """The RGB ``(H, W, 3)`` uint8 pixels of ``image_id``, through the project's one loader.

    :class:`ImageLoadError` names the file and the image id; it is also raised when the decoded size differs from
    the record's width and height (the annotations would not fit the pixels).
    """
    record = dataset.image(image_id)
    try:
        path = image_path(images_dir, record.file_name)  # never outside images_dir (unless opted in)
        image = load_image(path)
    except ImageLoadError as error:
        raise ImageLoadError(f"image id {image_id} ({dataset.source}): {error}") from error
    height, width = image.shape[:2]
    if (width, height) != (record.width, record.height):
        raise ImageLoadError(
            f"{path}: image id {image_id} ({dataset.source}): decoded size {width}x{height} differs from the "
            f"record's width x height {record.width}x{record.height}"
        )
    return image


__getattr__, __dir__ = lazy_exports(globals(), _LAZY)
