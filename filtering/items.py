"""What the funnel embeds: one item per bounding box of a COCO file, or one per image file of a folder.

An item is identified by its ``row`` in the embedding manifest; everything downstream (assignments, duplicate
groups, review decisions) refers to rows, and the manifest maps rows back to files and boxes.
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from amateur_drawings.images.load import image_path, list_image_files, load_image

logger = logging.getLogger(__name__)

#: File endings listed in folder mode (the loader itself goes by the bytes, not the name).
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".webp", ".bmp", ".gif", ".tif", ".tiff")


@dataclass(frozen=True)
class Item:
    row: int
    file_name: str  # relative to the images folder, with forward slashes
    image_id: int | None = None  # the COCO image id, None in folder mode
    annotation_id: int | None = None
    bbox_xywh: tuple[float, float, float, float] | None = None  # COCO [x, y, w, h], None: the whole image

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, record: dict) -> "Item":
        bbox = record.get("bbox_xywh")
        return cls(row=int(record["row"]), file_name=record["file_name"], image_id=record.get("image_id"),
                   annotation_id=record.get("annotation_id"), bbox_xywh=tuple(bbox) if bbox is not None else None)


def list_items(images_dir: str | os.PathLike, coco_file: str | os.PathLike | None = None) -> list[Item]:
    """Folder mode: every image file under ``images_dir``, sorted by path. COCO mode: every annotation's box
    (images without annotations give one whole-image item), in file order."""
    images_dir = Path(images_dir)
    if coco_file is None:
        paths, refused = list_image_files(images_dir, tuple(IMAGE_SUFFIXES))
        for problem in refused:
            logger.warning("%s: %s: left out", images_dir, problem)
        return [Item(row=i, file_name=p.relative_to(images_dir).as_posix()) for i, p in enumerate(paths)]
    from amateur_drawings.coco import load_coco

    dataset = load_coco(coco_file, lenient=True)
    items: list[Item] = []
    for image in dataset.iter_images():
        annotations = dataset.annotations_for(image.id)
        if not annotations:
            items.append(Item(row=len(items), file_name=image.file_name, image_id=image.id))
        for annotation in annotations:
            items.append(Item(row=len(items), file_name=image.file_name, image_id=image.id,
                              annotation_id=annotation.id,
                              bbox_xywh=tuple(float(v) for v in annotation.bbox_xywh)))
    return items


def load_crop(images_dir: str | os.PathLike, item: Item, margin: float = 0.0) -> tuple[np.ndarray, tuple[int, int]]:
    """The item's pixels ``(H, W, 3)`` uint8 (its box grown by ``margin`` of its size, clipped) and the full
    image's ``(width, height)``. Raises :class:`amateur_drawings.errors.ImageLoadError`."""
    image = load_image(image_path(images_dir, item.file_name))  # never outside images_dir
    height, width = image.shape[:2]
    if item.bbox_xywh is None:
        return image, (width, height)
    x, y, w, h = item.bbox_xywh
    x0 = int(np.floor(max(0.0, x - margin * w)))
    y0 = int(np.floor(max(0.0, y - margin * h)))
    x1 = int(np.ceil(min(width, x + w + margin * w)))
    y1 = int(np.ceil(min(height, y + h + margin * h)))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return image, (width, height)  # a degenerate box: the whole image is the best evidence
    return image[y0:y1, x0:x1], (width, height)
