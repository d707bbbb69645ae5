"""Whole-dataset operations: subset and merge. Both return new datasets; inputs are never changed."""

from __future__ import annotations

from collections import Counter
from typing import Sequence

import numpy as np

from amateur_drawings.coco.dataset import AnnotationTable, CocoDataset, ImageTable
from amateur_drawings.errors import AnnotationError


def subset(dataset: CocoDataset, image_ids: Sequence[int]) -> CocoDataset:
    """The given images, in the given order, with all their annotations."""
    missing = [int(i) for i in image_ids if not dataset.has_image(i)]
    if missing:
        shown = ", ".join(str(i) for i in missing[:10])
        raise AnnotationError(f"{dataset.source}: {len(missing)} image id(s) not in the dataset: {shown}")
    # A repeated id would repeat image and annotation ids (and the row-keyed RLE and extras of all but one copy).
    repeated = [image_id for image_id, count in Counter(int(i) for i in image_ids).items() if count > 1]
    if repeated:
        shown = ", ".join(str(i) for i in repeated[:10])
        raise AnnotationError(f"{dataset.source}: {len(repeated)} image id(s) repeated in the subset: {shown}")
    image_rows = np.array([dataset.image_row(i) for i in image_ids], dtype=np.int64)
    annotation_rows = np.concatenate(
        [dataset.annotation_rows(i) for i in image_ids] or [np.zeros(0, dtype=np.int64)]
    ).astype(np.int64)
    return CocoDataset(
        dataset.images.take(image_rows),
        dataset.annotations.take(annotation_rows),
        dataset.categories,
        dataset.info,
        dataset.licenses,
        source=f"{dataset.source} (subset of {len(image_rows)} images)",
    )


def _check_unique_file_names(datasets: Sequence[CocoDataset], tables: Sequence) -> None:
    owner: dict[str, int] = {}
    for position, table in enumerate(tables):
        for name in table.file_names:
            first = owner.setdefault(name, position)
            if first != position:
                raise AnnotationError(
                    f"merge: images[].file_name {name!r} is in both {datasets[first].source or f'input {first}'} "
                    f"and {datasets[position].source or f'input {position}'}; give file_name_prefixes (e.g. each "
                    "input's image folder) so the merged file names distinct files")


def merge(datasets: Sequence[CocoDataset], renumber: bool = True,
          file_name_prefixes: Sequence[str] | None = None) -> CocoDataset:
    """Concatenate datasets that share the same categories.

    With ``renumber`` (default) image and annotation ids are renumbered 1..N in merge order (annotations follow
    their images); without it, ids must already be unique across the inputs. ``file_name_prefixes`` (one per
    input, e.g. its image folder relative to the merged file) are prepended to the inputs' ``file_name`` values.
    Two images with the same resulting ``file_name`` would be one file on disk: that is refused, naming both inputs.
    """
    if not datasets:
        raise AnnotationError("merge: no datasets given")
    if file_name_prefixes is not None and len(file_name_prefixes) != len(datasets):
        raise AnnotationError(f"merge: {len(file_name_prefixes)} file_name_prefixes for {len(datasets)} datasets")
    # Annotations keep their category ids, so the category entries (ids, names, keypoint order) must be equal.
    reference = _sorted_categories(datasets[0].categories)
    for dataset in datasets[1:]:
        if _sorted_categories(dataset.categories) != reference:
            ours, theirs = _id_names(dataset.categories), _id_names(datasets[0].categories)
            detail = f"{ours} vs {theirs}" if ours != theirs else f"same ids and names {ours}, other fields differ"
            raise AnnotationError(
                f"merge: the categories of {dataset.source} differ from those of {datasets[0].source} ({detail})"
            )
    image_tables, annotation_tables = [], []
    next_image_id, next_annotation_id = 1, 1
    for dataset in datasets:
        images = dataset.images.take(np.arange(len(dataset.images)))
        annotations = dataset.annotations.take(np.arange(len(dataset.annotations)))
        if renumber:
            new_ids = np.arange(next_image_id, next_image_id + len(images), dtype=np.int64)
            order = np.argsort(images.ids)
            annotations.image_ids = new_ids[order][np.searchsorted(images.ids[order], annotations.image_ids)]
            images.ids = new_ids
            annotations.ids = np.arange(next_annotation_id, next_annotation_id + len(annotations), dtype=np.int64)
            next_image_id += len(images)
            next_annotation_id += len(annotations)
        if file_name_prefixes is not None:
            images.file_names = [file_name_prefixes[len(image_tables)] + name for name in images.file_names]
        image_tables.append(images)
        annotation_tables.append(annotations)
    _check_unique_file_names(datasets, image_tables)
    merged_images = _concat_images(image_tables)
    merged_annotations = _concat_annotations(annotation_tables)
    for label, ids in (("image", merged_images.ids), ("annotation", merged_annotations.ids)):
        unique, counts = np.unique(ids, return_counts=True)
        if (counts > 1).any():
            raise AnnotationError(
                f"merge: duplicate {label} ids across inputs (e.g. {unique[counts > 1][:5].tolist()}); "
                "merge with renumber=True"
            )
    return CocoDataset(
        merged_images,
        merged_annotations,
        datasets[0].categories,
        {"description": "merged", "sources": [d.source for d in datasets]},
        datasets[0].licenses,
        source="merged(" + ", ".join(d.source for d in datasets) + ")",
    )


def _sorted_categories(categories: list[dict]) -> list[dict]:
    return sorted(categories, key=lambda category: int(category["id"]))


def _id_names(categories: list[dict]) -> list[tuple[int, str]]:
    return [(int(c["id"]), c.get("name", "")) for c in _sorted_categories(categories)]


def _concat_images(tables: list[ImageTable]) -> ImageTable:
    return ImageTable(
        ids=np.concatenate([t.ids for t in tables]),
        widths=np.concatenate([t.widths for t in tables]),
        heights=np.concatenate([t.heights for t in tables]),
        file_names=[name for t in tables for name in t.file_names],
        extras=[extra for t in tables for extra in t.extras],
        source_index=np.concatenate([t.source_index for t in tables]),
    )


def _concat_annotations(tables: list[AnnotationTable]) -> AnnotationTable:
    rles, extras = {}, {}
    polygon_starts, annotation_starts = [np.zeros(1, dtype=np.int64)], [np.zeros(1, dtype=np.int64)]
    row_offset = coord_offset = polygon_offset = 0
    for t in tables:
        rles.update({row + row_offset: rle for row, rle in t.rles.items()})
        extras.update({row + row_offset: extra for row, extra in t.extras.items()})
        polygon_starts.append(t.polygon_starts[1:] + coord_offset)
        annotation_starts.append(t.annotation_polygon_starts[1:] + polygon_offset)
        row_offset += len(t)
        coord_offset += len(t.polygon_coords)
        polygon_offset += len(t.polygon_starts) - 1
    return AnnotationTable(
        ids=np.concatenate([t.ids for t in tables]),
        image_ids=np.concatenate([t.image_ids for t in tables]),
        category_ids=np.concatenate([t.category_ids for t in tables]),
        bbox_xywh=np.concatenate([t.bbox_xywh for t in tables]),
        area=np.concatenate([t.area for t in tables]),
        iscrowd=np.concatenate([t.iscrowd for t in tables]),
        num_keypoints=np.concatenate([t.num_keypoints for t in tables]),
        keypoints=np.concatenate([t.keypoints for t in tables]),
        has_keypoints=np.concatenate([t.has_keypoints for t in tables]),
        polygon_coords=np.concatenate([t.polygon_coords for t in tables]),
        polygon_starts=np.concatenate(polygon_starts),
        annotation_polygon_starts=np.concatenate(annotation_starts),
        rles=rles,
        extras=extras,
        source_index=np.concatenate([t.source_index for t in tables]),
    )
