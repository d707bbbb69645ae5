"""Tests of amateur_drawings.coco.ops (subset, merge) and of the mask conversions they must keep intact
(amateur_drawings.coco.masks)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pycocotools import mask as coco_mask

from amateur_drawings.coco import CocoDataset, load_coco, merge, save_coco, subset
from amateur_drawings.coco import masks
from amateur_drawings.errors import AnnotationError


def masks_by_annotation(dataset: CocoDataset) -> dict[tuple[str, float], np.ndarray]:
    """Every annotation's raster, keyed by its image's file name and its area (unique in the test data)."""
    result = {}
    for annotation in dataset.iter_annotations():
        image = dataset.image(annotation.image_id)
        result[(image.file_name, annotation.area)] = annotation.mask(image.height, image.width)
    return result


def annotations_by_file(dataset: CocoDataset) -> dict[str, list[dict]]:
    """Annotation dicts without ids, grouped by their image's file name (what must survive renumbering)."""
    result: dict[str, list[dict]] = {}
    for row in range(dataset.num_annotations):
        record = dataset.annotation_dict(row)
        file_name = dataset.image(record.pop("image_id")).file_name
        record.pop("id")
        result.setdefault(file_name, []).append(record)
    return result


def renamed(coco: dict, prefix: str) -> dict:
    for image in coco["images"]:
        image["file_name"] = prefix + image["file_name"]
    return coco


# --- subset -------------------------------------------------------------------------------------------------------
def test_subset_keeps_the_given_order_and_every_annotation(many_coco_dict):
    dataset = CocoDataset.from_dict(many_coco_dict())
    chosen = [17, 3, 40, 1, 9]
    part = subset(dataset, chosen)
    assert part.image_ids == chosen
    expected_rows = [row for image_id in chosen for row in dataset.annotation_rows(image_id)]
    assert part.annotations.ids.tolist() == dataset.annotations.ids[expected_rows].tolist()
    for image_id in chosen:
        assert [a.id for a in part.annotations_for(image_id)] == [a.id for a in dataset.annotations_for(image_id)]
        assert part.image(image_id) == dataset.image(image_id)
    for row, original_row in enumerate(expected_rows):
        assert part.annotation_dict(row) == dataset.annotation_dict(int(original_row))
    assert part.categories == dataset.categories and part.info == dataset.info
    assert dataset.subset(chosen).image_ids == chosen  # the method and the function agree


def test_subset_keeps_masks(tiny_coco_dict):
    dataset = CocoDataset.from_dict(tiny_coco_dict())
    part = subset(dataset, [3, 2])
    whole = masks_by_annotation(dataset)
    for key, mask in masks_by_annotation(part).items():
        np.testing.assert_array_equal(mask, whole[key])
    assert [a.id for a in part.iter_annotations()] == [30, 31, 20]
    assert part.annotation_at(0).rle == dataset.annotation_at(2).rle
    assert part.annotation_at(1).rle == dataset.annotation_at(3).rle
    assert [p.tolist() for p in part.annotation_at(2).polygons] == tiny_coco_dict()["annotations"][1]["segmentation"]


def test_subset_accepts_numpy_ids_and_empty_lists(tiny_coco_dict):
    dataset = CocoDataset.from_dict(tiny_coco_dict())
    assert subset(dataset, np.array([2, 1])).image_ids == [2, 1]
    empty = subset(dataset, [])
    assert len(empty) == 0 and empty.num_annotations == 0


def test_subset_of_unknown_ids_names_them(tiny_coco_dict):
    dataset = CocoDataset.from_dict(tiny_coco_dict(), source="tiny.json")
    with pytest.raises(AnnotationError) as caught:
        subset(dataset, [1, 77, 2, 78])
    assert str(caught.value) == "tiny.json: 2 image id(s) not in the dataset: 77, 78"


def test_subset_with_repeated_ids_is_an_error(tiny_coco_dict):
    """A repeated id would duplicate image and annotation ids, and the copy lost its RLE mask."""
    dataset = CocoDataset.from_dict(tiny_coco_dict(), source="tiny.json")
    with pytest.raises(AnnotationError, match="repeated.*3"):
        subset(dataset, [3, 1, 3])


def test_subset_does_not_change_its_input_and_saves_valid_files(tiny_coco_dict, tmp_path, assert_same_dataset):
    dataset = CocoDataset.from_dict(tiny_coco_dict())
    before = CocoDataset.from_dict(tiny_coco_dict())
    part = subset(dataset, [3])
    assert_same_dataset(dataset, before)
    again = load_coco(save_coco(part, tmp_path / "part.json"))
    assert again.to_dict()["annotations"] == part.to_dict()["annotations"]


# --- merge --------------------------------------------------------------------------------------------------------
def test_merge_renumbers_and_keeps_links(tiny_coco_dict, many_coco_dict):
    first = CocoDataset.from_dict(renamed(tiny_coco_dict(), "a/"), source="a.json")
    second = CocoDataset.from_dict(renamed(many_coco_dict(), "b/"), source="b.json")
    merged = merge([first, second])

    assert merged.image_ids == list(range(1, len(first) + len(second) + 1))
    assert merged.annotations.ids.tolist() == list(range(1, first.num_annotations + second.num_annotations + 1))
    assert [image.file_name for image in merged.iter_images()] == (
        [i.file_name for i in first.iter_images()] + [i.file_name for i in second.iter_images()])
    # Each annotation still belongs to the image with the same file name, with everything else unchanged.
    expected = annotations_by_file(first) | annotations_by_file(second)
    assert annotations_by_file(merged) == expected
    assert merged.categories == first.categories
    assert merged.info["sources"] == ["a.json", "b.json"]


def test_merge_keeps_masks(tiny_coco_dict):
    first = CocoDataset.from_dict(renamed(tiny_coco_dict(), "a/"))
    second = CocoDataset.from_dict(renamed(tiny_coco_dict(), "b/"))
    merged = merge([first, second])
    expected = masks_by_annotation(first) | masks_by_annotation(second)
    got = masks_by_annotation(merged)
    assert got.keys() == expected.keys()
    for key in expected:
        np.testing.assert_array_equal(got[key], expected[key], err_msg=str(key))
    assert sum(1 for a in merged.iter_annotations() if a.rle is not None) == 4


def test_merge_of_the_same_dataset_twice_with_renumbering(tiny_coco_dict, tmp_path):
    dataset = CocoDataset.from_dict(tiny_coco_dict(), source="tiny.json")
    with pytest.raises(AnnotationError, match="duplicate image ids"):
        merge([dataset, dataset], renumber=False, file_name_prefixes=["a/", "b/"])
    with pytest.raises(AnnotationError, match=r"file_name '.+' is in both tiny.json and tiny.json; give file_name_pr"):
        merge([dataset, dataset])
    merged = merge([dataset, dataset], file_name_prefixes=["first/", "second/"])
    assert [i.file_name for i in merged.iter_images()][::3] == ["first/" + dataset.image(1).file_name,
                                                                 "second/" + dataset.image(1).file_name]
    assert merged.image_ids == [1, 2, 3, 4, 5, 6]
    assert [a.image_id for a in merged.iter_annotations()] == [1, 2, 3, 3, 4, 5, 6, 6]
    renamed_merge = merge([dataset, CocoDataset.from_dict(renamed(tiny_coco_dict(), "copy_"))])
    assert load_coco(save_coco(renamed_merge, tmp_path / "merged.json")).num_annotations == 8


def test_merge_does_not_change_its_inputs(tiny_coco_dict, assert_same_dataset):
    first, second = CocoDataset.from_dict(tiny_coco_dict()), CocoDataset.from_dict(renamed(tiny_coco_dict(), "b/"))
    merge([first, second])
    assert_same_dataset(first, CocoDataset.from_dict(tiny_coco_dict()))
    assert_same_dataset(second, CocoDataset.from_dict(renamed(tiny_coco_dict(), "b/")))


def test_merge_without_renumbering(tiny_coco_dict):
    first = CocoDataset.from_dict(tiny_coco_dict())
    other = renamed(tiny_coco_dict(), "b/")
    for image in other["images"]:
        image["id"] += 100
    for annotation in other["annotations"]:
        annotation["id"] += 100
        annotation["image_id"] += 100
    merged = merge([first, CocoDataset.from_dict(other)], renumber=False)
    assert merged.image_ids == [1, 2, 3, 101, 102, 103]
    assert merged.annotations.ids.tolist() == [10, 20, 30, 31, 110, 120, 130, 131]
    assert [len(merged.annotations_for(i)) for i in merged.image_ids] == [1, 1, 2, 1, 1, 2]


def test_merge_without_renumbering_refuses_clashing_annotation_ids(tiny_coco_dict):
    other = renamed(tiny_coco_dict(), "b/")
    for image in other["images"]:
        image["id"] += 100
    for annotation in other["annotations"]:
        annotation["image_id"] += 100  # annotation ids still clash
    with pytest.raises(AnnotationError, match=r"duplicate annotation ids .*\[10, 20, 30, 31\]"):
        merge([CocoDataset.from_dict(tiny_coco_dict()), CocoDataset.from_dict(other)], renumber=False)


@pytest.mark.parametrize("change", ["name", "id", "keypoints"])
def test_merge_refuses_differing_categories(tiny_coco_dict, change):
    other = renamed(tiny_coco_dict(), "b/")
    category = other["categories"][0]
    if change == "name":
        category["name"] = "animal"
    elif change == "id":
        category["id"] = 2
        for annotation in other["annotations"]:
            annotation["category_id"] = 2
    else:
        category["keypoints"] = category["keypoints"][::-1]
    with pytest.raises(AnnotationError, match="categories"):
        merge([CocoDataset.from_dict(tiny_coco_dict(), source="a.json"), CocoDataset.from_dict(other, source="b.json")])


def test_merge_of_nothing_is_an_error():
    with pytest.raises(AnnotationError, match="no datasets"):
        merge([])


# --- masks --------------------------------------------------------------------------------------------------------
def test_polygon_to_mask_follows_pycocotools():
    polygons = [[10.0, 10.0, 30.0, 10.0, 30.0, 25.0, 10.0, 25.0], [40.5, 5.5, 55.0, 20.0, 40.5, 20.0]]
    mask = masks.polygons_to_mask(polygons, 40, 60)
    reference = coco_mask.decode(coco_mask.merge(coco_mask.frPyObjects(polygons, 40, 60))).astype(bool)
    assert mask.dtype == bool and mask.shape == (40, 60)
    np.testing.assert_array_equal(mask, reference)
    assert mask[15, 20] and mask[18, 45] and not mask[35, 5]


def test_polygon_to_mask_edge_cases():
    assert not masks.polygons_to_mask([], 5, 7).any()
    assert masks.polygons_to_mask([], 5, 7).shape == (5, 7)
    # A 2-point "polygon" would be read as a box by pycocotools; it is ignored instead.
    assert not masks.polygons_to_mask([[1, 1, 4, 4]], 8, 8).any()
    np.testing.assert_array_equal(masks.polygons_to_mask([np.array([0, 0, 4, 0, 4, 4, 0, 4.0])], 8, 8),
                                  masks.polygons_to_mask([[0, 0, 4, 0, 4, 4, 0, 4]], 8, 8))


def test_mask_rle_round_trip():
    rng = np.random.default_rng(0)
    mask = rng.random((37, 53)) > 0.6
    rle = masks.mask_to_rle(mask)
    assert rle["size"] == [37, 53] and isinstance(rle["counts"], str)
    json.dumps(rle)  # JSON-ready
    np.testing.assert_array_equal(masks.rle_to_mask(rle), mask)


def test_uncompressed_rle_decodes_like_compressed():
    mask = np.zeros((20, 30), dtype=bool)
    mask[3:9, 4:20] = True
    mask[12:18, 25:30] = True
    flat = mask.ravel(order="F").astype(np.int8)
    bounds = np.concatenate([[0], np.flatnonzero(np.diff(flat)) + 1, [flat.size]])
    uncompressed = {"size": [20, 30], "counts": np.diff(bounds).tolist()}
    np.testing.assert_array_equal(masks.rle_to_mask(uncompressed), mask)
    np.testing.assert_array_equal(masks.rle_to_mask(masks.mask_to_rle(mask)), mask)


def test_mask_to_polygon_and_back():
    mask = np.zeros((60, 80), dtype=bool)
    mask[10:40, 20:50] = True
    mask[50:52, 70:72] = True  # a smaller second region is dropped
    polygon = masks.mask_to_polygon(mask)
    assert polygon.dtype == np.float64 and polygon.ndim == 1 and polygon.size % 2 == 0 and polygon.size >= 6
    xs, ys = polygon[0::2], polygon[1::2]
    assert (xs.min(), xs.max(), ys.min(), ys.max()) == (20, 50, 10, 40)  # on the pixel edges, not centres
    back = masks.polygons_to_mask([polygon], 60, 80)
    largest = np.zeros_like(mask)
    largest[10:40, 20:50] = True
    assert masks.polygon_iou(polygon, largest) > 0.97
    assert (back & ~largest).sum() == 0
    assert masks.mask_to_polygon(np.zeros((5, 5), dtype=bool)).size == 0


def test_mask_bbox_is_tight():
    mask = np.zeros((30, 40), dtype=bool)
    mask[5:12, 7:20] = True
    mask[25, 39] = True
    np.testing.assert_array_equal(masks.mask_bbox_xywh(mask), [7, 5, 33, 21])
    single = np.zeros((10, 10), dtype=bool)
    single[4, 6] = True
    np.testing.assert_array_equal(masks.mask_bbox_xywh(single), [6, 4, 1, 1])
    np.testing.assert_array_equal(masks.mask_bbox_xywh(np.zeros((4, 4), dtype=bool)), [0, 0, 0, 0])
    # Agrees with pycocotools' box of the same mask.
    rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    np.testing.assert_array_equal(masks.mask_bbox_xywh(mask), coco_mask.toBbox(rle))


def test_annotation_mask_matches_its_encoding(tiny_coco_dict):
    dataset = CocoDataset.from_dict(tiny_coco_dict())
    for annotation in dataset.iter_annotations():
        image = dataset.image(annotation.image_id)
        mask = annotation.mask(image.height, image.width)
        assert mask.shape == (image.height, image.width)
        # The test data's boxes are the tight boxes of the masks for the rectangles (RLE annotations).
        if annotation.rle is not None:
            np.testing.assert_array_equal(masks.mask_bbox_xywh(mask), annotation.bbox_xywh)
            assert mask.sum() == annotation.area
        # Keypoints lie on their figure's mask.
        if annotation.keypoints is not None:
            labelled = annotation.keypoints[annotation.keypoints[:, 2] > 0]
            assert mask[labelled[:, 1].astype(int), labelled[:, 0].astype(int)].all()


def test_data_merge_command(tiny_coco_dict, write_coco, tmp_path, capsys):
    from amateur_drawings.cli.main import main

    path = write_coco(tiny_coco_dict())
    out = tmp_path / "merged.json"
    assert main(["data", "merge", str(path), str(path), "--out", str(out)]) == 1
    assert "give file_name_prefixes" in capsys.readouterr().err
    assert main(["data", "merge", str(path), str(path), "--out", str(out), "--prefix", "a/", "--prefix", "b/"]) == 0
    merged = load_coco(out)
    assert len(merged) == 6 and merged.num_annotations == 8
    assert sum(i.file_name.startswith("b/") for i in merged.iter_images()) == 3
