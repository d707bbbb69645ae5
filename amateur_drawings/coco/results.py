"""Checks of a COCO *results* file (predictions) before anything scores it, record by record like annotations.

A results file is ``[{"image_id", "category_id", "score", "bbox" | "segmentation" | "keypoints"}, ...]``. Scoring a
malformed one gives a pycocotools traceback (a string bbox) or a wrong number (a NaN score sorts first and can
give mAP 1.0), so every record is checked first: types, finite numbers, known image and category ids, box and
keypoint lengths, polygon and RLE shapes. All problems are reported together, each naming the file, the record
and the field (``results[3].score: not a finite number (nan)``).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.coco.schema import NUM_KEYPOINTS
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import read_json_file

#: Problems listed in the error message (all are counted).
MAX_LISTED = 50
PREDICTION_KEYS = ("bbox", "segmentation", "keypoints")


class ResultsError(AmateurDrawingsError):
    """A COCO results file is unreadable or holds malformed records; ``problems`` lists every one."""

    def __init__(self, message: str, problems: list[str] | None = None):
        super().__init__(message)
        self.problems = list(problems or [])


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _finite_numbers(value, length: int | None = None) -> str | None:
    """Why ``value`` is not a list of finite numbers (of ``length``), or None."""
    if not isinstance(value, list):
        return f"expected a list of numbers, got {type(value).__name__} {_short(value)}"
    if length is not None and len(value) != length:
        return f"expected {length} numbers, got {len(value)}"
    bad = [v for v in value if not _is_number(v) or not math.isfinite(v)]
    if bad:
        return f"holds {len(bad)} value(s) that are not finite numbers, e.g. {_short(bad[0])}"
    return None


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _segmentation_problem(value) -> str | None:
    if isinstance(value, list):
        for number, polygon in enumerate(value):
            problem = _finite_numbers(polygon)
            if problem:
                return f"polygon {number} {problem}"
            if len(polygon) < 6 or len(polygon) % 2:
                return f"polygon {number} has {len(polygon)} coordinates; expected an even number, at least 6"
        return None
    if isinstance(value, dict):
        size, counts = value.get("size"), value.get("counts")
        if not (isinstance(size, list) and len(size) == 2 and all(_is_int(v) and v > 0 for v in size)):
            return f"RLE size must be [height, width] positive integers, got {_short(size)}"
        if isinstance(counts, str):
            return None
        if isinstance(counts, list) and all(_is_int(v) and v >= 0 for v in counts):
            if sum(counts) != size[0] * size[1]:
                return f"RLE counts sum to {sum(counts)}, not height x width = {size[0] * size[1]}"
            return None
        return f"RLE counts must be a string or a list of non-negative integers, got {_short(counts)}"
    return f"expected polygons (a list) or an RLE (an object), got {type(value).__name__} {_short(value)}"


def check_result_records(results, dataset: CocoDataset, source: str) -> list[str]:
    """Every problem of the records in ``results`` (a parsed results file) against ``dataset``; empty when valid."""
    if not isinstance(results, list):
        return [f"{source}: a COCO results file is a JSON list of objects, got {type(results).__name__}"]
    category_ids = {int(c["id"]) for c in dataset.categories}
    problems: list[str] = []
    for index, record in enumerate(results):
        where = f"{source}: results[{index}]"
        if not isinstance(record, dict):
            problems.append(f"{where}: expected an object, got {type(record).__name__} {_short(record)}")
            continue
        for key in ("image_id", "category_id", "score"):
            if key not in record:
                problems.append(f"{where}.{key}: missing")
        image_id = record.get("image_id")
        if "image_id" in record:
            if not _is_int(image_id):
                problems.append(f"{where}.image_id: expected an integer, got {_short(image_id)}")
            elif not dataset.has_image(image_id):
                problems.append(f"{where}.image_id: {image_id} is not in the ground truth")
        category_id = record.get("category_id")
        if "category_id" in record:
            if not _is_int(category_id):
                problems.append(f"{where}.category_id: expected an integer, got {_short(category_id)}")
            elif category_id not in category_ids:
                problems.append(f"{where}.category_id: {category_id} is not a ground-truth category "
                                f"({sorted(category_ids)})")
        score = record.get("score")
        if "score" in record and not (_is_number(score) and math.isfinite(score)):
            problems.append(f"{where}.score: not a finite number ({_short(score)})")
        present = [key for key in PREDICTION_KEYS if key in record]
        if not present:
            problems.append(f"{where}: no prediction (none of {', '.join(PREDICTION_KEYS)})")
        if "bbox" in record:
            problem = _finite_numbers(record["bbox"], 4)
            if problem is None and (record["bbox"][2] < 0 or record["bbox"][3] < 0):
                problem = f"width and height must not be negative, got {record['bbox']}"
            if problem:
                problems.append(f"{where}.bbox: {problem}")
        if "keypoints" in record:
            problem = _finite_numbers(record["keypoints"], 3 * NUM_KEYPOINTS)
            if problem:
                problems.append(f"{where}.keypoints: {problem}")
        if "segmentation" in record:
            problem = _segmentation_problem(record["segmentation"])
            if problem:
                problems.append(f"{where}.segmentation: {problem}")
    return problems


def read_results_json(path: str | os.PathLike, error: type[AmateurDrawingsError] = ResultsError):
    """The parsed JSON of a results file, unchecked; a missing or unparsable file raises ``error`` naming it."""
    return read_json_file(path, "results file", error)


def load_result_records(path: str | os.PathLike, dataset: CocoDataset) -> list[dict]:
    """The records of a results file, after :func:`check_result_records`; a :class:`ResultsError` lists every
    problem otherwise."""
    path = Path(path)
    results = read_results_json(path)
    problems = check_result_records(results, dataset, str(path))
    if problems:
        listed = problems[:MAX_LISTED]
        more = [f"  ... and {len(problems) - MAX_LISTED} more"] if len(problems) > MAX_LISTED else []
        raise ResultsError("\n".join([f"{path}: {len(problems)} problem(s) in the results file",
                                      *(f"  {p}" for p in listed), *more]), problems)
    return results
