"""Tests of the checks in amateur_drawings.coco (builder + checks): every problem is found and located, strict mode
lists them all, lenient mode drops exactly the bad records and reports why.

Every case runs through three loaders: ``CocoDataset.from_dict`` (the checked Python path), ``load_coco`` with the
default block size (simdjson fast path) and ``load_coco`` with 64-character blocks (records cut across reads).
"""

from __future__ import annotations

import json
from typing import Callable

import pytest

from amateur_drawings.coco import CocoDataset, load_coco, write_skip_report
from amateur_drawings.coco.problems import Problem
from amateur_drawings.errors import AnnotationError

NAN, INF = float("nan"), float("inf")
IMAGE_IDS = [1, 2, 3]
ANNOTATION_IDS = [10, 20, 30, 31]


@pytest.fixture(params=["from_dict", "file", "file_small_blocks"])
def load(request, write_coco, set_block_chars) -> Callable[..., CocoDataset]:
    def load(coco: dict, lenient: bool = False, **options) -> CocoDataset:
        if request.param == "from_dict":
            return CocoDataset.from_dict(coco, source="memory.json", lenient=lenient, **options)
        if request.param == "file_small_blocks":
            set_block_chars(64)
        return load_coco(write_coco(coco), lenient=lenient, **options)

    return load


def setter(*path_and_value):
    """A mutation that sets ``coco[path...] = value``."""
    *path, value = path_and_value

    def mutate(coco: dict) -> None:
        target = coco
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return mutate


def deleter(*path):
    def mutate(coco: dict) -> None:
        target = coco
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return mutate


def appender(*path_and_value):
    *path, value = path_and_value

    def mutate(coco: dict) -> None:
        target = coco
        for key in path:
            target = target[key]
        target.append(value)

    return mutate


def shorten_keypoints(coco: dict) -> None:
    del coco["annotations"][0]["keypoints"][-3:]


def add_duplicate_image(coco: dict) -> None:
    coco["images"].append({"id": 1, "file_name": "another.png", "width": 10, "height": 10})


def bump_num_keypoints(coco: dict) -> None:
    coco["annotations"][1]["num_keypoints"] += 1


def num_keypoints_without_keypoints(value):
    def mutate(coco: dict) -> None:
        del coco["annotations"][0]["keypoints"]  # annotation 0 has polygons and no extra keys: the fast path
        coco["annotations"][0]["num_keypoints"] = value

    return mutate


# (mutation, expected problems as "location: message" prefixes, kept image ids, kept annotation ids)
CASES = {
    "keypoints_48_numbers": (
        shorten_keypoints, ["annotations[0].keypoints: expected 51 numbers, got 48"], IMAGE_IDS, [20, 30, 31]),
    "keypoints_not_a_list": (
        setter("annotations", 1, "keypoints", 5), ["annotations[1].keypoints: expected 51 numbers, got int"],
        IMAGE_IDS, [10, 30, 31]),
    "keypoints_with_a_string": (
        setter("annotations", 0, "keypoints", 4, "x"),
        ["annotations[0].keypoints: contains a value that is not a number"], IMAGE_IDS, [20, 30, 31]),
    "keypoints_with_a_nested_number": (
        setter("annotations", 0, "keypoints", 4, [50]),
        ["annotations[0].keypoints: contains a value that is not a number"], IMAGE_IDS, [20, 30, 31]),
    "dangling_image_id": (
        setter("annotations", 1, "image_id", 999),
        ["annotations[1].image_id: refers to image id 999, which does not exist"], IMAGE_IDS, [10, 30, 31]),
    "duplicate_image_id": (
        add_duplicate_image, ["images[3].id: duplicate image id 1 (first at images[0])"], IMAGE_IDS, ANNOTATION_IDS),
    "duplicate_annotation_id": (
        setter("annotations", 3, "id", 10), ["annotations[3].id: duplicate annotation id 10"], IMAGE_IDS, [10, 20, 30]),
    "duplicate_file_name": (
        setter("images", 1, "file_name", "drawing_001.png"),
        ["images[1].file_name: duplicate file_name 'drawing_001.png'",
         "annotations[1].image_id: refers to image id 2, which was skipped"], [1, 3], [10, 30, 31]),
    "box_past_the_right_edge": (
        setter("annotations", 0, "bbox", [60, 40, 141.5, 160]),
        ["annotations[0].bbox: box [60.0, 40.0, 141.5, 160.0] extends outside the 200x240 image"],
        IMAGE_IDS, [20, 30, 31]),
    "box_above_the_top_edge": (
        setter("annotations", 2, "bbox", [20, -1.5, 30, 30]),
        ["annotations[2].bbox: box [20.0, -1.5, 30.0, 30.0] extends outside the 100x80 image"],
        IMAGE_IDS, [10, 20, 31]),
    "polygon_with_two_points": (
        setter("annotations", 1, "segmentation", 1, [90.1, 30.2, 130.3, 30.2]),
        ["annotations[1].segmentation[1]: polygon with 2 point(s); at least 3 needed"], IMAGE_IDS, [10, 30, 31]),
    "polygon_with_odd_coordinates": (
        appender("annotations", 0, "segmentation", 0, 61),
        ["annotations[0].segmentation[0]: odd number of coordinates (13)"], IMAGE_IDS, [20, 30, 31]),
    "polygon_not_numbers": (
        setter("annotations", 0, "segmentation", [[60, 40, "x", 40, 140, 200]]),
        ["annotations[0].segmentation[0]: expected a flat list of numbers"], IMAGE_IDS, [20, 30, 31]),
    "polygon_nested": (
        setter("annotations", 0, "segmentation", [[60, 40, [140], 40, 140, 200]]),
        ["annotations[0].segmentation[0]: expected a flat list of numbers"], IMAGE_IDS, [20, 30, 31]),
    "zero_width_box": (
        setter("annotations", 0, "bbox", 2, 0), ["annotations[0].bbox: zero-area box (w=0, h=160)"],
        IMAGE_IDS, [20, 30, 31]),
    "negative_height_box": (
        setter("annotations", 3, "bbox", 3, -2), ["annotations[3].bbox: zero-area box (w=30, h=-2)"],
        IMAGE_IDS, [10, 20, 30]),
    "nan_in_bbox": (
        setter("annotations", 1, "bbox", 0, NAN), ["annotations[1].bbox: contains NaN or infinity"],
        IMAGE_IDS, [10, 30, 31]),
    "infinity_in_bbox": (
        setter("annotations", 1, "bbox", 3, INF), ["annotations[1].bbox: contains NaN or infinity"],
        IMAGE_IDS, [10, 30, 31]),
    "nan_in_keypoints": (
        setter("annotations", 2, "keypoints", 0, NAN), ["annotations[2].keypoints: contains NaN or infinity"],
        IMAGE_IDS, [10, 20, 31]),
    "nan_in_polygon": (
        setter("annotations", 1, "segmentation", 1, 3, NAN),
        ["annotations[1].segmentation: polygon contains NaN or infinity"], IMAGE_IDS, [10, 30, 31]),
    "infinity_in_first_polygon": (
        setter("annotations", 0, "segmentation", 0, 0, -INF),
        ["annotations[0].segmentation: polygon contains NaN or infinity"], IMAGE_IDS, [20, 30, 31]),
    "nan_area": (
        setter("annotations", 0, "area", NAN), ["annotations[0].area: expected a finite non-negative number, got nan"],
        IMAGE_IDS, [20, 30, 31]),
    "negative_area": (
        setter("annotations", 3, "area", -1), ["annotations[3].area: expected a finite non-negative number, got -1.0"],
        IMAGE_IDS, [10, 20, 30]),
    "area_not_a_number": (
        setter("annotations", 3, "area", "big"), ["annotations[3].area: not a number: 'big'"], IMAGE_IDS, [10, 20, 30]),
    "visibility_3": (
        setter("annotations", 0, "keypoints", 2, 3),
        ["annotations[0].keypoints: visibility flags must be 0, 1 or 2, got [2.0, 3.0]"], IMAGE_IDS, [20, 30, 31]),
    "visibility_half": (
        setter("annotations", 1, "keypoints", 5, 0.5),
        ["annotations[1].keypoints: visibility flags must be 0, 1 or 2, got [0.0, 0.5, 1.0, 2.0]"],
        IMAGE_IDS, [10, 30, 31]),
    "num_keypoints_mismatch": (
        bump_num_keypoints, ["annotations[1].num_keypoints: is 15 but 14 keypoints are labelled"],
        IMAGE_IDS, [10, 30, 31]),
    "num_keypoints_not_an_integer": (
        setter("annotations", 0, "num_keypoints", 16.5), ["annotations[0].num_keypoints: not an integer: 16.5"],
        IMAGE_IDS, [20, 30, 31]),
    "num_keypoints_without_keypoints_not_an_integer": (
        setter("annotations", 3, "num_keypoints", "x"), ["annotations[3].num_keypoints: not an integer: 'x'"],
        IMAGE_IDS, [10, 20, 30]),
    "num_keypoints_without_keypoints_a_string": (
        num_keypoints_without_keypoints("17"), ["annotations[0].num_keypoints: not an integer: '17'"],
        IMAGE_IDS, [20, 30, 31]),
    "num_keypoints_without_keypoints_a_float": (
        num_keypoints_without_keypoints(2.5), ["annotations[0].num_keypoints: not an integer: 2.5"],
        IMAGE_IDS, [20, 30, 31]),
    "unknown_category": (
        setter("annotations", 3, "category_id", 7), ["annotations[3].category_id: unknown category id 7 (known: [1])"],
        IMAGE_IDS, [10, 20, 30]),
    "rle_size_mismatch": (
        setter("annotations", 2, "segmentation", "size", [100, 80]),
        ["annotations[2].segmentation.size: RLE size [100, 80] does not match the image's [height, width] [80, 100]"],
        IMAGE_IDS, [10, 20, 31]),
    "rle_without_size": (
        deleter("annotations", 3, "segmentation", "size"),
        ["annotations[3].segmentation.size: expected [height, width], got None"], IMAGE_IDS, [10, 20, 30]),
    "rle_counts_not_string_or_list": (
        setter("annotations", 2, "segmentation", "counts", 5),
        ["annotations[2].segmentation.counts: expected a string or a list, got int"], IMAGE_IDS, [10, 20, 31]),
    "segmentation_a_string": (
        setter("annotations", 0, "segmentation", "head"),
        ["annotations[0].segmentation: expected polygons or RLE, got str"], IMAGE_IDS, [20, 30, 31]),
    "image_without_width": (
        deleter("images", 1, "width"),
        ["images[1].width: expected a positive integer, got None (id 2)",
         "annotations[1].image_id: refers to image id 2, which was skipped"], [1, 3], [10, 30, 31]),
    "image_zero_height": (
        setter("images", 2, "height", 0),
        ["images[2].height: expected a positive integer, got 0",
         "annotations[2].image_id: refers to image id 3, which was skipped",
         "annotations[3].image_id: refers to image id 3, which was skipped"], [1, 2], [10, 20]),
    "image_width_not_integral": (
        setter("images", 0, "width", 200.5), ["images[0].width: expected a positive integer, got 200.5", "annotations[0].image_id: refers to image id 1, which was skipped"],
        [2, 3], [20, 30, 31]),
    "image_width_boolean": (
        setter("images", 0, "width", True), ["images[0].width: expected a positive integer, got True", "annotations[0].image_id: refers to image id 1, which was skipped"],
        [2, 3], [20, 30, 31]),
    "image_without_file_name": (
        deleter("images", 0, "file_name"), ["images[0].file_name: missing or not a string: None", "annotations[0].image_id: refers to image id 1, which was skipped"],
        [2, 3], [20, 30, 31]),
    "image_without_id": (
        deleter("images", 0, "id"),
        ["images[0].id: missing or not an integer: None",
         "annotations[0].image_id: refers to image id 1, which does not exist"], [2, 3], [20, 30, 31]),
    "image_not_an_object": (
        appender("images", "drawing.png"), ["images[3]: expected an object, got str"], IMAGE_IDS, ANNOTATION_IDS),
    "annotation_not_an_object": (
        appender("annotations", [1, 2, 3]), ["annotations[4]: expected an object, got list"], IMAGE_IDS, ANNOTATION_IDS),
    "annotation_without_id": (
        deleter("annotations", 1, "id"), ["annotations[1].id: missing or not an integer: None"], IMAGE_IDS, [10, 30, 31]),
    "annotation_id_too_big_for_64_bits": (
        setter("annotations", 1, "id", 2 ** 64), ["annotations[1].id: missing or not an integer"],
        IMAGE_IDS, [10, 30, 31]),
    "annotation_id_beyond_int64": (
        setter("annotations", 0, "id", 2 ** 63), ["annotations[0].id: missing or not an integer"],
        IMAGE_IDS, [20, 30, 31]),
    "image_id_a_string": (
        setter("annotations", 0, "image_id", "1"), ["annotations[0].image_id: missing or not an integer: '1'"],
        IMAGE_IDS, [20, 30, 31]),
    "bbox_missing": (
        deleter("annotations", 0, "bbox"), ["annotations[0].bbox: expected 4 numbers [x, y, w, h], got None"],
        IMAGE_IDS, [20, 30, 31]),
    "bbox_three_numbers": (
        setter("annotations", 0, "bbox", [60, 40, 80]),
        ["annotations[0].bbox: expected 4 numbers [x, y, w, h], got [60, 40, 80]"], IMAGE_IDS, [20, 30, 31]),
    "bbox_nested": (
        setter("annotations", 0, "bbox", [60, [40], 80, 160]),
        ["annotations[0].bbox: expected 4 numbers [x, y, w, h], got [60, [40], 80, 160]"], IMAGE_IDS, [20, 30, 31]),
    "bbox_with_null": (
        setter("annotations", 0, "bbox", [60, None, 80, 160]),
        ["annotations[0].bbox: expected 4 numbers [x, y, w, h], got [60, None, 80, 160]"], IMAGE_IDS, [20, 30, 31]),
    "iscrowd_2": (
        setter("annotations", 0, "iscrowd", 2), ["annotations[0].iscrowd: expected 0 or 1, got 2"],
        IMAGE_IDS, [20, 30, 31]),
    "category_without_id": (
        setter("categories", 0, "id", "one"),
        ["file.categories: no valid category", "categories[0].id: missing or not an integer"]
        + [f"annotations[{i}].category_id: unknown category id 1 (known: [])" for i in range(4)], IMAGE_IDS, []),
    "images_not_a_list": (
        setter("images", {"id": 1}),
        ["file.images: expected a list, got dict"]
        + [f"annotations[{i}].image_id: refers to image id {image_id}, which does not exist"
           for i, image_id in enumerate([1, 2, 3, 3])], [], []),
    "annotations_section_missing": (deleter("annotations"), ["file.annotations: section missing"], IMAGE_IDS, []),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_each_problem_strict_and_lenient(tiny_coco_dict, load, case):
    mutate, expected, kept_images, kept_annotations = CASES[case]
    coco = tiny_coco_dict()
    mutate(coco)

    with pytest.raises(AnnotationError) as caught:
        load(coco)
    message = str(caught.value)
    found = [str(p) for p in caught.value.problems]
    assert len(found) == len(expected), found
    for line in expected:
        assert sum(1 for problem in found if problem.startswith(line)) == 1, (line, found)
        assert f"\n  {line}" in message, message
    assert message.splitlines()[0].endswith(f": {len(expected)} problem(s)")

    dataset = load(coco, lenient=True)
    assert [str(p) for p in dataset.skipped] == found
    assert dataset.image_ids == kept_images
    assert dataset.annotations.ids.tolist() == kept_annotations
    for row in range(dataset.num_annotations):
        assert dataset.has_image(dataset.annotation_at(row).image_id)


def test_problems_carry_record_ids_and_fields(tiny_coco_dict, load):
    coco = tiny_coco_dict()
    coco["annotations"][2]["keypoints"][0] = NAN
    with pytest.raises(AnnotationError) as caught:
        load(coco)
    assert caught.value.problems == [
        Problem("annotations", 2, "keypoints", "contains NaN or infinity", record_id=30)
    ]


def several_problems(coco: dict) -> dict:
    coco["images"][1]["width"] = None  # image 2 skipped, and with it annotation 20
    coco["annotations"][0]["keypoints"] = coco["annotations"][0]["keypoints"][:48]
    coco["annotations"][2]["bbox"][0] = NAN
    coco["annotations"][2]["category_id"] = 5  # a second problem in the same record
    coco["annotations"].append({"id": 40, "image_id": 3, "category_id": 1, "bbox": [1, 1, 0, 5]})
    coco["annotations"].append({"id": 41, "image_id": 3, "category_id": 1, "bbox": [1, 1, 5, 5], "area": 25})
    return coco


SEVERAL_EXPECTED = [
    "images[1].width",
    "annotations[0].keypoints",
    "annotations[1].image_id",
    "annotations[2].category_id",
    "annotations[2].bbox",
    "annotations[4].bbox",
]


def test_strict_mode_lists_every_problem_at_once(tiny_coco_dict, load):
    with pytest.raises(AnnotationError) as caught:
        load(several_problems(tiny_coco_dict()))
    problems = caught.value.problems
    assert [p.location for p in problems] == SEVERAL_EXPECTED
    message = str(caught.value)
    assert message.splitlines()[0].endswith(f": {len(SEVERAL_EXPECTED)} problem(s)")
    assert len(message.splitlines()) == 1 + len(SEVERAL_EXPECTED)


def test_lenient_mode_drops_exactly_the_bad_records(tiny_coco_dict, load):
    dataset = load(several_problems(tiny_coco_dict()), lenient=True)
    assert dataset.image_ids == [1, 3]
    assert dataset.annotations.ids.tolist() == [31, 41]
    assert [p.location for p in dataset.skipped] == SEVERAL_EXPECTED
    skipped_image = [p for p in dataset.skipped if p.location == "annotations[1].image_id"]
    assert skipped_image[0].message == "refers to image id 2, which was skipped"
    # The kept records are unchanged, masks included.
    reference = CocoDataset.from_dict(tiny_coco_dict())
    assert dataset.annotation_dict(0) == reference.annotation_dict(3)
    assert dataset.image_dict(1) == reference.image_dict(2)


def test_skip_report_names_location_field_and_reason(tiny_coco_dict, write_coco, tmp_path):
    path = write_coco(several_problems(tiny_coco_dict()))
    report_path = tmp_path / "reports" / "skipped.json"
    dataset = load_coco(path, lenient=True, report_path=report_path)
    report = json.loads(report_path.read_text(encoding="utf-8"))
    assert report["source"] == str(path)
    assert report["num_problems"] == len(SEVERAL_EXPECTED)
    assert report["num_skipped_records"] == {"images": 1, "annotations": 4}
    assert [entry["location"] for entry in report["problems"]] == SEVERAL_EXPECTED
    first = report["problems"][0]
    assert first == {"location": "images[1].width", "section": "images", "index": 1, "field": "width",
                     "record_id": 2, "message": "expected a positive integer, got None"}
    assert report["problems"] == [p.to_dict() for p in dataset.skipped]

    # The function on its own, and the report of a clean load.
    again = write_skip_report(tmp_path / "again.json", "x.json", dataset.skipped)
    assert json.loads(again.read_text(encoding="utf-8"))["problems"] == report["problems"]
    load_coco(write_coco(tiny_coco_dict(), name="clean.json"), report_path=tmp_path / "clean_report.json")
    clean = json.loads((tmp_path / "clean_report.json").read_text(encoding="utf-8"))
    assert clean["num_problems"] == 0 and clean["problems"] == []


def test_long_problem_lists_are_summarised(tiny_coco_dict, load):
    coco = tiny_coco_dict()
    for k in range(60):
        coco["annotations"].append({"id": 100 + k, "image_id": 1, "category_id": 1, "bbox": [0, 0, 0, 1]})
    with pytest.raises(AnnotationError) as caught:
        load(coco)
    assert len(caught.value.problems) == 60
    lines = str(caught.value).splitlines()
    assert lines[0].endswith(": 60 problem(s)")
    assert lines[-1] == "  ... and 10 more (run in lenient mode to write the full report)"
    assert len(lines) == 1 + 50 + 1


@pytest.mark.parametrize(("tolerance", "outside"), [(0.0, True), (1.0, True), (1.49, True), (1.5, False), (5, False)])
def test_bbox_tolerance(tiny_coco_dict, load, tolerance, outside):
    coco = tiny_coco_dict()
    coco["annotations"][0]["bbox"] = [-1.5, 40, 80, 160]  # 1.5 px left of the image
    coco["annotations"][1]["bbox"] = [20.5, 10.25, 139.5, 90.65]  # right edge at 160 + 0 px: always inside
    if outside:
        with pytest.raises(AnnotationError) as caught:
            load(coco, bbox_tolerance_px=tolerance)
        assert [p.location for p in caught.value.problems] == ["annotations[0].bbox"]
    else:
        assert load(coco, bbox_tolerance_px=tolerance).num_annotations == 4


def test_box_exactly_on_the_image_edges_is_inside(tiny_coco_dict, load):
    coco = tiny_coco_dict()
    coco["annotations"][0]["bbox"] = [0, 0, 200, 240]
    assert load(coco, bbox_tolerance_px=0.0).num_annotations == 4


def test_require_keypoints(tiny_coco_dict):
    with pytest.raises(AnnotationError) as caught:
        CocoDataset.from_dict(tiny_coco_dict(), require_keypoints=True)
    assert [str(p) for p in caught.value.problems] == ["annotations[3].keypoints: missing (id 31)"]


def test_missing_optional_fields_get_coco_defaults(tiny_coco_dict, load):
    coco = tiny_coco_dict()
    for key in ("area", "iscrowd", "num_keypoints", "segmentation"):
        del coco["annotations"][1][key]
    annotation = load(coco).annotation_at(1)
    assert annotation.area == pytest.approx(109.8 * 90.65)
    assert annotation.iscrowd is False
    assert annotation.num_keypoints == 14
    assert annotation.polygons == () and annotation.rle is None


def test_valid_input_is_not_modified(tiny_coco_dict):
    coco = several_problems(tiny_coco_dict())
    before = json.dumps(coco, sort_keys=True)
    CocoDataset.from_dict(coco, lenient=True)
    assert json.dumps(coco, sort_keys=True) == before
