"""Tests of amateur_drawings.coco.io: round trips (ours and pycocotools'), the streaming reader on awkward JSON,
broken files, and the simdjson fast path against the checked Python path."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from pycocotools.coco import COCO

from amateur_drawings.coco import CocoDataset, load_coco, save_coco
from amateur_drawings.coco import io as coco_io
from amateur_drawings.coco.builder import DatasetBuilder
from amateur_drawings.errors import AnnotationError

# 1 and 7 cut every token; 64 and 257 cut records; 4096 holds several records; 1 << 22 (the default) the whole file.
BLOCK_SIZES = [1, 7, 64, 257, 4096, 1 << 22]
TOP_LEVEL_KEYS = ("info", "licenses", "images", "annotations", "categories")


def canonical(value) -> str:
    """JSON text with sorted keys: equal only if every value and every number's type (int or float) is equal."""
    return json.dumps(value, sort_keys=True, ensure_ascii=False)


def load_unchanged(path: Path, **options) -> CocoDataset:
    """``load_coco`` that also asserts the source file's bytes are untouched."""
    before = path.read_bytes()
    try:
        return load_coco(path, **options)
    finally:
        assert path.read_bytes() == before


def pycocotools_index(path: Path) -> COCO:
    with contextlib.redirect_stdout(io.StringIO()):  # COCO() prints progress
        return COCO(str(path))


def reorder(coco: dict, keys) -> dict:
    return {key: coco[key] for key in keys}


# --- round trip ---------------------------------------------------------------------------------------------------
def test_tiny_dict_is_faithful_to_its_own_promise(tiny_coco_dict):
    """Guard for the round-trip tests below: integral numbers are ints, every float is non-integral."""

    def numbers(value):
        if isinstance(value, dict):
            for item in value.values():
                yield from numbers(item)
        elif isinstance(value, list):
            for item in value:
                yield from numbers(item)
        elif isinstance(value, float):
            yield value

    assert all(not v.is_integer() for v in numbers(tiny_coco_dict()))


@pytest.mark.parametrize("block_chars", [64, 1 << 22])
def test_load_save_load_reproduces_the_source(tiny_coco_dict, write_coco, tmp_path, set_block_chars,
                                              assert_same_dataset, block_chars):
    set_block_chars(block_chars)
    source = tiny_coco_dict()
    first = load_unchanged(write_coco(source))
    saved = save_coco(first, tmp_path / "out" / "saved.json")
    second = load_unchanged(saved)

    assert_same_dataset(first, second)
    for dataset in (first, second):
        written = dataset.to_dict()
        for key in TOP_LEVEL_KEYS:
            # Same values and same number types: integral coordinates come back as ints, floats bit for bit,
            # RLE strings and uncompressed count lists as they were, extra image/annotation keys kept.
            assert canonical(written[key]) == canonical(source[key]), key
    assert canonical(json.loads(saved.read_text(encoding="utf-8"))) == canonical(source)


def test_integral_floats_are_written_as_ints_and_values_are_kept(tiny_coco_dict, write_coco, tmp_path):
    source = tiny_coco_dict()
    source["annotations"][0]["bbox"] = [60.0, 40.0, 80.0, 160.0]
    source["annotations"][0]["area"] = 12800.0
    dataset = load_coco(write_coco(source))
    raw = json.loads(save_coco(dataset, tmp_path / "saved.json").read_text(encoding="utf-8"))
    assert [type(v) for v in raw["annotations"][0]["bbox"]] == [int] * 4
    assert raw["annotations"][0]["bbox"] == [60, 40, 80, 160]
    assert type(raw["annotations"][0]["area"]) is int
    # Mixed arrays: float x, y stay floats and the integer visibility flags stay ints.
    keypoints = raw["annotations"][1]["keypoints"]
    assert keypoints == source["annotations"][1]["keypoints"]
    assert [type(v) for v in keypoints] == [type(v) for v in source["annotations"][1]["keypoints"]]


@pytest.mark.parametrize("block_chars", [64, 1 << 22])
def test_extreme_floats_survive_the_round_trip_exactly(tiny_coco_dict, write_coco, tmp_path, set_block_chars,
                                                      block_chars):
    set_block_chars(block_chars)
    tricky = [0.1 + 0.2, 1e-7, 199.99999999999997, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
              -0.5, 123456.78901234567, 1e16 + 0.5, 3.141592653589793]
    source = tiny_coco_dict()
    source["annotations"][1]["segmentation"].append(tricky)
    dataset = load_coco(write_coco(source))
    polygon = dataset.annotation_at(1).polygons[-1]
    assert polygon.tolist() == tricky
    assert [float(v).hex() for v in polygon] == [v.hex() for v in tricky]
    again = load_coco(save_coco(dataset, tmp_path / "saved.json"))
    assert [float(v).hex() for v in again.annotation_at(1).polygons[-1]] == [v.hex() for v in tricky]


@pytest.mark.parametrize("polygon", [[1e20, 0.0, 3e300, 5.0, -1e19, 7.0], [1e20, 2.5, 3e300, 4.5, -1e19, 6.5]])
def test_huge_integral_coordinates_are_written_as_the_same_number(tiny_coco_dict, write_coco, tmp_path, polygon):
    """Integral floats beyond int64 must not wrap around when written as ints."""
    source = tiny_coco_dict()
    source["annotations"][1]["segmentation"].append(polygon)
    dataset = load_coco(write_coco(source))
    raw = json.loads(save_coco(dataset, tmp_path / "saved.json").read_text(encoding="utf-8"))
    assert raw["annotations"][1]["segmentation"][-1] == polygon


def test_saved_file_reads_the_same_in_pycocotools(tiny_coco_dict, write_coco, tmp_path):
    source = tiny_coco_dict()
    dataset = load_coco(write_coco(source))
    saved = save_coco(dataset, tmp_path / "saved.json")
    coco = pycocotools_index(saved)
    ours = dataset.to_dict()

    assert sorted(coco.anns) == [a["id"] for a in ours["annotations"]]
    for annotation in ours["annotations"]:
        theirs = coco.anns[annotation["id"]]
        assert set(theirs) == set(annotation)  # pycocotools' COCO() adds no keys on load
        assert canonical(theirs) == canonical(annotation)
    assert canonical(list(coco.imgs.values())) == canonical(ours["images"])
    assert canonical(list(coco.cats.values())) == canonical(ours["categories"])
    assert coco.dataset["info"] == source["info"] and coco.dataset["licenses"] == source["licenses"]
    # Both rasterise every mask alike: polygons, string RLE and uncompressed-list RLE.
    for annotation in dataset.iter_annotations():
        image = dataset.image(annotation.image_id)
        theirs = coco.annToMask(coco.anns[annotation.id]).astype(bool)
        np.testing.assert_array_equal(annotation.mask(image.height, image.width), theirs)


def test_unknown_top_level_sections_are_kept_in_info(tiny_coco_dict, write_coco):
    source = tiny_coco_dict()
    source["splits"] = {"train": [1, 2], "val": [3]}
    dataset = load_coco(write_coco(source))
    assert dataset.info["_extra_sections"] == {"splits": {"train": [1, 2], "val": [3]}}
    assert dataset.info["description"] == source["info"]["description"]


@pytest.mark.parametrize("extra_first", [True, False])
def test_unknown_sections_neither_lost_nor_written_into_the_callers_info(tiny_coco_dict, extra_first):
    source = tiny_coco_dict()
    keys = list(source)
    source["splits"] = {"train": [1]}
    if extra_first:
        source = reorder(source, ["splits"] + keys)
    dataset = CocoDataset.from_dict(source)
    assert dataset.info["_extra_sections"] == {"splits": {"train": [1]}}
    assert "_extra_sections" not in source["info"]  # from_dict must not modify its input


# --- the streaming reader on awkward JSON ------------------------------------------------------------------------
WRITERS = {
    "compact": dict(separators=(",", ":")),
    "default": {},
    "indented": dict(indent=2),
    "ascii": dict(ensure_ascii=True, indent=1),
    # Every JSON whitespace character around every token.
    "whitespace": dict(indent="\t \r\n", separators=(" \n,\r\t ", " \t:\n "), ensure_ascii=False),
}


@pytest.mark.parametrize("writer", sorted(WRITERS))
@pytest.mark.parametrize("block_chars", BLOCK_SIZES)
def test_load_equals_from_dict_for_any_layout_and_block_size(many_coco_dict, write_coco, set_block_chars,
                                                            assert_same_dataset, writer, block_chars):
    source = many_coco_dict()
    path = write_coco(source, **WRITERS[writer])
    assert path.stat().st_size > 16 * 257  # records cross block boundaries for all but the largest block
    set_block_chars(block_chars)
    assert_same_dataset(load_unchanged(path), CocoDataset.from_dict(source))


def test_every_block_boundary_position(tiny_coco_dict, write_coco, set_block_chars, assert_same_dataset):
    """Cut the file at every position: tokens, numbers, escapes and 4-byte UTF-8 characters split across reads."""
    source = tiny_coco_dict()
    source["extra_number"] = 12.5e-3  # a bare top-level number is easy to cut between "12." and "5e-3"
    source["annotations"][1]["annotator"] = 'rat\\er "7" \u00e9 \U0001f3a8'
    path = write_coco(source, separators=(",", ":"), ensure_ascii=False)
    expected = CocoDataset.from_dict(source)
    for block_chars in range(1, 160):
        set_block_chars(block_chars)
        assert_same_dataset(load_coco(path), expected)


@pytest.mark.parametrize(
    "keys",
    [
        ("annotations", "images", "categories", "info", "licenses"),
        ("categories", "annotations", "licenses", "images", "info"),
        ("images", "annotations", "categories"),
    ],
)
@pytest.mark.parametrize("block_chars", [64, 1 << 22])
def test_sections_in_any_order(many_coco_dict, write_coco, set_block_chars, assert_same_dataset, keys, block_chars):
    source = reorder(many_coco_dict(), keys)
    set_block_chars(block_chars)
    assert_same_dataset(load_coco(write_coco(source, indent=1)), CocoDataset.from_dict(source))


@pytest.mark.parametrize("text", [
    '{"images": [], "annotations": [], "categories": CATEGORIES}',
    '{\n  "images" : [ \n\t\r ],\n  "annotations":[\n],"categories" : CATEGORIES , "info" : { } }\n',
])
def test_empty_arrays(write_coco, tiny_coco_dict, text):
    categories = json.dumps(tiny_coco_dict()["categories"])
    dataset = load_coco(write_coco(text.replace("CATEGORIES", categories)))
    assert len(dataset) == 0 and dataset.num_annotations == 0
    assert dataset.categories == tiny_coco_dict()["categories"]


def test_images_without_annotations(tiny_coco_dict, write_coco):
    source = tiny_coco_dict()
    source["annotations"] = []
    dataset = load_coco(write_coco(source))
    assert dataset.image_ids == [1, 2, 3]
    assert dataset.annotations_for(2) == []


@pytest.mark.parametrize("ensure_ascii", [True, False])
def test_unicode_file_names(tiny_coco_dict, write_coco, set_block_chars, ensure_ascii):
    set_block_chars(5)
    source = tiny_coco_dict()
    dataset = load_coco(write_coco(source, ensure_ascii=ensure_ascii))
    assert [image.file_name for image in dataset.iter_images()] == ["drawing_001.png", "dessin_é_02.png", "绘画_🎨_03.png"]


@pytest.mark.parametrize("block_chars", [64, 257, 1 << 22])
def test_strings_and_nested_records_that_look_like_record_boundaries(tiny_coco_dict, write_coco, set_block_chars,
                                                                   block_chars):
    source = tiny_coco_dict()
    source["images"][0]["file_name"] = 'a"},{"id": 99}]}.png'
    source["annotations"][2]["segmentation"]["counts"] = "ab},{cd}]" + source["annotations"][2]["segmentation"]["counts"]
    source["annotations"][0]["parts"] = [{"name": "head", "points": [{"x": 1}, {"x": 2}]}] * 6 + [{"name": "}]"}]
    set_block_chars(block_chars)
    dataset = load_coco(write_coco(source))
    assert dataset.image_ids == [1, 2, 3]
    assert dataset.image(1).file_name == 'a"},{"id": 99}]}.png'
    assert dataset.annotation_at(2).rle["counts"] == source["annotations"][2]["segmentation"]["counts"]
    assert dataset.annotation_at(0).extra["parts"] == source["annotations"][0]["parts"]
    assert canonical(dataset.to_dict()["annotations"]) == canonical(source["annotations"])


@pytest.mark.parametrize("block_chars", [64, 1 << 22])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_nan_and_infinity_are_read_and_reported(many_coco_dict, write_coco, set_block_chars, block_chars, bad):
    """Python writes NaN/Infinity, simdjson rejects them: the reader falls back and the checks locate the value."""
    source = many_coco_dict()
    index = len(source["annotations"]) // 2
    source["annotations"][index]["bbox"][1] = bad
    path = write_coco(source)
    assert b"NaN" in path.read_bytes() or b"Infinity" in path.read_bytes()
    set_block_chars(block_chars)
    with pytest.raises(AnnotationError) as caught:
        load_coco(path)
    assert f"annotations[{index}].bbox: contains NaN or infinity" in str(caught.value)
    assert [p.location for p in caught.value.problems] == [f"annotations[{index}].bbox"]

    lenient = load_coco(path, lenient=True)
    expected_ids = [a["id"] for i, a in enumerate(source["annotations"]) if i != index]
    assert lenient.annotations.ids.tolist() == expected_ids
    assert [p.location for p in lenient.skipped] == [f"annotations[{index}].bbox"]


@pytest.mark.parametrize("block_chars", [64, 1 << 22])
@pytest.mark.parametrize(("field", "value"), [
    ("id", 2 ** 63),  # fits simdjson's uint64 (so the fast path sees it), not our int64 column
    ("image_id", -(2 ** 63) - 1),
    ("id", 10 ** 30),  # beyond 64 bits: simdjson raises RuntimeError, not ValueError
    ("num_keypoints", 2 ** 64 - 1),
])
def test_huge_integers_are_reported_not_crashed_on(tiny_coco_dict, write_coco, set_block_chars, field, value,
                                                   block_chars):
    source = tiny_coco_dict()
    source["annotations"][0][field] = value  # annotation 0 is a plain record: the simdjson fast path takes it
    set_block_chars(block_chars)
    path = write_coco(source)
    with pytest.raises(AnnotationError) as caught:
        load_coco(path)
    assert [p.location for p in caught.value.problems] == [f"annotations[0].{field}"]
    assert load_coco(path, lenient=True).annotations.ids.tolist() == [20, 30, 31]


def test_integer_beyond_any_double_is_reported(tiny_coco_dict, write_coco):
    source = tiny_coco_dict()
    source["annotations"][0]["bbox"][0] = 10 ** 400
    with pytest.raises(AnnotationError) as caught:
        load_coco(write_coco(source))
    assert [p.location for p in caught.value.problems] == ["annotations[0].bbox"]


# --- broken files ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("block_chars", [16, 1 << 22])
def test_truncated_file_at_any_point(tiny_coco_dict, write_coco, set_block_chars, block_chars):
    data = json.dumps(tiny_coco_dict(), ensure_ascii=False, indent=1).encode("utf-8")
    set_block_chars(block_chars)
    step = 1 if block_chars > 16 else 11
    for end in range(0, len(data), step):
        path = write_coco(data[:end])
        with pytest.raises(AnnotationError) as caught:
            load_coco(path)
        message = str(caught.value)
        assert str(path) in message, end
        assert "invalid JSON" in message or "not UTF-8" in message, (end, message)


BROKEN_JSON = [
    '{"images": [{"id": 1,, "file_name": "a.png"}], "annotations": []}',  # inside a record
    '{"images": [{"id": 1, "file_name": "a.png"} {"id": 2}], "annotations": []}',  # missing comma between records
    '{"images": [{"id": 1, "file_name": "a.png"},], "annotations": []}',  # trailing comma in a record array
    '{"images": [], "annotations": [],}',  # trailing comma at the top level
    '{"images" [], "annotations": []}',  # missing colon
    "{'images': [], 'annotations': []}",  # single quotes
    '{"images": [], "annotations": []} []',  # data after the object
    '{"images": [{"file_name": "unterminated}], "annotations": []}',
    '{"images": [], "annotations": [{"id": 1, "bbox": [1, 2, 3, 4}]}',  # bracket mismatch
    '{"images": [], "info": {"a": tru}, "annotations": []}',
]


@pytest.mark.parametrize("block_chars", [1, 7, 64, 1 << 22])
@pytest.mark.parametrize("text", BROKEN_JSON)
def test_invalid_json_names_the_file_and_the_offset(write_coco, set_block_chars, text, block_chars):
    with pytest.raises(json.JSONDecodeError) as reference:
        json.loads(text)
    set_block_chars(block_chars)
    path = write_coco(text)
    with pytest.raises(AnnotationError) as caught:
        load_coco(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: invalid JSON")
    assert f"(at character {reference.value.pos})" in message


def test_invalid_json_offset_far_into_a_big_file(many_coco_dict, write_coco, set_block_chars):
    text = json.dumps(many_coco_dict(num_images=200))
    cut = text.index('"image_id": 150,')
    text = text[:cut] + '"image_id" 150,' + text[cut + len('"image_id": 150,'):]
    with pytest.raises(json.JSONDecodeError) as reference:
        json.loads(text)
    for block_chars in (257, 1 << 22):
        set_block_chars(block_chars)
        with pytest.raises(AnnotationError, match=rf"at character {reference.value.pos}\)"):
            load_coco(write_coco(text))


@pytest.mark.parametrize("block_chars", [64, 1 << 22])
def test_non_utf8_bytes_name_the_byte_offset(many_coco_dict, write_coco, set_block_chars, block_chars):
    data = json.dumps(many_coco_dict(), ensure_ascii=False).encode("utf-8")
    offset = data.index(b"0030_")
    path = write_coco(data[:offset] + b"\xff" + data[offset + 1:])
    set_block_chars(block_chars)
    with pytest.raises(AnnotationError) as caught:
        load_coco(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: not UTF-8 text")
    assert f"byte {offset})" in message


def test_latin1_file_and_cut_multibyte_character(write_coco):
    with pytest.raises(AnnotationError, match="not UTF-8"):
        load_coco(write_coco('{"images": [{"file_name": "é"}]}'.encode("latin-1")))
    with pytest.raises(AnnotationError, match="not UTF-8"):
        load_coco(write_coco('{"images": [{"file_name": "é'.encode("utf-8")[:-1]))


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(AnnotationError, match="annotation file not found"):
        load_coco(tmp_path / "nope.json")
    with pytest.raises(AnnotationError, match="annotation file not found"):
        load_coco(tmp_path)


@pytest.mark.parametrize("text", ["[]", '[{"images": []}]', "5", '"images"', "null", "", "  \n\t", "\ufeff{}"])
def test_top_level_must_be_an_object(write_coco, text):
    path = write_coco(text)
    with pytest.raises(AnnotationError) as caught:
        load_coco(path)
    assert str(caught.value).startswith(f"{path}: invalid JSON")


def test_empty_object_reports_missing_sections(write_coco):
    with pytest.raises(AnnotationError) as caught:
        load_coco(write_coco("{ }"))
    assert [p.location for p in caught.value.problems] == ["file.images", "file.annotations"]


@pytest.mark.parametrize("block_chars", [64, 1 << 22])
def test_records_that_are_not_objects_are_problems_like_in_from_dict(tiny_coco_dict, write_coco, set_block_chars,
                                                                    block_chars):
    source = tiny_coco_dict()
    source["images"].insert(0, 7)  # a first record that is not an object
    source["images"].insert(2, [1, 2])  # one inside a block simdjson parses
    source["annotations"].append("annotation")
    set_block_chars(block_chars)
    path = write_coco(source)
    with pytest.raises(AnnotationError) as caught:
        load_coco(path)
    from_file = [str(p) for p in caught.value.problems]
    with pytest.raises(AnnotationError) as caught:
        CocoDataset.from_dict(source)
    assert from_file == [str(p) for p in caught.value.problems]
    assert from_file == [
        "images[0]: expected an object, got int",
        "images[2]: expected an object, got list",
        "annotations[4]: expected an object, got str",
    ]


def test_source_file_is_never_modified(tiny_coco_dict, write_coco, tmp_path):
    source = tiny_coco_dict()
    source["annotations"][0]["bbox"][0] = float("nan")  # so the lenient load has something to skip
    path = write_coco(source, indent=3)
    before = path.read_bytes()
    with pytest.raises(AnnotationError):
        load_coco(path)
    dataset = load_coco(path, lenient=True, report_path=tmp_path / "report.json")
    save_coco(dataset, tmp_path / "saved.json")
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annotations.json", "report.json", "saved.json"]


def test_save_replaces_an_existing_file_atomically(tiny_coco_dict, write_coco, tmp_path):
    dataset = load_coco(write_coco(tiny_coco_dict()))
    target = tmp_path / "saved.json"
    target.write_text("old")
    save_coco(dataset, target)
    assert load_coco(target).image_ids == [1, 2, 3]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["annotations.json", "saved.json"]  # no temp files left


@pytest.mark.parametrize(("section", "row", "key", "value"), [
    ("images", 1, "attributes", {"score": float("nan")}),  # extra keys are not checked, so NaN can reach save_coco
    ("annotations", 2, "score", float("inf")),
    ("images", 0, "file_name", "bad\ud800.png"),  # a lone surrogate, read from a JSON escape
])
def test_save_refuses_values_json_cannot_hold(tiny_coco_dict, write_coco, tmp_path, section, row, key, value):
    source = tiny_coco_dict()
    source[section][row][key] = value
    dataset = load_coco(write_coco(source))
    target = tmp_path / "out" / "saved.json"
    with pytest.raises(AnnotationError) as caught:
        save_coco(dataset, target)
    record_id = source[section][row]["id"]
    assert str(caught.value).startswith(f"{target}: cannot write {section}[{row}] (id {record_id}) as JSON")
    assert list(target.parent.iterdir()) == []  # neither the file nor a temporary one


def test_save_refuses_nan_in_info(tiny_coco_dict, tmp_path):
    source = tiny_coco_dict()
    source["info"]["scale"] = float("nan")
    dataset = CocoDataset.from_dict(source)
    with pytest.raises(AnnotationError, match="cannot write info as JSON"):
        save_coco(dataset, tmp_path / "saved.json")


# --- the simdjson fast path against the checked Python path ------------------------------------------------------
@pytest.fixture
def checked_calls(monkeypatch) -> list[int]:
    """The index of every annotation record that goes through the checked path (``DatasetBuilder.add_annotation``)
    from here on, in order."""
    calls: list[int] = []
    original = DatasetBuilder.add_annotation

    def counting_add_annotation(self, index, record):
        calls.append(index)
        return original(self, index, record)

    monkeypatch.setattr(DatasetBuilder, "add_annotation", counting_add_annotation)
    return calls


@pytest.mark.parametrize("block_chars", BLOCK_SIZES)
def test_fast_path_and_checked_path_build_identical_datasets(many_coco_dict, write_coco, set_block_chars,
                                                             assert_same_dataset, checked_calls, block_chars):
    source = many_coco_dict(num_images=120, seed=3)
    path = write_coco(source)
    set_block_chars(block_chars)
    from_file = load_coco(path)
    if block_chars == 1 << 22:
        # Plain polygon records take the fast path; RLE and extra-key records the checked one.
        assert 0 < len(checked_calls) < len(source["annotations"])
    checked_calls.clear()
    from_dict = CocoDataset.from_dict(source)
    assert len(checked_calls) == len(source["annotations"])
    assert_same_dataset(from_file, from_dict)


@pytest.mark.parametrize("keys", [
    ("info", "licenses", "categories", "images", "annotations"),  # what save_coco writes
    ("info", "licenses", "images", "annotations", "categories"),  # COCO's own order
    ("annotations", "images", "categories"),
])
def test_plain_records_take_the_fast_path_whatever_section_follows(many_coco_dict, write_coco, checked_calls, keys):
    """The last cut candidates of a window can lie in the next section; the reader must still find the array's end
    (checked through the builder: only RLE and extra-key records may take the checked path)."""
    source = many_coco_dict(num_images=60)
    for image in source["images"]:
        image.pop("attributes", None)
    for annotation in source["annotations"]:
        annotation.pop("notes", None)
    source = reorder(source, keys)
    dataset = load_coco(write_coco(source))
    must_check = [i for i, a in enumerate(source["annotations"]) if isinstance(a["segmentation"], dict)]
    assert checked_calls == must_check
    assert dataset.num_annotations == len(source["annotations"])


def test_checked_path_alone_gives_the_same_dataset(many_coco_dict, write_coco, monkeypatch, assert_same_dataset):
    """With simdjson refusing every block, the reader decodes everything with the standard library."""
    source = many_coco_dict()
    path = write_coco(source)
    fast = load_coco(path)

    class RefusingParser:
        def parse(self, data):
            raise ValueError("refused")

    monkeypatch.setattr(coco_io.simdjson, "Parser", RefusingParser)
    assert_same_dataset(load_coco(path), fast)
