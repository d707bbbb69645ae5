"""The in-memory Amateur Drawings data model: typed records over columnar numpy tables.

COCO dicts exist only at the I/O edge (:mod:`amateur_drawings.coco.io`). Inside, annotations live in flat
arrays (one row per annotation), which keeps the 178k-annotation file in a small fraction of the memory that
Python dicts and lists of floats need; :class:`Annotation` and :class:`ImageRecord` are views built on demand.

Shapes and frames: ``bbox_xywh`` is COCO's ``[x, y, w, h]`` in the image's recorded frame; keypoints are
``(17, 3)`` as x, y, visibility; polygons are flat ``[x1, y1, x2, y2, ...]`` float arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterator, Sequence

import numpy as np

from amateur_drawings.coco import masks
from amateur_drawings.coco.problems import Problem
from amateur_drawings.coco.schema import NUM_KEYPOINTS


@dataclass(frozen=True)
class ImageRecord:
    id: int
    file_name: str
    width: int
    height: int
    #: Every other key of the COCO image entry (for synthetic data: ``attributes``), kept verbatim.
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def attributes(self) -> dict[str, Any]:
        return self.extra.get("attributes", {})


@dataclass(frozen=True)
class Annotation:
    id: int
    image_id: int
    category_id: int
    bbox_xywh: np.ndarray  # (4,) float64
    area: float
    iscrowd: bool
    keypoints: np.ndarray | None  # (17, 3) float64 or None when the record has no keypoints
    num_keypoints: int
    polygons: tuple[np.ndarray, ...]  # flat [x1, y1, ...] arrays; empty when the mask is RLE or absent
    rle: dict | None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def bbox_xyxy(self) -> np.ndarray:
        x, y, w, h = self.bbox_xywh
        return np.array([x, y, x + w, y + h], dtype=np.float64)

    @property
    def has_mask(self) -> bool:
        return bool(self.polygons) or self.rle is not None

    def mask(self, height: int, width: int) -> np.ndarray:
        """The segmentation as an ``(height, width)`` bool raster in the recorded frame."""
        if self.rle is not None:
            return masks.rle_to_mask(self.rle)
        return masks.polygons_to_mask(self.polygons, height, width)


@dataclass
class ImageTable:
    ids: np.ndarray  # (N,) int64
    widths: np.ndarray  # (N,) int64
    heights: np.ndarray  # (N,) int64
    file_names: list[str]
    extras: list[dict | None]
    #: Position of each row in the source file's ``images`` list (for error messages).
    source_index: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)

    def take(self, rows: np.ndarray) -> "ImageTable":
        rows = np.asarray(rows, dtype=np.int64)
        return ImageTable(
            ids=self.ids[rows],
            widths=self.widths[rows],
            heights=self.heights[rows],
            file_names=[self.file_names[r] for r in rows],
            extras=[self.extras[r] for r in rows],
            source_index=self.source_index[rows],
        )


@dataclass
class AnnotationTable:
    ids: np.ndarray  # (N,) int64
    image_ids: np.ndarray  # (N,) int64
    category_ids: np.ndarray  # (N,) int64
    bbox_xywh: np.ndarray  # (N, 4) float64
    area: np.ndarray  # (N,) float64
    iscrowd: np.ndarray  # (N,) bool
    num_keypoints: np.ndarray  # (N,) int64
    keypoints: np.ndarray  # (N, 17, 3) float64; rows without keypoints are zeros
    has_keypoints: np.ndarray  # (N,) bool
    #: Polygons of all annotations, flattened: coordinates of polygon p are
    #: ``polygon_coords[polygon_starts[p]:polygon_starts[p + 1]]``; annotation i owns polygons
    #: ``annotation_polygon_starts[i]:annotation_polygon_starts[i + 1]``.
    polygon_coords: np.ndarray  # (C,) float64
    polygon_starts: np.ndarray  # (P + 1,) int64
    annotation_polygon_starts: np.ndarray  # (N + 1,) int64
    rles: dict[int, dict]  # row -> RLE dict
    extras: dict[int, dict]  # row -> the record's other keys
    source_index: np.ndarray  # (N,) position in the source file's ``annotations`` list

    def __len__(self) -> int:
        return len(self.ids)

    def polygons(self, row: int) -> tuple[np.ndarray, ...]:
        first, last = self.annotation_polygon_starts[row], self.annotation_polygon_starts[row + 1]
        starts = self.polygon_starts
        return tuple(self.polygon_coords[starts[p]:starts[p + 1]] for p in range(first, last))

    def take(self, rows: np.ndarray) -> "AnnotationTable":
        rows = np.asarray(rows, dtype=np.int64)
        first = self.annotation_polygon_starts[rows]
        last = self.annotation_polygon_starts[rows + 1]
        polygon_rows = _concat_ranges(first, last)
        coord_first = self.polygon_starts[polygon_rows]
        coord_last = self.polygon_starts[polygon_rows + 1]
        position = {int(old): new for new, old in enumerate(rows)}
        return AnnotationTable(
            ids=self.ids[rows],
            image_ids=self.image_ids[rows],
            category_ids=self.category_ids[rows],
            bbox_xywh=self.bbox_xywh[rows],
            area=self.area[rows],
            iscrowd=self.iscrowd[rows],
            num_keypoints=self.num_keypoints[rows],
            keypoints=self.keypoints[rows],
            has_keypoints=self.has_keypoints[rows],
            polygon_coords=self.polygon_coords[_concat_ranges(coord_first, coord_last)],
            polygon_starts=np.concatenate([[0], np.cumsum(coord_last - coord_first)]).astype(np.int64),
            annotation_polygon_starts=np.concatenate([[0], np.cumsum(last - first)]).astype(np.int64),
            rles={position[r]: rle for r, rle in self.rles.items() if r in position},
            extras={position[r]: extra for r, extra in self.extras.items() if r in position},
            source_index=self.source_index[rows],
        )


def _concat_ranges(starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """``np.concatenate([np.arange(s, e) for s, e in zip(starts, ends)])`` without the Python loop."""
    lengths = (ends - starts).astype(np.int64)
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(starts - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    return np.arange(total, dtype=np.int64) + offsets


class CocoDataset:
    """An Amateur Drawings annotation set: images, the human-figure category and annotations.

    Build one with :func:`amateur_drawings.coco.io.load_coco` or :meth:`from_dict`; it is not mutated after
    construction (``subset`` and ``merge`` return new datasets).
    """

    def __init__(
        self,
        images: ImageTable,
        annotations: AnnotationTable,
        categories: list[dict],
        info: dict | None = None,
        licenses: list | None = None,
        source: str = "<memory>",
        skipped: Sequence[Problem] = (),
    ):
        self.images = images
        self.annotations = annotations
        self.categories = categories
        self.info = info or {}
        self.licenses = licenses or []
        self.source = source
        #: Problems of the records left out in lenient mode (empty in strict mode).
        self.skipped: list[Problem] = list(skipped)
        self._image_row = {int(image_id): row for row, image_id in enumerate(images.ids)}
        order = np.argsort(annotations.image_ids, kind="stable")
        self._annotation_order = order
        sorted_ids = annotations.image_ids[order]
        self._group_start = np.searchsorted(sorted_ids, images.ids, side="left")
        self._group_end = np.searchsorted(sorted_ids, images.ids, side="right")

    @classmethod
    def from_dict(cls, coco: dict, source: str = "<memory>", lenient: bool = False, **check_options) -> "CocoDataset":
        """Build from an in-memory COCO dict (same checks as loading a file)."""
        from amateur_drawings.coco.builder import DatasetBuilder

        builder = DatasetBuilder(source, **check_options)
        for key, value in coco.items():
            builder.add_section(key, value)
        return builder.finish(lenient=lenient)

    # --- sizes and lookups -------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.images)

    @property
    def num_annotations(self) -> int:
        return len(self.annotations)

    @property
    def image_ids(self) -> list[int]:
        return [int(i) for i in self.images.ids]

    def has_image(self, image_id: int) -> bool:
        return int(image_id) in self._image_row

    def image_row(self, image_id: int) -> int:
        try:
            return self._image_row[int(image_id)]
        except KeyError:
            raise KeyError(f"{self.source}: no image with id {image_id}") from None

    def image(self, image_id: int) -> ImageRecord:
        return self.image_at(self.image_row(image_id))

    def image_at(self, row: int) -> ImageRecord:
        table = self.images
        return ImageRecord(
            id=int(table.ids[row]),
            file_name=table.file_names[row],
            width=int(table.widths[row]),
            height=int(table.heights[row]),
            extra=dict(table.extras[row] or {}),
        )

    def iter_images(self) -> Iterator[ImageRecord]:
        for row in range(len(self.images)):
            yield self.image_at(row)

    def annotation_rows(self, image_id: int) -> np.ndarray:
        row = self.image_row(image_id)
        return self._annotation_order[self._group_start[row]:self._group_end[row]]

    def annotation_at(self, row: int) -> Annotation:
        table = self.annotations
        has_keypoints = bool(table.has_keypoints[row])
        return Annotation(
            id=int(table.ids[row]),
            image_id=int(table.image_ids[row]),
            category_id=int(table.category_ids[row]),
            bbox_xywh=table.bbox_xywh[row].copy(),
            area=float(table.area[row]),
            iscrowd=bool(table.iscrowd[row]),
            keypoints=table.keypoints[row].copy() if has_keypoints else None,
            num_keypoints=int(table.num_keypoints[row]),
            polygons=tuple(p.copy() for p in table.polygons(row)),
            rle=table.rles.get(row),
            extra=dict(table.extras.get(row, {})),
        )

    def annotations_for(self, image_id: int) -> list[Annotation]:
        return [self.annotation_at(int(row)) for row in self.annotation_rows(image_id)]

    def iter_annotations(self) -> Iterator[Annotation]:
        for row in range(len(self.annotations)):
            yield self.annotation_at(row)

    # --- derived datasets ---------------------------------------------------------------------------------
    def subset(self, image_ids: Sequence[int]) -> "CocoDataset":
        """The given images (in the given order) with their annotations; unknown ids are an error."""
        from amateur_drawings.coco.ops import subset

        return subset(self, image_ids)

    # --- COCO edge ----------------------------------------------------------------------------------------
    def image_dict(self, row: int) -> dict:
        table = self.images
        record = {
            "id": int(table.ids[row]),
            "file_name": table.file_names[row],
            "width": int(table.widths[row]),
            "height": int(table.heights[row]),
        }
        record.update(table.extras[row] or {})
        return record

    def annotation_dict(self, row: int) -> dict:
        table = self.annotations
        record: dict[str, Any] = {
            "id": int(table.ids[row]),
            "image_id": int(table.image_ids[row]),
            "category_id": int(table.category_ids[row]),
            "bbox": _json_numbers(table.bbox_xywh[row]),
            "area": _json_number(table.area[row]),
            "iscrowd": int(table.iscrowd[row]),
        }
        if row in table.rles:
            record["segmentation"] = table.rles[row]
        else:
            record["segmentation"] = [_json_numbers(p) for p in table.polygons(row)]
        if table.has_keypoints[row]:
            record["keypoints"] = _json_numbers(table.keypoints[row].reshape(-1))
            record["num_keypoints"] = int(table.num_keypoints[row])
        record.update(table.extras.get(row, {}))
        return record

    def to_dict(self) -> dict:
        """The whole dataset as a COCO dict (fine for small sets; :func:`save_coco` streams large ones)."""
        return {
            "info": self.info,
            "licenses": self.licenses,
            "images": [self.image_dict(row) for row in range(len(self.images))],
            "annotations": [self.annotation_dict(row) for row in range(len(self.annotations))],
            "categories": self.categories,
        }


def _json_number(value: float) -> int | float:
    value = float(value)
    return int(value) if value.is_integer() else value


def _json_numbers(values: np.ndarray) -> list:
    """Integral values are written as ints (as COCO files usually are: pixel coordinates, visibility flags), others
    as floats. Beyond 2**53 every float is integral; those stay floats (and clear of int64 overflow)."""
    integral = (values == np.round(values)) & (np.abs(values) < 2.0**53)  # False for NaN and infinity too
    if integral.all():
        return values.astype(np.int64).tolist()
    numbers = values.tolist()
    for index in np.flatnonzero(integral).tolist():
        numbers[index] = int(numbers[index])
    return numbers


def empty_keypoints() -> np.ndarray:
    return np.zeros((NUM_KEYPOINTS, 3), dtype=np.float64)
