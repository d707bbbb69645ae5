"""Value checks over whole tables (vectorised; Python loops only over the records that fail)."""

from __future__ import annotations

import numpy as np

from amateur_drawings.coco.dataset import AnnotationTable, ImageTable
from amateur_drawings.coco.problems import Problem
from amateur_drawings.images.load import OUTSIDE_PATHS_ENV, file_name_problem, outside_paths_allowed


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
    problems: list[Problem] = []
    bad_images = np.zeros(len(images), dtype=bool)
    bad = np.zeros(len(annotations), dtype=bool)

    def image_problem(rows: np.ndarray, field: str, message) -> None:
        for row in rows:
            problems.append(Problem("images", int(images.source_index[row]), field, message(row), int(images.ids[row])))
        bad_images[rows] = True

    def annotation_problem(rows: np.ndarray, field: str, message) -> None:
        for row in rows:
            problems.append(
                Problem("annotations", int(annotations.source_index[row]), field, message(row), int(annotations.ids[row]))
            )
        bad[rows] = True

    # --- images ---
    if len(images):
        unique_ids, first = np.unique(images.ids, return_index=True)

        def first_seen(row) -> int:
            return int(images.source_index[first[np.searchsorted(unique_ids, images.ids[row])]])

        image_problem(
            np.flatnonzero(_later_duplicates(images.ids)),
            "id",
            lambda r: f"duplicate image id {images.ids[r]} (first at images[{first_seen(r)}])",
        )
    names = np.array(images.file_names, dtype=object)
    if len(names):
        duplicate_names = np.flatnonzero(_later_duplicates(names.astype(str)) & ~bad_images)
        image_problem(duplicate_names, "file_name", lambda r: f"duplicate file_name {images.file_names[r]!r}")
        if not outside_paths_allowed():  # an annotation file must not make the toolkit read other files
            outside = {row: file_name_problem(str(name)) for row, name in enumerate(images.file_names)}
            outside = {row: problem for row, problem in outside.items() if problem is not None}
            image_problem(np.array(sorted(outside), dtype=np.int64), "file_name",
                          lambda r: f"{images.file_names[r]!r} {outside[int(r)]}: image paths must stay inside "
                          f"the images folder (set {OUTSIDE_PATHS_ENV}=1 for a dataset that needs them)")

    if not len(annotations):
        return bad_images, bad, problems

    # --- annotations: identities and references ---
    duplicate_ann = np.flatnonzero(_later_duplicates(annotations.ids))
    annotation_problem(duplicate_ann, "id", lambda r: f"duplicate annotation id {annotations.ids[r]}")

    image_ids_sorted = np.sort(images.ids)
    position = np.searchsorted(image_ids_sorted, annotations.image_ids)
    position = np.clip(position, 0, max(len(image_ids_sorted) - 1, 0))
    if len(image_ids_sorted):
        known = image_ids_sorted[position] == annotations.image_ids
    else:
        known = np.zeros(len(annotations), dtype=bool)
    rejected = np.zeros(len(annotations), dtype=bool)
    if rejected_image_ids is not None and len(rejected_image_ids):
        rejected = ~known & np.isin(annotations.image_ids, rejected_image_ids)
    annotation_problem(
        np.flatnonzero(~known & ~rejected),
        "image_id",
        lambda r: f"refers to image id {annotations.image_ids[r]}, which does not exist",
    )
    annotation_problem(
        np.flatnonzero(rejected), "image_id", lambda r: f"refers to image id {annotations.image_ids[r]}, which was skipped"
    )
    if bad_images.any():
        skipped_ids = images.ids[bad_images]
        unique_bad = np.setdiff1d(skipped_ids, images.ids[~bad_images])
        refers_to_skipped = np.isin(annotations.image_ids, unique_bad) & known
        annotation_problem(
            np.flatnonzero(refers_to_skipped & ~bad),
            "image_id",
            lambda r: f"refers to image id {annotations.image_ids[r]}, which was skipped",
        )
    category_ids = np.array([int(c["id"]) for c in categories], dtype=np.int64)
    annotation_problem(
        np.flatnonzero(~np.isin(annotations.category_ids, category_ids)),
        "category_id",
        lambda r: f"unknown category id {annotations.category_ids[r]} (known: {category_ids.tolist()})",
    )

    # --- boxes ---
    boxes = annotations.bbox_xywh
    finite = np.isfinite(boxes).all(axis=1)
    annotation_problem(np.flatnonzero(~finite), "bbox", lambda r: f"contains NaN or infinity: {boxes[r].tolist()}")
    with np.errstate(invalid="ignore"):
        zero = finite & ((boxes[:, 2] <= 0) | (boxes[:, 3] <= 0))
    annotation_problem(np.flatnonzero(zero), "bbox", lambda r: f"zero-area box (w={boxes[r, 2]:g}, h={boxes[r, 3]:g})")
    if len(images):
        image_row = np.argsort(images.ids, kind="stable")[position]
        width = images.widths[image_row].astype(np.float64)
        height = images.heights[image_row].astype(np.float64)
        tol = bbox_tolerance_px
        with np.errstate(invalid="ignore"):
            outside = finite & known & (
                (boxes[:, 0] < -tol)
                | (boxes[:, 1] < -tol)
                | (boxes[:, 0] + boxes[:, 2] > width + tol)
                | (boxes[:, 1] + boxes[:, 3] > height + tol)
            )
        annotation_problem(
            np.flatnonzero(outside),
            "bbox",
            lambda r: f"box {[round(float(v), 2) for v in boxes[r]]} extends outside the "
            f"{int(width[r])}x{int(height[r])} image",
        )
        # RLE size must match the image.
        for row, rle in annotations.rles.items():
            if known[row] and rle["size"] != [int(height[row]), int(width[row])]:
                annotation_problem(
                    np.array([row]),
                    "segmentation.size",
                    lambda r: f"RLE size {rle['size']} does not match the image's [height, width] "
                    f"[{int(height[r])}, {int(width[r])}]",
                )

    # --- area ---
    area = annotations.area
    with np.errstate(invalid="ignore"):
        bad_area = ~np.isfinite(area) | (area < 0)
    annotation_problem(np.flatnonzero(bad_area), "area", lambda r: f"expected a finite non-negative number, got {area[r]}")

    # --- keypoints ---
    keypoints = annotations.keypoints
    has = annotations.has_keypoints
    kp_finite = np.isfinite(keypoints).all(axis=(1, 2))
    annotation_problem(np.flatnonzero(has & ~kp_finite), "keypoints", lambda r: "contains NaN or infinity")
    visibility = keypoints[:, :, 2]
    bad_visibility = has & kp_finite & ~np.isin(visibility, (0, 1, 2)).all(axis=1)
    annotation_problem(
        np.flatnonzero(bad_visibility),
        "keypoints",
        lambda r: f"visibility flags must be 0, 1 or 2, got {sorted(set(visibility[r].tolist()))}",
    )
    labelled = (visibility > 0).sum(axis=1)
    mismatch = has & kp_finite & ~bad_visibility & (labelled != annotations.num_keypoints)
    annotation_problem(
        np.flatnonzero(mismatch),
        "num_keypoints",
        lambda r: f"is {annotations.num_keypoints[r]} but {labelled[r]} keypoints are labelled",
    )

    # --- polygons ---
    coords = annotations.polygon_coords
    if coords.size:
        nonfinite = np.flatnonzero(~np.isfinite(coords))
        if nonfinite.size:
            polygon_of = np.searchsorted(annotations.polygon_starts, nonfinite, side="right") - 1
            rows = np.unique(np.searchsorted(annotations.annotation_polygon_starts, polygon_of, side="right") - 1)
            annotation_problem(rows, "segmentation", lambda r: "polygon contains NaN or infinity")
    return bad_images, bad, problems
