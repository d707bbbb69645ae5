"""Turns COCO records into a :class:`CocoDataset`, checking every record on the way.

Checks happen in two places: structure (types, lengths) per record as it arrives, and values (NaN, zero-area
and out-of-image boxes, visibility flags, duplicate and dangling ids) vectorised over the whole table at the
end. Strict mode raises one :class:`AnnotationError` listing every problem; lenient mode drops the bad records
(and the annotations of dropped images) and keeps the problems in ``dataset.skipped``.
"""

from __future__ import annotations

from array import array
from typing import Any

import numpy as np

from amateur_drawings.coco.dataset import AnnotationTable, CocoDataset, ImageTable
from amateur_drawings.coco.problems import Problem, format_problems
from amateur_drawings.coco.schema import NUM_KEYPOINTS
from amateur_drawings.errors import AnnotationError
from amateur_drawings.safety.limits import MAX_IMAGE_PIXELS, MAX_SIDE_PX

_IMAGE_KEYS = {"id", "file_name", "width", "height"}
_ANNOTATION_KEYS = {"id", "image_id", "category_id", "bbox", "area", "iscrowd", "segmentation", "keypoints", "num_keypoints"}
_KEYPOINT_NUMBERS = NUM_KEYPOINTS * 3
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


def _is_int(value: Any) -> bool:
    """An integer (JSON's 3.0 counts, booleans do not) that fits the int64 columns."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return (isinstance(value, int) or value.is_integer()) and _INT64_MIN <= value <= _INT64_MAX


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _numbers(values: Any) -> array | None:
    """``values`` as an array of doubles, or None when it is not a flat list of numbers (JSON booleans pass as 0/1)."""
    if not isinstance(values, list):
        return None
    try:
        numbers = array("d", values)
    except (TypeError, OverflowError):  # OverflowError: an integer beyond any double
        return None
    return numbers


class DatasetBuilder:
    def __init__(self, source: str, bbox_tolerance_px: float = 1.0, require_keypoints: bool = False):
        self.source = source
        self.bbox_tolerance_px = bbox_tolerance_px
        self.require_keypoints = require_keypoints
        self.problems: list[Problem] = []
        self.info: dict = {}
        self.licenses: list = []
        self.categories: list[dict] = []
        #: Top-level keys other than COCO's, kept in ``info["_extra_sections"]`` of the dataset.
        self.extra_sections: dict[str, Any] = {}
        self._seen_sections: set[str] = set()
        # images
        self._image_ids = array("q")
        self._image_w = array("q")
        self._image_h = array("q")
        self._image_names: list[str] = []
        self._image_extras: list[dict | None] = []
        self._image_index = array("q")
        #: Ids of the images dropped by the structural checks, so their annotations are reported as skipped.
        self._rejected_image_ids = array("q")
        # annotations
        self._ids = array("q")
        self._image_of = array("q")
        self._category = array("q")
        self._bbox = array("d")
        self._area = array("d")
        self._iscrowd = array("b")
        self._num_kp = array("q")
        self._kp = array("d")
        self._has_kp = array("b")
        self._poly_coords = array("d")
        self._poly_starts = array("q", [0])
        self._ann_poly_starts = array("q", [0])
        self._rles: dict[int, dict] = {}
        self._extras: dict[int, dict] = {}
        self._ann_index = array("q")
        self._zero_kp = [0.0] * _KEYPOINT_NUMBERS

    # --- input ------------------------------------------------------------------------------------------------
    def add_section(self, key: str, value: Any) -> None:
        self._seen_sections.add(key)
        if key in ("images", "annotations"):
            # A list, or the streaming reader's iterator of records.
            if isinstance(value, (dict, str, int, float, bool)) or value is None:
                self._problem("file", None, key, f"expected a list, got {type(value).__name__}")
                return
            add = self.add_image if key == "images" else self.add_annotation
            for index, record in enumerate(value):
                if hasattr(record, "as_dict"):  # a lazy simdjson record from the fast reader
                    if key == "annotations":
                        self.add_annotation_lazy(index, record)
                        continue
                    record = record.as_dict()
                elif hasattr(record, "as_list"):  # a lazy simdjson array where a record should be
                    record = record.as_list()
                add(index, record)
        elif key == "categories":
            self.set_categories(value)
        elif key == "info":
            self.info = value if isinstance(value, dict) else {"value": value}
        elif key == "licenses":
            self.licenses = value if isinstance(value, list) else [value]
        else:
            self.extra_sections[key] = value

    def set_categories(self, value: Any) -> None:
        self._seen_sections.add("categories")
        if not isinstance(value, list):
            self._problem("file", None, "categories", f"expected a list, got {type(value).__name__}")
            return
        for index, category in enumerate(value):
            if not isinstance(category, dict) or not _is_int(category.get("id")):
                self._problem("categories", index, "id", "missing or not an integer")
                continue
            self.categories.append(category)

    def add_image(self, index: int, record: Any) -> None:
        # Fast path for the common, well-formed record; anything else takes the checked path below.
        if type(record) is dict:
            image_id, name = record.get("id"), record.get("file_name")
            width, height = record.get("width"), record.get("height")
            if (
                type(image_id) is int and type(width) is int and type(height) is int and type(name) is str and name
                and 0 < width <= MAX_SIDE_PX and 0 < height <= MAX_SIDE_PX and width * height <= MAX_IMAGE_PIXELS
                and _INT64_MIN <= image_id <= _INT64_MAX
            ):
                self._image_ids.append(image_id)
                self._image_w.append(width)
                self._image_h.append(height)
                self._image_names.append(name)
                self._image_extras.append(
                    {k: v for k, v in record.items() if k not in _IMAGE_KEYS} if len(record) > 4 else None
                )
                self._image_index.append(index)
                return
        if not isinstance(record, dict):
            self._problem("images", index, "", f"expected an object, got {type(record).__name__}")
            return
        image_id = record.get("id")
        record_id = int(image_id) if _is_int(image_id) else None
        bad = False
        if record_id is None:
            bad = self._problem("images", index, "id", f"missing or not an integer: {image_id!r}")
        name = record.get("file_name")
        if not isinstance(name, str) or not name:
            bad = self._problem("images", index, "file_name", f"missing or not a string: {name!r}", record_id)
        for key in ("width", "height"):
            value = record.get(key)
            if not _is_int(value) or value <= 0:
                bad = self._problem("images", index, key, f"expected a positive integer, got {value!r}", record_id)
            elif value > MAX_SIDE_PX:
                bad = self._problem("images", index, key, f"{int(value):,} px is above the limit of {MAX_SIDE_PX:,} "
                                    "px a side", record_id)
        if not bad and int(record["width"]) * int(record["height"]) > MAX_IMAGE_PIXELS:
            bad = self._problem("images", index, "width", f"{int(record['width'])}x{int(record['height'])} = "
                                f"{int(record['width']) * int(record['height']):,} pixels is above the limit of "
                                f"{MAX_IMAGE_PIXELS:,} (2^28)", record_id)
        if bad:
            if record_id is not None:
                self._rejected_image_ids.append(record_id)
            return
        self._image_ids.append(record_id)
        self._image_w.append(int(record["width"]))
        self._image_h.append(int(record["height"]))
        self._image_names.append(name)
        extra = {k: v for k, v in record.items() if k not in _IMAGE_KEYS}
        self._image_extras.append(extra or None)
        self._image_index.append(index)

    def add_annotation(self, index: int, record: Any) -> None:
        if not isinstance(record, dict):
            self._problem("annotations", index, "", f"expected an object, got {type(record).__name__}")
            return
        get = record.get
        ann_id = get("id")
        record_id = int(ann_id) if _is_int(ann_id) else None
        bad = False
        if record_id is None:
            bad = self._problem("annotations", index, "id", f"missing or not an integer: {ann_id!r}")
        for key in ("image_id", "category_id"):
            if not _is_int(get(key)):
                bad = self._problem("annotations", index, key, f"missing or not an integer: {get(key)!r}", record_id)
        bbox = get("bbox")
        bbox_numbers = _numbers(bbox)
        if bbox_numbers is None or len(bbox_numbers) != 4:
            bad = self._problem("annotations", index, "bbox", f"expected 4 numbers [x, y, w, h], got {_short(bbox)}", record_id)
        keypoints = get("keypoints")
        if keypoints is not None:
            if not isinstance(keypoints, list) or len(keypoints) != _KEYPOINT_NUMBERS:
                got = len(keypoints) if isinstance(keypoints, list) else type(keypoints).__name__
                bad = self._problem("annotations", index, "keypoints", f"expected {_KEYPOINT_NUMBERS} numbers, got {got}", record_id)
            else:
                keypoints = _numbers(keypoints)
                if keypoints is None:
                    bad = self._problem("annotations", index, "keypoints", "contains a value that is not a number", record_id)
        elif self.require_keypoints:
            bad = self._problem("annotations", index, "keypoints", "missing", record_id)
        num_kp = get("num_keypoints", None)
        if num_kp is not None and not _is_int(num_kp):
            bad = self._problem("annotations", index, "num_keypoints", f"not an integer: {num_kp!r}", record_id)
        area = get("area", None)
        if area is not None and not _is_number(area):
            bad = self._problem("annotations", index, "area", f"not a number: {area!r}", record_id)
        iscrowd = get("iscrowd", 0)
        if iscrowd not in (0, 1):
            bad = self._problem("annotations", index, "iscrowd", f"expected 0 or 1, got {iscrowd!r}", record_id)
        polygons, rle = self._check_segmentation(index, get("segmentation"), record_id)
        if polygons is None:
            bad = True
        if bad:
            return

        row = len(self._ids)
        self._ids.append(record_id)
        self._image_of.append(int(get("image_id")))
        self._category.append(int(get("category_id")))
        self._bbox.extend(bbox_numbers)
        # A missing area is the box area and a missing num_keypoints the count of labelled keypoints (COCO's meaning).
        self._area.append(float(area) if area is not None else bbox_numbers[2] * bbox_numbers[3])
        self._iscrowd.append(int(iscrowd))
        if keypoints is not None:
            self._kp.extend(keypoints)
            self._has_kp.append(1)
            self._num_kp.append(int(num_kp) if num_kp is not None else sum(1 for v in keypoints[2::3] if v > 0))
        else:
            self._kp.extend(self._zero_kp)
            self._has_kp.append(0)
            self._num_kp.append(0)
        for polygon in polygons:
            self._poly_coords.extend(polygon)
            self._poly_starts.append(len(self._poly_coords))
        self._ann_poly_starts.append(len(self._poly_starts) - 1)
        if rle is not None:
            self._rles[row] = rle
        extra = {k: v for k, v in record.items() if k not in _ANNOTATION_KEYS}
        if extra:
            self._extras[row] = extra
        self._ann_index.append(index)

    def add_annotation_lazy(self, index: int, record: Any) -> None:
        """Fast path for a well-formed record from the simdjson reader: numbers go to the columns as raw buffers,
        without a Python float per coordinate. Anything unusual takes the checked path of :meth:`add_annotation`.

        ``as_buffer`` flattens nested arrays (``[1, [2], 3, 4]`` passes the length checks below); the reader never
        hands over records holding such arrays (see ``io._SHORT_ARRAY``)."""
        try:
            ann_id, image_id, category_id = record["id"], record["image_id"], record["category_id"]
            bbox = record["bbox"]
            bbox_buffer = bytes(bbox.as_buffer(of_type="d"))
            if type(ann_id) is not int or type(image_id) is not int or type(category_id) is not int:
                raise ValueError
            if min(ann_id, image_id, category_id) < _INT64_MIN or max(ann_id, image_id, category_id) > _INT64_MAX:
                raise ValueError
            if len(bbox) != 4 or len(bbox_buffer) != 32:
                raise ValueError
            iscrowd = record.get("iscrowd", 0)
            area = record.get("area")
            if iscrowd not in (0, 1) or type(iscrowd) is not int or not (area is None or type(area) in (int, float)):
                raise ValueError
            keypoints_buffer = None
            num_kp = record.get("num_keypoints")
            if num_kp is not None and (type(num_kp) is not int or not 0 <= num_kp <= NUM_KEYPOINTS):
                raise ValueError
            keypoints = record.get("keypoints")
            segmentation = record.get("segmentation")
            # Extra keys (kept verbatim) take the checked path: count the known keys present.
            present = 4 + sum(v is not None for v in (area, num_kp, keypoints, segmentation)) + ("iscrowd" in record)
            if len(record) != present:
                raise ValueError
            if keypoints is not None:
                keypoints_buffer = bytes(keypoints.as_buffer(of_type="d"))
                if len(keypoints) != _KEYPOINT_NUMBERS or len(keypoints_buffer) != 8 * _KEYPOINT_NUMBERS:
                    raise ValueError
                if num_kp is None:
                    raise ValueError
            elif self.require_keypoints:
                raise ValueError
            polygon_buffers = []
            if segmentation is not None:
                if not hasattr(segmentation, "as_buffer"):  # an RLE object
                    raise ValueError
                for polygon in segmentation:
                    buffer = bytes(polygon.as_buffer(of_type="d"))
                    if len(buffer) != 8 * len(polygon) or len(polygon) < 6 or len(polygon) % 2:
                        raise ValueError
                    polygon_buffers.append(buffer)
        except (ValueError, TypeError, KeyError, AttributeError):
            self.add_annotation(index, record.as_dict() if hasattr(record, "as_dict") else record)
            return
        self._ids.append(ann_id)
        self._image_of.append(image_id)
        self._category.append(category_id)
        self._bbox.frombytes(bbox_buffer)
        self._area.append(float(area) if area is not None else self._bbox[-2] * self._bbox[-1])
        self._iscrowd.append(iscrowd)
        if keypoints_buffer is not None:
            self._kp.frombytes(keypoints_buffer)
            self._has_kp.append(1)
            self._num_kp.append(num_kp)
        else:
            self._kp.extend(self._zero_kp)
            self._has_kp.append(0)
            self._num_kp.append(0)
        for buffer in polygon_buffers:
            self._poly_coords.frombytes(buffer)
            self._poly_starts.append(len(self._poly_coords))
        self._ann_poly_starts.append(len(self._poly_starts) - 1)
        self._ann_index.append(index)

    def _check_segmentation(self, index: int, segmentation: Any, record_id: int | None):
        """Returns (polygons, rle); polygons is None when the segmentation is invalid."""
        if segmentation is None or segmentation == []:
            return [], None
        if isinstance(segmentation, dict):
            size, counts = segmentation.get("size"), segmentation.get("counts")
            if not (isinstance(size, list) and len(size) == 2 and all(_is_int(v) and v > 0 for v in size)):
                self._problem("annotations", index, "segmentation.size", f"expected [height, width], got {_short(size)}", record_id)
                return None, None
            if max(size) > MAX_SIDE_PX or int(size[0]) * int(size[1]) > MAX_IMAGE_PIXELS:
                self._problem("annotations", index, "segmentation.size", f"{_short(size)} is above the limits "
                              f"({MAX_SIDE_PX:,} px a side, {MAX_IMAGE_PIXELS:,} pixels)", record_id)
                return None, None
            if not isinstance(counts, (str, list)):
                self._problem("annotations", index, "segmentation.counts", f"expected a string or a list, got {type(counts).__name__}", record_id)
                return None, None
            return [], {"size": [int(size[0]), int(size[1])], "counts": counts}
        if not isinstance(segmentation, list):
            self._problem("annotations", index, "segmentation", f"expected polygons or RLE, got {type(segmentation).__name__}", record_id)
            return None, None
        polygons = []
        for number, polygon in enumerate(segmentation):
            field = f"segmentation[{number}]"
            polygon = _numbers(polygon)
            if polygon is None:
                self._problem("annotations", index, field, "expected a flat list of numbers", record_id)
                return None, None
            if len(polygon) % 2:
                self._problem("annotations", index, field, f"odd number of coordinates ({len(polygon)})", record_id)
                return None, None
            if len(polygon) < 6:
                self._problem("annotations", index, field, f"polygon with {len(polygon) // 2} point(s); at least 3 needed", record_id)
                return None, None
            polygons.append(polygon)
        return polygons, None

    def _problem(self, section: str, index: int | None, field: str, message: str, record_id: int | None = None) -> bool:
        self.problems.append(Problem(section, index, field, message, record_id))
        return True

    # --- output -----------------------------------------------------------------------------------------------
    def finish(self, lenient: bool = False) -> CocoDataset:
        for section in ("images", "annotations"):
            if section not in self._seen_sections:
                self._problem("file", None, section, "section missing")
        images = ImageTable(
            ids=np.frombuffer(self._image_ids, dtype=np.int64),
            widths=np.frombuffer(self._image_w, dtype=np.int64),
            heights=np.frombuffer(self._image_h, dtype=np.int64),
            file_names=self._image_names,
            extras=self._image_extras,
            source_index=np.frombuffer(self._image_index, dtype=np.int64),
        )
        n = len(self._ids)
        annotations = AnnotationTable(
            ids=np.frombuffer(self._ids, dtype=np.int64),
            image_ids=np.frombuffer(self._image_of, dtype=np.int64),
            category_ids=np.frombuffer(self._category, dtype=np.int64),
            bbox_xywh=np.frombuffer(self._bbox, dtype=np.float64).reshape(n, 4),
            area=np.frombuffer(self._area, dtype=np.float64),
            iscrowd=np.frombuffer(self._iscrowd, dtype=np.int8).astype(bool),
            num_keypoints=np.frombuffer(self._num_kp, dtype=np.int64),
            keypoints=np.frombuffer(self._kp, dtype=np.float64).reshape(n, NUM_KEYPOINTS, 3),
            has_keypoints=np.frombuffer(self._has_kp, dtype=np.int8).astype(bool),
            polygon_coords=np.frombuffer(self._poly_coords, dtype=np.float64),
            polygon_starts=np.frombuffer(self._poly_starts, dtype=np.int64),
            annotation_polygon_starts=np.frombuffer(self._ann_poly_starts, dtype=np.int64),
            rles=self._rles,
            extras=self._extras,
            source_index=np.frombuffer(self._ann_index, dtype=np.int64),
        )
        from amateur_drawings.coco.checks import check_tables

        bad_images, bad_annotations, problems = check_tables(
            images, annotations, self.categories, bbox_tolerance_px=self.bbox_tolerance_px,
            rejected_image_ids=np.frombuffer(self._rejected_image_ids, dtype=np.int64),
        )
        problems = self.problems + problems
        if not self.categories and "categories" in self._seen_sections:
            problems.append(Problem("file", None, "categories", "no valid category"))
        problems.sort(key=_problem_order)
        if problems and not lenient:
            raise AnnotationError(format_problems(self.source, problems), problems)
        if bad_images.any():
            images = images.take(np.flatnonzero(~bad_images))
        if bad_annotations.any():
            annotations = annotations.take(np.flatnonzero(~bad_annotations))
        info = self.info
        if self.extra_sections:
            info = {**info, "_extra_sections": {**info.get("_extra_sections", {}), **self.extra_sections}}
        return CocoDataset(images, annotations, self.categories, info, self.licenses, source=self.source, skipped=problems)


_SECTION_ORDER = {"file": 0, "categories": 1, "images": 2, "annotations": 3}


def _problem_order(problem: Problem) -> tuple:
    return (_SECTION_ORDER.get(problem.section, 9), -1 if problem.index is None else problem.index)


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
