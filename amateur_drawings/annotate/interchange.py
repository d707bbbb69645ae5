"""What Label Studio's JSON tasks (:mod:`~amateur_drawings.annotate.labelstudio`) and CVAT's XML
(:mod:`~amateur_drawings.annotate.cvat`) share: a COCO annotation as a *figure* (box, polygons or mask, keypoints), the
side record of what neither tool models, the checked dataset rebuilt from what an import read, and the checks of
the untrusted values a file holds. What maps to what:

- box: Label Studio ``rectanglelabels`` (percent of the image, as Label Studio stores them); CVAT ``<box>``
  (``xtl, ytl, xbr, ybr`` pixels).
- mask: a polygon segmentation becomes Label Studio ``polygonlabels`` / CVAT ``<polygon>`` (one per COCO
  polygon, vertices unchanged); an RLE segmentation becomes Label Studio ``brushlabels`` in Label Studio's own RLE
  (:func:`~amateur_drawings.annotate.labelstudio.label_studio_rle_encode`, the "rle-pack" bit stream over the RGBA raster) / a CVAT ``<mask>`` (run lengths
  over the mask's box, row-major, background first). Both are exact: a polygon comes back as the same vertices, an
  RLE mask as the same pixels (written back as compressed COCO RLE).
- keypoints: Label Studio ``keypointlabels`` (one region per labelled joint; a hidden joint, visibility 1, carries
  ``meta.text = ["hidden"]``); CVAT ``<skeleton>`` of ``<points>`` (``occluded="1"`` for hidden, ``outside="1"``
  for unlabelled). The reader also takes one top-level ``<points>`` per joint, labelled with its name and joined to
  its figure by ``group_id`` (or, without one, to the image's only figure): the form datumaro writes, which has no
  skeletons.
- which regions make one figure: Label Studio ``parentID`` (the box's region id, ``a<annotation id>``); CVAT
  ``group_id`` (the annotation id).
- what neither tool models (image and annotation ids, ``area``, ``iscrowd``, extra keys such as ``attributes``
  and ``edits``, info, licenses, categories) travels in Label Studio task ``data.coco`` and in a CVAT
  ``<meta><coco>`` JSON element, and comes back unchanged. A file made in those tools without them still imports:
  ids are then numbered from 1 and ``area`` is the mask's pixel count.

Coordinates come back rounded to 6 decimals (Label Studio's percentages do not invert exactly in floating point).
"""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np

from amateur_drawings.annotate.records import AnnotateError
from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco.masks import mask_to_rle, polygons_to_mask, rle_to_mask
from amateur_drawings.coco.schema import KEYPOINT_NAMES, category_dict
from amateur_drawings.errors import AnnotationError
from amateur_drawings.safety.limits import check_image_size

DIGITS = 6
#: Annotation keys the two formats carry themselves; the rest travel in the ``coco`` side record.
_CARRIED = ("bbox", "segmentation", "keypoints")


def rounded(value: float) -> int | float:
    value = round(float(value), DIGITS)
    return int(value) if value.is_integer() else value


# --- figures: the common middle of both formats --------------------------------------------------------------
def coco_figures(dataset: CocoDataset, image_id: int) -> Iterator[tuple[dict, dict]]:
    """``(annotation dict, figure)`` per annotation; figure = bbox, polygons or mask, keypoints ``(17, 3)``."""
    image = dataset.image(image_id)
    for row in dataset.annotation_rows(image_id):
        record = dataset.annotation_dict(int(row))
        segmentation = record.get("segmentation")
        figure = {"bbox": [float(v) for v in record["bbox"]], "polygons": None, "mask": None,
                  "keypoints": None if record.get("keypoints") is None
                  else np.asarray(record["keypoints"], float).reshape(-1, 3)}
        if isinstance(segmentation, dict):
            figure["mask"] = rle_to_mask(segmentation)
        elif segmentation:
            figure["polygons"] = [np.asarray(p, float) for p in segmentation]
        if figure["mask"] is not None and figure["mask"].shape != (image.height, image.width):
            raise AnnotateError(f"{dataset.source}: annotation {record['id']}: RLE size {figure['mask'].shape} is not "
                                f"the image's {image.height}x{image.width}")
        yield record, figure


def side_record(dataset: CocoDataset) -> dict:
    return {"info": dataset.info, "licenses": dataset.licenses, "categories": dataset.categories}


def annotation_side_record(record: dict) -> dict:
    side = {k: v for k, v in record.items() if k not in _CARRIED}
    side["has_keypoints"] = record.get("keypoints") is not None
    return side


def rebuild_dataset(images: list[dict], figures: list[tuple[int, dict, dict | None]], side: dict | None,
             source: str, hint: str | None = None) -> CocoDataset:
    """A checked dataset from image records and ``(image id, figure, annotation side record)`` triples; its
    problems, when it has any, carry ``hint`` (what to correct where) instead of the CLI's `data validate` one."""
    annotations = []
    for _, _, annotation_side in figures:
        if annotation_side and "id" in annotation_side and (isinstance(annotation_side["id"], bool)
                                                            or not isinstance(annotation_side["id"], int)):
            raise AnnotateError(f"{source}: the coco side record's annotation id {annotation_side['id']!r} is not an "
                                f"integer")
    used_ids = {int(s["id"]) for _, _, s in figures if s and "id" in s}
    next_id = 1
    sizes = {}
    for number, image in enumerate(images):
        if not isinstance(image, dict):
            raise AnnotateError(f"{source}: image {number}: the coco side record is not an object")
        width, height = check_image_size(image.get("width"), image.get("height"), f"{source}: image {number}")
        if isinstance(image.get("id"), bool) or not isinstance(image.get("id"), int):
            raise AnnotateError(f"{source}: image {number}: id {str(image.get('id'))[:40]!r} is not an integer")
        sizes[image.get("id")] = (height, width)
    for image_id, figure, annotation_side in figures:
        height, width = sizes[image_id]
        record = dict(annotation_side or {})
        has_keypoints = record.pop("has_keypoints", figure["keypoints"] is not None)
        if "id" not in record:
            while next_id in used_ids:
                next_id += 1
            record["id"] = next_id
            used_ids.add(next_id)
        record.setdefault("image_id", image_id)
        record.setdefault("category_id", 1)
        record.setdefault("iscrowd", 0)
        record["bbox"] = [rounded(v) for v in figure["bbox"]]
        if figure["mask"] is not None:  # the readers hand masks over as compressed RLE (one raster at a time)
            record["segmentation"] = figure["mask"] if isinstance(figure["mask"], dict) else mask_to_rle(figure["mask"])
            mask = rle_to_mask(record["segmentation"])
        else:
            polygons = [[rounded(v) for v in p] for p in (figure["polygons"] or [])]
            record["segmentation"] = polygons
            mask = polygons_to_mask(polygons, height, width) if polygons else np.zeros((height, width), bool)
        record.setdefault("area", int(mask.sum()))
        if has_keypoints:
            keypoints = figure["keypoints"] if figure["keypoints"] is not None else np.zeros((len(KEYPOINT_NAMES), 3))
            record["keypoints"] = [rounded(v) for v in np.asarray(keypoints).reshape(-1)]
            record.setdefault("num_keypoints", int((np.asarray(keypoints)[:, 2] > 0).sum()))
        annotations.append(record)
    coco = {"info": {}, "licenses": [], "categories": [category_dict()]}
    coco.update({k: v for k, v in (side or {}).items() if k in ("info", "licenses", "categories")})
    coco["images"], coco["annotations"] = images, annotations
    try:
        return CocoDataset.from_dict(coco, source=source)
    except AnnotationError as error:
        if not error.problems or hint is None:
            raise
        raise AnnotationError(str(error), error.problems, hint=hint) from None


# --- checks of a file's values ----------------------------------------------------------------------------
def compress_masks(figures) -> None:
    """Each figure's raster mask as compressed RLE, once its image is read: a file of many images then holds one
    image's rasters at a time, not every figure's."""
    for figure in figures:
        if isinstance(figure["mask"], np.ndarray):
            figure["mask"] = mask_to_rle(figure["mask"])


def as_mapping(value: object, where: str) -> dict:
    """``value`` when it is a JSON object, ``{}`` when it is missing (null); else :class:`AnnotateError`."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise AnnotateError(f"{where}: expected an object, got {type(value).__name__}")
    return value


def as_sequence(value: object, where: str) -> list:
    if value is None:
        return []
    if not isinstance(value, list):
        raise AnnotateError(f"{where}: expected a list, got {type(value).__name__}")
    return value


def finite_number(value: object, where: str) -> float:
    try:
        number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
    except OverflowError:  # an integer beyond any double
        number = math.nan
    if not math.isfinite(number):
        raise AnnotateError(f"{where}: expected a finite number, got {str(value)[:60]!r}")
    return number


def check_inside(x: float, y: float, width: int, height: int, where: str, tolerance: float = 1.0) -> None:
    """Out-of-frame geometry is refused, never moved (``tolerance`` px of rounding allowed)."""
    if not (-tolerance <= x <= width + tolerance and -tolerance <= y <= height + tolerance):
        raise AnnotateError(f"{where}: ({x:g}, {y:g}) is outside the {width}x{height} image")
