"""Checks an annotation file against the image files on disk, and moves annotations into the on-disk frame.

Some copies of the dataset hold images pre-cropped to the figure's box and downscaled, so the file on disk is not
the size its ``images[]`` entry records. :func:`check_image_files` decodes each image in full (``decode=False``:
the header only, which cannot see a truncated or corrupt body), compares sizes and, where they differ, asks
:func:`amateur_drawings.images.frames.infer_frame` whether the geometry is a consistent rescale or crop;
:func:`remap_to_disk_frames` then applies those transforms to boxes, masks and keypoints. Images whose geometry is inconsistent are reported, never silently used.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Literal

import numpy as np

from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.errors import ImageLoadError
from amateur_drawings.util.fileio import atomic_write_json
from amateur_drawings.images.frames import FrameResult, infer_frame
from amateur_drawings.images.load import DEFAULT_MAX_PIXELS, image_path, load_image, read_image_size

Status = Literal["ok", "missing", "unreadable", "remappable", "inconsistent", "outside"]


@dataclass(frozen=True)
class ImageFileStatus:
    image_id: int
    file_name: str
    status: Status
    reason: str
    recorded_wh: tuple[int, int]
    disk_wh: tuple[int, int] | None = None
    frame: FrameResult | None = None

    def to_dict(self) -> dict:
        return {
            "image_id": self.image_id,
            "file_name": self.file_name,
            "status": self.status,
            "reason": self.reason,
            "recorded_wh": list(self.recorded_wh),
            "disk_wh": list(self.disk_wh) if self.disk_wh else None,
            "frame_kind": self.frame.kind if self.frame else None,
        }


def check_image_files(
    dataset: CocoDataset,
    images_dir: str | os.PathLike,
    tolerance_px: float = 2.0,
    max_pixels: int | None = DEFAULT_MAX_PIXELS,
    progress: Iterable | None = None,
    decode: bool = True,
) -> list[ImageFileStatus]:
    """One status per image: inside ``images_dir``, present, readable (decoded in full unless ``decode`` is False),
    and in the recorded frame or a consistent remap of it."""
    images_dir = Path(images_dir)
    statuses = []
    rows = range(len(dataset.images)) if progress is None else progress
    for row in rows:
        record = dataset.image_at(row)
        recorded = (record.width, record.height)
        try:
            path = image_path(images_dir, record.file_name)
        except ImageLoadError as error:  # never opened: an absolute path or a '..' escape
            statuses.append(ImageFileStatus(record.id, record.file_name, "outside", str(error), recorded))
            continue
        if not path.is_file():
            statuses.append(ImageFileStatus(record.id, record.file_name, "missing", f"{path}: file not found", recorded))
            continue
        try:
            if decode:  # every pixel: a truncated or corrupt body fails here, not in a later training run
                height, width = load_image(path, max_pixels=max_pixels).shape[:2]
                disk = (width, height)
            else:
                disk = read_image_size(path)
            if max_pixels is not None and disk[0] * disk[1] > max_pixels:
                raise ImageLoadError(f"{path}: {disk[0]}x{disk[1]} exceeds the limit of {max_pixels} pixels")
        except ImageLoadError as error:
            statuses.append(ImageFileStatus(record.id, record.file_name, "unreadable", str(error), recorded))
            continue
        if disk == recorded:
            statuses.append(ImageFileStatus(record.id, record.file_name, "ok", "recorded size", recorded, disk))
            continue
        boxes = dataset.annotations.bbox_xywh[dataset.annotation_rows(record.id)]
        frame = infer_frame(recorded, disk, boxes, tolerance_px=tolerance_px)
        status: Status = "remappable" if frame.consistent else "inconsistent"
        statuses.append(ImageFileStatus(record.id, record.file_name, status, frame.reason, recorded, disk, frame))
    return statuses


def summarize(statuses: list[ImageFileStatus]) -> dict[str, int]:
    counts = Counter(s.status for s in statuses)
    return {status: counts.get(status, 0)
            for status in ("ok", "remappable", "inconsistent", "missing", "unreadable", "outside")}


def write_image_report(statuses: list[ImageFileStatus], path: str | os.PathLike) -> Path:
    """JSON report: the counts per status and every image that is not plain ``ok``."""
    return atomic_write_json(
        path,
        {"summary": summarize(statuses), "images": [s.to_dict() for s in statuses if s.status != "ok"]},
        indent=1,
    )


def remap_to_disk_frames(dataset: CocoDataset, statuses: list[ImageFileStatus]) -> CocoDataset:
    """A copy of ``dataset`` whose ``remappable`` images have their size, boxes, masks and keypoints in the
    on-disk frame. Other images are unchanged (drop ``inconsistent`` ones with ``subset`` if they must go)."""
    images = dataset.images.take(np.arange(len(dataset.images)))
    annotations = dataset.annotations.take(np.arange(len(dataset.annotations)))
    for status in statuses:
        if status.status != "remappable" or status.frame is None or status.frame.transform is None:
            continue
        transform = status.frame.transform
        image_row = dataset.image_row(status.image_id)
        images.widths[image_row], images.heights[image_row] = status.disk_wh
        for row in dataset.annotation_rows(status.image_id):
            annotations.bbox_xywh[row] = transform.apply_bbox_xywh(annotations.bbox_xywh[row])
            annotations.area[row] *= transform.scale_x * transform.scale_y
            if annotations.has_keypoints[row]:
                annotations.keypoints[row] = transform.apply_keypoints(annotations.keypoints[row])
            first, last = annotations.annotation_polygon_starts[row], annotations.annotation_polygon_starts[row + 1]
            start, end = annotations.polygon_starts[first], annotations.polygon_starts[last]
            if end > start:
                xy = annotations.polygon_coords[start:end].reshape(-1, 2)
                annotations.polygon_coords[start:end] = transform.apply_points(xy).reshape(-1)
            if row in annotations.rles:
                annotations.rles[row] = transform.apply_rle(annotations.rles[row], status.disk_wh)
    return CocoDataset(
        images, annotations, dataset.categories, dataset.info, dataset.licenses,
        source=f"{dataset.source} (remapped to on-disk frames)",
    )
