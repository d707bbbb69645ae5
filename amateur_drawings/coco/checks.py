"""Value checks over whole tables (vectorised; Python loops only over the records that fail): one check per table
(:func:`check_images`, :func:`check_annotations`, the latter one small check per group of columns), each filling a
:class:`TableProblems` of that table."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from amateur_drawings.coco.dataset import AnnotationTable, ImageTable
from amateur_drawings.coco.problems import Problem
from amateur_drawings.images.load import OUTSIDE_PATHS_ENV, file_name_problem, outside_paths_allowed


@dataclass
class TableProblems:
    """The problems found in one table (``images`` or ``annotations``) and the rows they make bad."""

    section: str
    source_index: np.ndarray
    ids: np.ndarray
    bad: np.ndarray
    problems: list[Problem] = field(default_factory=list)

    @classmethod
    def of(cls, section: str, table: ImageTable | AnnotationTable) -> TableProblems:
        return cls(section, table.source_index, table.ids, np.zeros(len(table), dtype=bool))

    def add(self, rows: np.ndarray, field_name: str, message: Callable[[int], str]) -> None:
        """One problem per row in ``rows`` (``message(row)`` says what), and those rows marked bad."""
        for row in rows:
            self.problems.append(Problem(self.section, int(self.source_index[row]), field_name, message(row),
                                         int(self.ids[row])))
        self.bad[rows] = True


@dataclass(frozen=True)
class ImageOf:
    """Each annotation's image: whether its id is known, and that image's size (where the table has images)."""

    known: np.ndarray
    width: np.ndarray | None
    height: np.ndarray | None

    @classmethod
    def of(cls, images: ImageTable, annotations: AnnotationTable) -> ImageOf:
        if not len(images):
            return cls(np.zeros(len(annotations), dtype=bool), None, None)
        order = np.argsort(images.ids, kind="stable")
        position = np.clip(np.searchsorted(images.ids[order], annotations.image_ids), 0, len(images) - 1)
        row = order[position]
        return cls(images.ids[row] == annotations.image_ids, images.widths[row].astype(np.float64),
                   images.heights[row].astype(np.float64))


def _later_duplicates(values: np.ndarray) -> np.ndarray:
    """Mask of entries whose value already occurred earlier (the first occurrence is kept)."""
    duplicate = np.ones(len(values), dtype=bool)
    _, first = np.unique(values, return_index=True)
    duplicate[first] = False
    return duplicate


def check_tables(
    images: ImageTable,
    annotations: AnnotationTable,
    categories: list[dict],
    bbox_tolerance_px: float = 1.0,
    rejected_image_ids: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, list[Problem]]:
    """Return (bad image rows, bad annotation rows, problems).

    ``rejected_image_ids`` are images the builder already dropped; annotations of theirs are reported as skipped.
    """
    found_images = check_images(images)
    found_annotations = check_annotations(annotations, images, found_images.bad, categories, bbox_tolerance_px,
                                          rejected_image_ids)
    return found_images.bad, found_annotations.bad, found_images.problems + found_annotations.problems


def check_images(images: ImageTable) -> TableProblems:
    """Duplicate ids and file names, and file names that would leave the images folder."""
    found = TableProblems.of("images", images)
    if not len(images):
        return found
    unique_ids, first = np.unique(images.ids, return_index=True)

    def first_seen(row: int) -> int:
        return int(images.source_index[first[np.searchsorted(unique_ids, images.ids[row])]])

    found.add(np.flatnonzero(_later_duplicates(images.ids)), "id",
              lambda r: f"duplicate image id {images.ids[r]} (first at images[{first_seen(r)}])")
    names = np.array(images.file_names, dtype=object).astype(str)
    found.add(np.flatnonzero(_later_duplicates(names) & ~found.bad), "file_name",
              lambda r: f"duplicate file_name {images.file_names[r]!r}")
    if not outside_paths_allowed():  # an annotation file must not make the toolkit read other files
        outside = {row: file_name_problem(str(name)) for row, name in enumerate(images.file_names)}
        outside = {row: problem for row, problem in outside.items() if problem is not None}
        found.add(np.array(sorted(outside), dtype=np.int64), "file_name",
                  lambda r: f"{images.file_names[r]!r} {outside[int(r)]}: image paths must stay inside the images "
                  f"folder (set {OUTSIDE_PATHS_ENV}=1 for a dataset that needs them)")
    return found


def check_annotations(annotations: AnnotationTable, images: ImageTable, bad_images: np.ndarray,
                      categories: list[dict], bbox_tolerance_px: float = 1.0,
                      rejected_image_ids: np.ndarray | None = None) -> TableProblems:
    """Every annotation check: ids and references, boxes (and RLE sizes), areas, keypoints, polygons."""
    found = TableProblems.of("annotations", annotations)
    if not len(annotations):
        return found
    image_of = ImageOf.of(images, annotations)
    _check_references(found, annotations, images, bad_images, categories, image_of, rejected_image_ids)
    _check_boxes(found, annotations, image_of, bbox_tolerance_px)
    _check_areas(found, annotations)
    _check_keypoints(found, annotations)
    _check_polygons(found, annotations)
    return found


def _check_references(found: TableProblems, annotations: AnnotationTable, images: ImageTable, bad_images: np.ndarray,
                      categories: list[dict], image_of: ImageOf, rejected_image_ids: np.ndarray | None) -> None:
    """Duplicate ids; image ids that do not exist, were dropped by the builder or belong to a bad image; unknown
    categories."""
    found.add(np.flatnonzero(_later_duplicates(annotations.ids)), "id",
              lambda r: f"duplicate annotation id {annotations.ids[r]}")
    known = image_of.known
    rejected = np.zeros(len(annotations), dtype=bool)
    if rejected_image_ids is not None and len(rejected_image_ids):
        rejected = ~known & np.isin(annotations.image_ids, rejected_image_ids)
    found.add(np.flatnonzero(~known & ~rejected), "image_id",
              lambda r: f"refers to image id {annotations.image_ids[r]}, which does not exist")
    def skipped(row: int) -> str:
        return f"refers to image id {annotations.image_ids[row]}, which was skipped"

    found.add(np.flatnonzero(rejected), "image_id", skipped)
    if bad_images.any():
        unique_bad = np.setdiff1d(images.ids[bad_images], images.ids[~bad_images])
        found.add(np.flatnonzero(np.isin(annotations.image_ids, unique_bad) & known & ~found.bad), "image_id", skipped)
    category_ids = np.array([int(c["id"]) for c in categories], dtype=np.int64)
    found.add(np.flatnonzero(~np.isin(annotations.category_ids, category_ids)), "category_id",
              lambda r: f"unknown category id {annotations.category_ids[r]} (known: {category_ids.tolist()})")


def _check_boxes(found: TableProblems, annotations: AnnotationTable, image_of: ImageOf, tolerance_px: float) -> None:
    """Finite, non-zero boxes inside their image (within ``tolerance_px``), and RLE masks of the image's size."""
    boxes = annotations.bbox_xywh
    finite = np.isfinite(boxes).all(axis=1)
    found.add(np.flatnonzero(~finite), "bbox", lambda r: f"contains NaN or infinity: {boxes[r].tolist()}")
    with np.errstate(invalid="ignore"):
        zero = finite & ((boxes[:, 2] <= 0) | (boxes[:, 3] <= 0))
    found.add(np.flatnonzero(zero), "bbox", lambda r: f"zero-area box (w={boxes[r, 2]:g}, h={boxes[r, 3]:g})")
    if image_of.width is None:
        return
    width, height, known = image_of.width, image_of.height, image_of.known
    with np.errstate(invalid="ignore"):
        outside = finite & known & ((boxes[:, 0] < -tolerance_px) | (boxes[:, 1] < -tolerance_px)
                                    | (boxes[:, 0] + boxes[:, 2] > width + tolerance_px)
                                    | (boxes[:, 1] + boxes[:, 3] > height + tolerance_px))
    found.add(np.flatnonzero(outside), "bbox",
              lambda r: f"box {[round(float(v), 2) for v in boxes[r]]} extends outside the "
              f"{int(width[r])}x{int(height[r])} image")
    for row, rle in annotations.rles.items():
        if known[row] and rle["size"] != [int(height[row]), int(width[row])]:
            found.add(np.array([row]), "segmentation.size",
                      lambda r: f"RLE size {rle['size']} does not match the image's [height, width] "
                      f"[{int(height[r])}, {int(width[r])}]")


def _check_areas(found: TableProblems, annotations: AnnotationTable) -> None:
    area = annotations.area
    with np.errstate(invalid="ignore"):
        bad_area = ~np.isfinite(area) | (area < 0)
    found.add(np.flatnonzero(bad_area), "area", lambda r: f"expected a finite non-negative number, got {area[r]}")


def _check_keypoints(found: TableProblems, annotations: AnnotationTable) -> None:
    """Finite keypoints, visibility flags 0/1/2, and ``num_keypoints`` equal to the labelled count."""
    keypoints, has = annotations.keypoints, annotations.has_keypoints
    finite = np.isfinite(keypoints).all(axis=(1, 2))
    found.add(np.flatnonzero(has & ~finite), "keypoints", lambda r: "contains NaN or infinity")
    visibility = keypoints[:, :, 2]
    bad_visibility = has & finite & ~np.isin(visibility, (0, 1, 2)).all(axis=1)
    found.add(np.flatnonzero(bad_visibility), "keypoints",
              lambda r: f"visibility flags must be 0, 1 or 2, got {sorted(set(visibility[r].tolist()))}")
    labelled = (visibility > 0).sum(axis=1)
    mismatch = has & finite & ~bad_visibility & (labelled != annotations.num_keypoints)
    found.add(np.flatnonzero(mismatch), "num_keypoints",
              lambda r: f"is {annotations.num_keypoints[r]} but {labelled[r]} keypoints are labelled")


def _check_polygons(found: TableProblems, annotations: AnnotationTable) -> None:
    coords = annotations.polygon_coords
    nonfinite = np.flatnonzero(~np.isfinite(coords)) if coords.size else np.zeros(0, dtype=np.int64)
    if nonfinite.size:
        polygon_of = np.searchsorted(annotations.polygon_starts, nonfinite, side="right") - 1
        rows = np.unique(np.searchsorted(annotations.annotation_polygon_starts, polygon_of, side="right") - 1)
        found.add(rows, "segmentation", lambda r: "polygon contains NaN or infinity")
