"""Tests for coordinate frames: crop/resize synthetic images for real and check the remapped annotations agree."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from amateur_drawings.images.frames import FrameTransform, infer_frame

RECORDED_WH = (640, 480)
SIGMA_PX = 2.0


@dataclasses.dataclass
class Scene:
    """A figure in the recorded frame: mask, its polygons, box, keypoints and one heat channel per keypoint."""

    mask: np.ndarray  # (H, W) uint8
    polygons: list[list[float]]
    bbox_xywh: np.ndarray  # (4,)
    keypoints: np.ndarray  # (17, 3)
    heat: np.ndarray  # (H, W, 17) float32, a Gaussian at each labelled keypoint


def make_scene(seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    width, height = RECORDED_WH
    mask = np.zeros((height, width), np.uint8)
    # A tall figure (taller than wide, like most drawn people) made of random ellipses: body, head, limbs.
    for _ in range(6):
        centre = (int(rng.integers(260, 380)), int(rng.integers(120, 380)))
        axes = (int(rng.integers(15, 45)), int(rng.integers(30, 70)))
        cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, thickness=-1)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    # Contour points are pixel indices; +0.5 puts them at pixel centres in COCO's continuous coordinates.
    polygons = [(contour.reshape(-1, 2) + 0.5).ravel().tolist() for contour in contours if len(contour) >= 3]
    rows, columns = np.nonzero(mask)
    bbox = np.array([columns.min(), rows.min(), columns.max() + 1 - columns.min(), rows.max() + 1 - rows.min()], float)

    # Keypoints well inside the figure, so that no crop cuts their Gaussian.
    inner_rows, inner_columns = np.nonzero(cv2.erode(mask, np.ones((21, 21), np.uint8)))
    chosen = rng.choice(len(inner_rows), size=17, replace=False)
    keypoints = np.zeros((17, 3))
    keypoints[:, 0] = inner_columns[chosen] + rng.uniform(0, 1, 17)
    keypoints[:, 1] = inner_rows[chosen] + rng.uniform(0, 1, 17)
    keypoints[:, 2] = 2
    keypoints[[3, 4], 2] = 1
    keypoints[[7, 11, 15]] = 0  # unlabelled: COCO writes 0, 0, 0

    centres_x = np.arange(width) + 0.5
    centres_y = np.arange(height) + 0.5
    heat = np.zeros((height, width, 17), np.float32)
    for index, (x, y, visibility) in enumerate(keypoints):
        if visibility > 0:
            heat[..., index] = np.exp(
                -((centres_y[:, None] - y) ** 2 + (centres_x[None, :] - x) ** 2) / (2 * SIGMA_PX**2)
            )
    return Scene(mask, polygons, bbox, keypoints, heat)


def crop_and_resize(array: np.ndarray, crop_xyxy: tuple[int, int, int, int], out_wh: tuple[int, int]) -> np.ndarray:
    """What a dataset copier does: integer crop, then cv2 area resize."""
    x0, y0, x1, y1 = crop_xyxy
    cropped = array[y0:y1, x0:x1]
    if cropped.ndim == 2:
        return cv2.resize(np.ascontiguousarray(cropped), out_wh, interpolation=cv2.INTER_AREA)
    # cv2's area resize takes at most 4 channels at non-integer scales: one channel at a time.
    whole = (0, 0, x1 - x0, y1 - y0)
    return np.stack([crop_and_resize(cropped[..., index], whole, out_wh) for index in range(cropped.shape[2])], axis=-1)


def centroids(heat: np.ndarray) -> np.ndarray:
    """``(17, 2)`` Gaussian centres found in a resized heat stack, in continuous coordinates."""
    height, width = heat.shape[:2]
    total = heat.sum(axis=(0, 1))
    x = (heat * (np.arange(width) + 0.5)[None, :, None]).sum(axis=(0, 1)) / np.maximum(total, 1e-12)
    y = (heat * (np.arange(height) + 0.5)[:, None, None]).sum(axis=(0, 1)) / np.maximum(total, 1e-12)
    return np.stack([x, y], axis=1)


def rasterise(polygons: list[list[float]], out_wh: tuple[int, int]) -> np.ndarray:
    canvas = np.zeros((out_wh[1], out_wh[0]), np.uint8)
    # fillPoly works in pixel indices: a continuous coordinate c is index c - 0.5; 8 fractional bits.
    points = [np.round((np.reshape(p, (-1, 2)) - 0.5) * 256).astype(np.int32) for p in polygons]
    cv2.fillPoly(canvas, points, 1, shift=8)
    return canvas


def iou(first: np.ndarray, second: np.ndarray) -> float:
    first, second = first.astype(bool), second.astype(bool)
    return float((first & second).sum() / (first | second).sum())


def bbox_of(mask: np.ndarray) -> np.ndarray:
    rows, columns = np.nonzero(mask)
    return np.array([columns.min(), rows.min(), columns.max() + 1 - columns.min(), rows.max() + 1 - rows.min()], float)


CASES = {
    # name: (padding_px used by the copier, scale applied after cropping, crop or whole image)
    "identity": (0, 1.0, False),
    "uniform_downscale": (0, 0.25, False),
    "uniform_odd_downscale": (0, 0.37, False),
    "crop": (0, 1.0, True),
    "crop_downscale": (0, 0.37, True),
    "crop_padding_downscale": (12, 0.5, True),
}


@pytest.mark.parametrize("case", CASES)
def test_remapped_annotations_match_the_cropped_resized_image(case):
    padding, scale, cropped = CASES[case]
    scene = make_scene()
    width, height = RECORDED_WH
    if cropped:
        x, y, w, h = scene.bbox_xywh.astype(int)
        crop = (max(0, x - padding), max(0, y - padding), min(width, x + w + padding), min(height, y + h + padding))
    else:
        crop = (0, 0, width, height)
    disk_wh = (round((crop[2] - crop[0]) * scale), round((crop[3] - crop[1]) * scale))
    truth_mask = crop_and_resize(scene.mask.astype(np.float32), crop, disk_wh) >= 0.5
    truth_heat = crop_and_resize(scene.heat, crop, disk_wh)

    result = infer_frame(RECORDED_WH, disk_wh, scene.bbox_xywh[None], padding_px=padding)

    assert result.consistent and not result.ambiguous, result.reason
    assert result.kind == {"identity": "identity", "uniform_downscale": "rescale"}.get(
        case.replace("_odd", ""), "crop"
    )
    transform = result.transform
    assert transform.is_identity == (case == "identity")
    assert transform.offset_x == pytest.approx(crop[0]) and transform.offset_y == pytest.approx(crop[1])

    polygon_mask = rasterise(transform.apply_polygons(scene.polygons), disk_wh)
    assert iou(polygon_mask, truth_mask) > 0.9

    rle = mask_utils.encode(np.asfortranarray(scene.mask))
    moved_rle = transform.apply_rle(rle, disk_wh)
    assert moved_rle["size"] == [disk_wh[1], disk_wh[0]] and isinstance(moved_rle["counts"], str)
    assert iou(mask_utils.decode({**moved_rle, "counts": moved_rle["counts"].encode()}), truth_mask) > 0.99

    keypoints = transform.apply_keypoints(scene.keypoints)
    labelled = scene.keypoints[:, 2] > 0
    np.testing.assert_array_equal(keypoints[:, 2], scene.keypoints[:, 2])
    np.testing.assert_array_equal(keypoints[~labelled], scene.keypoints[~labelled])
    distances = np.linalg.norm(keypoints[labelled, :2] - centroids(truth_heat)[labelled], axis=1)
    assert distances.max() < 1.0, distances

    np.testing.assert_allclose(transform.apply_bbox_xywh(scene.bbox_xywh), bbox_of(truth_mask), atol=1.5)


def test_padding_must_be_known_to_find_a_padded_crop():
    scene = make_scene()
    x, y, w, h = scene.bbox_xywh
    padded_disk_wh = (round((w + 24) * 0.5), round((h + 24) * 0.5))
    assert infer_frame(RECORDED_WH, padded_disk_wh, scene.bbox_xywh[None], padding_px=12).kind == "crop"
    unpadded = infer_frame(RECORDED_WH, padded_disk_wh, scene.bbox_xywh[None])
    assert not unpadded.consistent and unpadded.transform is None


def test_crop_uses_the_union_of_all_boxes():
    boxes = np.array([[100, 50, 40, 200], [300, 120, 60, 300]], float)  # union: x 100..360, y 50..420
    result = infer_frame((640, 480), (130, 185), boxes)
    assert result.kind == "crop"
    assert (result.transform.offset_x, result.transform.offset_y) == (100, 50)
    assert result.transform.scale_x == pytest.approx(0.5) and result.transform.scale_y == pytest.approx(0.5)


def test_inconsistent_geometry_names_the_sizes():
    result = infer_frame((1024, 768), (500, 300), np.array([[100, 100, 310, 512]]))
    assert not result.consistent and result.kind == "inconsistent" and result.transform is None
    assert result.reason == "disk 500x300 matches neither the recorded 1024x768 nor the bbox crop 310x512"
    no_boxes = infer_frame((1024, 768), (500, 300), np.zeros((0, 4)))
    assert not no_boxes.consistent and "no usable boxes" in no_boxes.reason


def test_crop_is_never_upscaled():
    result = infer_frame((1024, 768), (620, 1024), np.array([[100, 100, 310, 512]]))
    assert not result.consistent


@pytest.mark.parametrize("disk_wh", [(768, 1024), (384, 512)])
def test_width_height_swap_is_an_orientation_mismatch(disk_wh):
    result = infer_frame((1024, 768), disk_wh, np.array([[100, 100, 310, 200]]))
    assert not result.consistent and result.kind == "orientation_swap" and result.transform is None
    assert result.reason.startswith("width and height swapped: orientation mismatch")


def test_bbox_with_the_image_aspect_is_flagged_ambiguous():
    result = infer_frame((640, 480), (320, 240), np.array([[100, 100, 320, 240]]))
    assert result.consistent and result.kind == "rescale" and result.ambiguous
    assert "bbox crop 320x240 also fits" in result.reason
    whole = infer_frame((640, 480), (320, 240), np.array([[0, 0, 640, 480]]))
    assert whole.kind == "rescale" and not whole.ambiguous


def test_transform_formula_inverse_and_identity():
    transform = FrameTransform(scale_x=0.5, scale_y=0.25, offset_x=10, offset_y=20)
    np.testing.assert_allclose(transform.apply_points([[30, 60], [10, 20]]), [[10, 10], [0, 0]])
    np.testing.assert_allclose(transform.apply_bbox_xywh([30, 60, 8, 8]), [10, 10, 4, 2])
    assert transform.apply_polygons([[30, 60, 50, 100]]) == [[10.0, 10.0, 20.0, 20.0]]
    points = np.random.default_rng(0).uniform(0, 500, (5, 2))
    np.testing.assert_allclose(transform.inverse().apply_points(transform.apply_points(points)), points)
    assert FrameTransform().is_identity and not transform.is_identity
    with pytest.raises(ValueError):
        FrameTransform(scale_x=0)
    with pytest.raises(ValueError):
        transform.apply_keypoints(np.zeros((17, 2)))
    with pytest.raises(ValueError):
        transform.apply_polygons([[1, 2, 3]])


def test_apply_rle_accepts_every_counts_encoding():
    scene = make_scene(seed=1)
    transform = FrameTransform(0.5, 0.5, 200, 40)
    compressed = mask_utils.encode(np.asfortranarray(scene.mask))
    as_text = {**compressed, "counts": compressed["counts"].decode()}
    # Uncompressed RLE: run lengths over the column-major mask, starting with a run of zeros.
    flat = scene.mask.ravel(order="F")
    changes = np.flatnonzero(np.diff(flat)) + 1
    runs = np.diff(np.concatenate([[0], changes, [flat.size]])).tolist()
    uncompressed = {"size": list(scene.mask.shape), "counts": ([0] if flat[0] else []) + runs}
    moved = [transform.apply_rle(rle, (220, 220)) for rle in (compressed, as_text, uncompressed)]
    assert moved[0] == moved[1] == moved[2]


def test_apply_rle_upscale_keeps_pixel_centres_aligned():
    scene = make_scene(seed=2)
    transform = FrameTransform(2.0, 2.0, 230, 100)
    moved = transform.apply_rle(mask_utils.encode(np.asfortranarray(scene.mask)), (400, 600))
    expected = scene.mask[100:400, 230:430].repeat(2, axis=0).repeat(2, axis=1)  # each pixel becomes 2x2
    np.testing.assert_array_equal(mask_utils.decode({**moved, "counts": moved["counts"].encode()}), expected)


def test_apply_rle_outside_the_recorded_image_is_empty():
    mask = np.ones((40, 60), np.uint8)
    moved = FrameTransform(1.0, 1.0, -10, -5).apply_rle(mask_utils.encode(np.asfortranarray(mask)), (80, 50))
    decoded = mask_utils.decode({**moved, "counts": moved["counts"].encode()})
    assert decoded[:5].sum() == 0 and decoded[:, :10].sum() == 0 and decoded[:, 70:].sum() == 0
    assert decoded[5:45, 10:70].all()
