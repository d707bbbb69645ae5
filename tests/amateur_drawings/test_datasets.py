"""Tests of amateur_drawings.datasets: detection targets, top-down pose crops and heatmaps, flips, decoding."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from torchvision import tv_tensors
from torchvision.transforms import v2

from amateur_drawings.coco import load_coco
from amateur_drawings.coco.masks import mask_bbox_xywh, mask_to_polygon, mask_to_rle
from amateur_drawings.coco.schema import KEYPOINT_NAMES, category_dict
from amateur_drawings.datasets import (
    DrawingsDetectionDataset,
    DrawingsPoseDataset,
    RandomHorizontalFlip,
    collate_detection,
    detection_transforms,
)
from amateur_drawings.datasets.heatmaps import (
    IMAGENET_MEAN_RGB,
    IMAGENET_STD_RGB,
    box_to_center_scale,
    crop_affine,
    crop_to_image,
    heatmaps_to_keypoints,
    keypoints_to_heatmaps,
    warp_crop,
)
from amateur_drawings.datasets.pose import photo_augment
from amateur_drawings.errors import ImageLoadError

K = {name: i for i, name in enumerate(KEYPOINT_NAMES)}
INK = (40, 40, 160)
BLOB = (255, 0, 0)
REPO_ROOT = Path(__file__).resolve().parents[2]


def figure_keypoints(cx: float, cy: float, s: float) -> np.ndarray:
    """A figure facing the viewer: its left side (``left_*``) at larger x, as in COCO."""
    offsets = {
        "nose": (0, -3), "eye": (0.3, -3.2), "ear": (0.6, -3.0), "shoulder": (1.0, -2.0), "elbow": (1.6, -1.2),
        "wrist": (2.0, -0.4), "hip": (0.6, 0.5), "knee": (0.7, 1.7), "ankle": (0.8, 2.9),
    }
    keypoints = np.zeros((17, 3))
    for name, index in K.items():
        part = name.split("_")[-1]
        dx, dy = offsets[part]
        side = 1 if name.startswith("left_") else -1 if name.startswith("right_") else 0
        keypoints[index] = (cx + side * dx * s, cy + dy * s, 2)
    return keypoints


def draw_figure(mask: np.ndarray, keypoints: np.ndarray, s: float) -> None:
    """Head, body ellipse and limbs through the keypoints, filled into ``mask`` (uint8)."""
    point = {name: tuple(int(round(v)) for v in keypoints[i, :2]) for name, i in K.items()}
    cx, cy = point["nose"][0], point["nose"][1] + 3 * s
    cv2.circle(mask, point["nose"], int(round(0.9 * s)), 1, -1)
    cv2.ellipse(mask, (int(cx), int(round(cy - 0.7 * s))), (int(round(1.1 * s)), int(round(1.6 * s))), 0, 0, 360, 1, -1)
    thickness = max(2, int(round(0.4 * s)))
    for side in ("left", "right"):
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("hip", "knee"), ("knee", "ankle")):
            cv2.line(mask, point[f"{side}_{a}"], point[f"{side}_{b}"], 1, thickness)


def write_fixture(root: Path) -> tuple[Path, Path]:
    """Three images: two figures (polygon masks, one with a keypoint at v = 0), none, one figure with an RLE mask
    and a red blob on its left wrist. Returns (annotations.json, images dir)."""
    images_dir = root / "images"
    images_dir.mkdir(parents=True)
    layouts = {
        1: ((200, 160), [(60, 80, 8), (140, 85, 10)], "polygon"),
        2: ((120, 100), [], "polygon"),
        3: ((180, 200), [(90, 100, 14)], "rle"),
    }
    images, annotations = [], []
    for image_id, ((width, height), figures, encoding) in layouts.items():
        pixels = np.full((height, width, 3), 255, np.uint8)
        for cx, cy, s in figures:
            keypoints = figure_keypoints(cx, cy, s)
            mask = np.zeros((height, width), np.uint8)
            draw_figure(mask, keypoints, s)
            pixels[mask > 0] = INK
            if encoding == "rle":
                cv2.circle(pixels, tuple(int(v) for v in keypoints[K["left_wrist"], :2]), 3, BLOB, -1)
                segmentation = mask_to_rle(mask > 0)
                bbox = mask_bbox_xywh(mask > 0)
            else:
                polygon = mask_to_polygon(mask)
                segmentation = [polygon.tolist()]
                from amateur_drawings.coco.masks import polygons_to_mask

                bbox = mask_bbox_xywh(polygons_to_mask([polygon], height, width))
            if len(annotations) == 0:
                keypoints[K["left_ear"]] = 0  # unlabelled
            annotations.append({
                "id": len(annotations) + 1, "image_id": image_id, "category_id": 1, "iscrowd": 0,
                "bbox": bbox.tolist(), "area": float(mask.sum()), "segmentation": segmentation,
                "keypoints": keypoints.reshape(-1).tolist(), "num_keypoints": int((keypoints[:, 2] > 0).sum()),
            })
        cv2.imwrite(str(images_dir / f"{image_id:03d}.png"), pixels[:, :, ::-1])
        images.append({"id": image_id, "file_name": f"{image_id:03d}.png", "width": width, "height": height,
                       "attributes": {"schema": "conventional", "style": "solid"}})
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": annotations, "categories": [category_dict()]}))
    return path, images_dir


@pytest.fixture()
def fixture_data(tmp_path):
    path, images_dir = write_fixture(tmp_path)
    return load_coco(path), images_dir


# --- detection ------------------------------------------------------------------------------------------------
def test_detection_target_shapes_dtypes_and_values(fixture_data):
    dataset, images_dir = fixture_data
    detection = DrawingsDetectionDataset(dataset, images_dir)
    assert len(detection) == 3
    image, target = detection[0]
    assert isinstance(image, tv_tensors.Image) and image.dtype == torch.uint8 and image.shape == (3, 160, 200)
    assert isinstance(target["boxes"], tv_tensors.BoundingBoxes)
    assert target["boxes"].format == tv_tensors.BoundingBoxFormat.XYXY and target["boxes"].canvas_size == (160, 200)
    assert target["boxes"].shape == (2, 4) and target["boxes"].dtype == torch.float32
    assert isinstance(target["masks"], tv_tensors.Mask) and target["masks"].dtype == torch.uint8
    assert target["masks"].shape == (2, 160, 200)
    assert target["labels"].dtype == torch.int64 and target["labels"].tolist() == [1, 1]
    assert target["image_id"] == 1
    assert target["area"].shape == (2,) and target["iscrowd"].dtype == torch.int64
    assert target["keypoints"].shape == (2, 17, 3) and target["keypoints"].dtype == torch.float32
    assert "keypoints_visibility" not in target

    annotations = dataset.annotations_for(1)
    for index, annotation in enumerate(annotations):
        np.testing.assert_allclose(target["boxes"][index].numpy(), annotation.bbox_xyxy, atol=1e-4)
        np.testing.assert_array_equal(target["masks"][index].numpy(), annotation.mask(160, 200).astype(np.uint8))
        np.testing.assert_allclose(target["keypoints"][index].numpy(), annotation.keypoints, atol=1e-4)
    np.testing.assert_array_equal(image.permute(1, 2, 0).numpy()[80, 60], INK)


def test_detection_rle_mask_matches_annotation_mask(fixture_data):
    dataset, images_dir = fixture_data
    _, target = DrawingsDetectionDataset(dataset, images_dir)[2]
    (annotation,) = dataset.annotations_for(3)
    assert annotation.rle is not None
    np.testing.assert_array_equal(target["masks"][0].numpy(), annotation.mask(200, 180).astype(np.uint8))


def test_detection_image_without_annotations_gives_empty_tensors(fixture_data):
    dataset, images_dir = fixture_data
    image, target = DrawingsDetectionDataset(dataset, images_dir, transforms=detection_transforms(train=True))[1]
    assert image.shape == (3, 100, 120) and image.dtype == torch.float32
    assert target["boxes"].shape == (0, 4)
    assert target["masks"].shape == (0, 100, 120)
    assert target["labels"].shape == (0,) and target["labels"].dtype == torch.int64
    assert target["area"].shape == (0,) and target["iscrowd"].shape == (0,)
    assert target["keypoints"].shape == (0, 17, 3)


def test_detection_flip_keeps_boxes_on_masks_and_swaps_keypoints(fixture_data):
    dataset, images_dir = fixture_data
    plain = DrawingsDetectionDataset(dataset, images_dir)
    flipped = DrawingsDetectionDataset(dataset, images_dir, transforms=detection_transforms(train=True, flip_prob=1.0))
    image, target = plain[0]
    image_f, target_f = flipped[0]
    width = 200
    np.testing.assert_allclose(image_f.numpy(), image.numpy()[:, :, ::-1] / 255.0, atol=1e-6)
    for box, mask in zip(target_f["boxes"], target_f["masks"]):
        np.testing.assert_allclose(box.numpy(), _tight_box_xyxy(mask.numpy()), atol=1e-4)
    points, points_f = target["keypoints"].numpy(), target_f["keypoints"].numpy()
    for left, right in (("left_wrist", "right_wrist"), ("left_ankle", "right_ankle")):
        i, j = K[left], K[right]
        # The figure's left stays at the image's right: after the mirror it is the old right wrist.
        assert (points_f[:, i, 0] > points_f[:, j, 0]).all()
        np.testing.assert_allclose(points_f[:, i, 0], width - 1 - points[:, j, 0], atol=1e-4)
        np.testing.assert_allclose(points_f[:, i, 1], points[:, j, 1], atol=1e-4)
    # Visibility travels with its keypoint: the unlabelled left ear is now the right ear.
    assert points[0, K["left_ear"], 2] == 0 and points[0, K["right_ear"], 2] == 2
    assert points_f[0, K["right_ear"], 2] == 0 and points_f[0, K["left_ear"], 2] == 2
    assert (points_f[0, K["right_ear"], :2] == 0).all()


def _tight_box_xyxy(mask: np.ndarray) -> np.ndarray:
    x, y, w, h = mask_bbox_xywh(mask > 0)
    return np.array([x, y, x + w, y + h])


def test_detection_resize_moves_everything_together(fixture_data):
    dataset, images_dir = fixture_data
    image, target = DrawingsDetectionDataset(dataset, images_dir, transforms=detection_transforms(False, min_size=80))[0]
    assert image.shape == (3, 80, 100)
    assert target["masks"].shape == (2, 80, 100) and target["boxes"].canvas_size == (80, 100)
    _, original = DrawingsDetectionDataset(dataset, images_dir)[0]
    np.testing.assert_allclose(target["boxes"].numpy(), original["boxes"].numpy() / 2, atol=1e-4)
    np.testing.assert_allclose(target["keypoints"][..., :2].numpy(), original["keypoints"][..., :2].numpy() / 2, atol=1e-4)


def test_detection_refuses_torchvision_flip(fixture_data):
    dataset, images_dir = fixture_data
    with pytest.raises(ValueError, match="RandomHorizontalFlip"):
        DrawingsDetectionDataset(dataset, images_dir, transforms=v2.Compose([v2.RandomHorizontalFlip()]))
    DrawingsDetectionDataset(dataset, images_dir, transforms=v2.Compose([RandomHorizontalFlip()]))


def test_detection_missing_image_names_file_and_id(fixture_data):
    dataset, images_dir = fixture_data
    (images_dir / "003.png").unlink()
    detection = DrawingsDetectionDataset(dataset, images_dir)
    with pytest.raises(ImageLoadError, match=r"image id 3.*003\.png|003\.png.*image id 3"):
        detection[2]


def test_collate_detection_through_a_dataloader(fixture_data):
    dataset, images_dir = fixture_data
    detection = DrawingsDetectionDataset(dataset, images_dir, image_ids=[3, 1])
    loader = torch.utils.data.DataLoader(detection, batch_size=2, collate_fn=collate_detection)
    images, targets = next(iter(loader))
    assert isinstance(images, list) and isinstance(targets, list)
    assert [t["image_id"] for t in targets] == [3, 1]
    assert [tuple(i.shape) for i in images] == [(3, 200, 180), (3, 160, 200)]


# --- pose: geometry -------------------------------------------------------------------------------------------
def test_box_to_center_scale_pads_to_three_by_four():
    center, scale = box_to_center_scale(np.array([10, 20, 100, 20]), 0.75, padding=1.25)
    np.testing.assert_allclose(center, [60, 30])
    np.testing.assert_allclose(scale, [125, 100 / 0.75 * 1.25])  # a wide box: vertical padding
    _, scale = box_to_center_scale(np.array([0, 0, 30, 200]), 0.75, padding=1.0)
    np.testing.assert_allclose(scale, [150, 200])  # a tall box: horizontal padding


def test_heatmaps_to_keypoints_refines_toward_higher_neighbour():
    heatmaps = np.zeros((2, 64, 48), np.float32)
    heatmaps[0, 20, 10] = 1.0
    heatmaps[0, 20, 11] = 0.6  # right neighbour higher than the left one
    heatmaps[0, 19, 10] = 0.5  # upper neighbour higher than the lower one
    heatmaps[1, 5, 0] = 1.0  # on the border: no refinement along x
    heatmaps[1, 5, 1] = 0.9
    coords, maxvals = heatmaps_to_keypoints(heatmaps)
    np.testing.assert_allclose(coords[0], [10.25, 19.75])
    np.testing.assert_allclose(coords[1], [0.0, 5.0])
    np.testing.assert_allclose(maxvals, [1.0, 1.0])
    coords_input, _ = heatmaps_to_keypoints(heatmaps[None], stride=4)
    assert coords_input.shape == (1, 2, 2)
    np.testing.assert_allclose(coords_input[0, 0], (np.array([10.25, 19.75]) + 0.5) * 4 - 0.5)


def test_keypoints_to_heatmaps_weights_and_peaks():
    keypoints = np.array([[50.0, 70.0, 2], [50.0, 70.0, 0], [300.0, 70.0, 2], [-20.0, 10.0, 1]] + [[0, 0, 0]] * 13)
    heatmaps, weight = keypoints_to_heatmaps(keypoints, (192, 256), stride=4, sigma=2.0)
    assert heatmaps.shape == (17, 64, 48) and heatmaps.dtype == np.float32
    assert weight.tolist()[:4] == [1, 0, 0, 0]
    assert (heatmaps[1:4] == 0).all()
    coords, maxvals = heatmaps_to_keypoints(heatmaps[:1], stride=4)
    np.testing.assert_allclose(coords[0], [50, 70], atol=1.5)
    assert maxvals[0] > 0.9


# --- pose: dataset --------------------------------------------------------------------------------------------
def test_pose_sample_shapes_and_normalisation(fixture_data):
    dataset, images_dir = fixture_data
    pose = DrawingsPoseDataset(dataset, images_dir)
    assert len(pose) == 3  # one sample per annotation with keypoints; the empty image gives none
    sample = pose[0]
    assert sample["image"].shape == (3, 256, 192) and sample["image"].dtype == torch.float32
    assert sample["heatmaps"].shape == (17, 64, 48) and sample["target_weight"].shape == (17,)
    assert sample["keypoints"].shape == (17, 3) and sample["affine"].shape == (2, 3)
    assert (sample["image_id"], sample["annotation_id"]) == (1, 1)
    # ImageNet normalisation of the ink under a keypoint (the head is drawn in INK round the nose).
    ink = (np.array(INK) / 255.0 - np.array(IMAGENET_MEAN_RGB)) / np.array(IMAGENET_STD_RGB)
    x, y = (int(round(v)) for v in sample["keypoints"][K["nose"], :2].tolist())
    np.testing.assert_allclose(sample["image"][:, y, x].numpy(), ink, atol=0.05)


def test_pose_crop_pads_wide_boxes_vertically(tmp_path):
    width, height = 300, 200
    keypoints = figure_keypoints(150, 100, 6)
    keypoints[K["left_wrist"], 0], keypoints[K["right_wrist"], 0] = 250, 50  # arms spread: a wide box
    mask = np.zeros((height, width), np.uint8)
    draw_figure(mask, keypoints, 6)
    cv2.imwrite(str(tmp_path / "wide.png"), np.where(mask[..., None] > 0, 0, 255).astype(np.uint8).repeat(3, 2))
    bbox = mask_bbox_xywh(mask > 0)
    coco = {
        "images": [{"id": 1, "file_name": "wide.png", "width": width, "height": height}],
        "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": bbox.tolist(), "iscrowd": 0,
                         "segmentation": [mask_to_polygon(mask).tolist()], "keypoints": keypoints.ravel().tolist(),
                         "num_keypoints": 17}],
        "categories": [category_dict()],
    }
    (tmp_path / "a.json").write_text(json.dumps(coco))
    sample = DrawingsPoseDataset(load_coco(tmp_path / "a.json"), tmp_path, pad_value=255)[0]  # white beyond the page
    affine = sample["affine"].numpy()
    x, y, w, h = bbox
    assert w > 0.75 * h
    np.testing.assert_allclose(affine[0, 0], 192 / (1.25 * w))  # the width fills the crop (inside the padding)
    np.testing.assert_allclose(affine[1, 1], affine[0, 0])  # same zoom both ways: nothing squashed
    crop = sample["image"].numpy().mean(axis=0)
    ink_rows = np.flatnonzero((crop < 0).sum(axis=1) > 0)
    ink_columns = np.flatnonzero((crop < 0).sum(axis=0) > 0)
    assert ink_columns.min() >= 192 * 0.1 - 2 and ink_columns.max() <= 192 * 0.9 + 2
    assert ink_rows.min() > 40 and ink_rows.max() < 216  # paper above and below: vertical padding


@pytest.mark.parametrize("augment", [False, True])
def test_pose_heatmap_peaks_map_back_to_the_keypoints(fixture_data, augment):
    dataset, images_dir = fixture_data
    torch.manual_seed(0)
    pose = DrawingsPoseDataset(dataset, images_dir, train=augment, flip_prob=0.0, rotation_prob=1.0)
    for index in range(len(pose)):
        sample = pose[index]
        weight = sample["target_weight"].numpy() > 0
        keypoints = sample["keypoints"].numpy()
        heatmap_coords, _ = heatmaps_to_keypoints(sample["heatmaps"].numpy(), stride=1)
        expected = (keypoints[:, :2] + 0.5) / 4 - 0.5
        assert np.abs(heatmap_coords - expected)[weight].max() <= 1.0
        crop_coords, _ = heatmaps_to_keypoints(sample["heatmaps"].numpy(), stride=4)
        image_coords = crop_to_image(crop_coords, sample["affine"].numpy())
        annotation = dataset.annotation_at(int(pose.rows[index]))
        image_px_per_input_px = 1.0 / abs(np.linalg.det(sample["affine"].numpy()[:, :2])) ** 0.5
        error = np.linalg.norm(image_coords - annotation.keypoints[:, :2], axis=1)[weight]
        assert error.max() <= 4 * image_px_per_input_px
        assert weight.sum() >= 12


def test_pose_target_weight_zero_for_unlabelled(fixture_data):
    dataset, images_dir = fixture_data
    sample = DrawingsPoseDataset(dataset, images_dir)[0]
    assert sample["target_weight"][K["left_ear"]] == 0
    assert sample["heatmaps"][K["left_ear"]].abs().max() == 0
    assert sample["target_weight"][K["right_ear"]] == 1


def test_pose_flip_mirrors_image_and_swaps_left_right(fixture_data):
    dataset, images_dir = fixture_data
    options = dict(scale_factor=0.0, rotation_prob=0.0, image_ids=[3])
    plain = DrawingsPoseDataset(dataset, images_dir, **options)[0]
    flipped = DrawingsPoseDataset(dataset, images_dir, train=True, flip_prob=1.0, **options)[0]
    left, right = K["left_wrist"], K["right_wrist"]
    for sample in (plain, flipped):
        # COCO: the figure's left wrist is at the image's right, before and after the mirror.
        assert sample["keypoints"][left, 0] > sample["keypoints"][right, 0]
    # The red blob drawn on the original left wrist is mirrored onto the flipped sample's right wrist.
    assert _is_red(plain, left) and not _is_red(plain, right)
    assert _is_red(flipped, right) and not _is_red(flipped, left)
    # The returned affine includes the mirror: crop_to_image finds the blob where it is in the image.
    (annotation,) = dataset.annotations_for(3)
    back = crop_to_image(flipped["keypoints"].numpy()[right, :2], flipped["affine"].numpy())
    np.testing.assert_allclose(back, annotation.keypoints[left, :2], atol=1e-6)


def _is_red(sample: dict, keypoint: int) -> bool:
    x, y = (int(round(v)) for v in sample["keypoints"][keypoint, :2].tolist())
    rgb = sample["image"][:, y, x].numpy() * np.array(IMAGENET_STD_RGB) + np.array(IMAGENET_MEAN_RGB)
    return bool(rgb[0] > 0.8 and rgb[1] < 0.3 and rgb[2] < 0.3)


def test_torch_free_modules_import_without_torch():
    code = (
        "import sys, amateur_drawings.viz.overlays, amateur_drawings.datasets.heatmaps, amateur_drawings.datasets; "
        "assert 'torch' not in sys.modules, 'torch was imported'"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_pose_photo_augmentation_changes_pixels_not_geometry(fixture_data):
    dataset, images_dir = fixture_data
    options = dict(train=True, flip_prob=0.5, rotation_prob=0.6)
    plain = DrawingsPoseDataset(dataset, images_dir, **options)
    photo = DrawingsPoseDataset(dataset, images_dir, photo_prob=1.0, **options)
    changed = 0
    for index in range(len(plain)):
        torch.manual_seed(index)
        before = plain[index]
        torch.manual_seed(index)
        after = photo[index]
        # The same crop geometry: targets, keypoints and affine are those of the sample without it.
        for key in ("heatmaps", "target_weight", "keypoints", "affine"):
            assert torch.equal(before[key], after[key]), key
        changed += int(not torch.equal(before["image"], after["image"]))
    assert changed >= 2  # a crop whose every draw comes up "no change" is possible, all three is not (p ~ 1e-3)


def test_photo_augment_draws_each_condition():
    crop = np.zeros((64, 48, 3), np.uint8)
    crop[:, :24] = (200, 190, 180)  # paper on the left, ink on the right: contrast to lose
    crop[:, 24:] = (30, 40, 60)
    outputs = [photo_augment(crop, np.random.default_rng(seed)) for seed in range(200)]
    assert all(out.shape == crop.shape and out.dtype == np.uint8 for out in outputs)
    contrast = [float(out[:, :24].mean() - out[:, 24:].mean()) for out in outputs]
    original = float(crop[:, :24].mean() - crop[:, 24:].mean())
    assert min(contrast) < 0.7 * original  # low contrast drawn
    grey = [out for out in outputs if np.abs(out.astype(int) - out.mean(axis=2, keepdims=True)).max() <= 2]
    assert 5 <= len(grey) <= 45  # grey about one in ten
    edge = [np.abs(np.diff(out[32, 20:28].astype(int), axis=0)).max() for out in outputs]
    assert min(edge) < 0.6 * max(edge)  # some crops blurred
    assert sum(np.array_equal(out, crop) for out in outputs) >= 1  # and some left alone


def _ink(crop: np.ndarray) -> float:
    return float((255.0 - crop.astype(np.float64)).sum())


@pytest.mark.parametrize("offset", [0.0, 0.3, 0.5, 0.8])
def test_an_antialiased_crop_keeps_a_thin_line_that_sampling_drops(offset):
    # A 12 MP photo's pencil line: 1 px wide, shrunk 12 times into the crop. Every column offset keeps its ink.
    image = np.full((1200, 1200, 3), 255, np.uint8)
    image[:, 600] = 0
    zoom = 1 / 12
    affine = np.array([[zoom, 0.0, -offset], [0.0, zoom, 0.0]])
    expected = _ink(image) * zoom ** 2
    antialiased = warp_crop(image, affine, (100, 100), pad_value=255, antialias=True)
    assert abs(_ink(antialiased) - expected) < 0.1 * expected
    assert (antialiased[:, :, 0].min(axis=1) <= 255 - 5).all()  # a line in every row, not dots
    sampled = [_ink(warp_crop(image, np.array([[zoom, 0.0, -o], [0.0, zoom, 0.0]]), (100, 100), pad_value=255))
               for o in np.linspace(0, 1, 12, endpoint=False)]
    assert min(sampled) < 0.5 * expected  # bilinear alone loses the line at some offsets


def test_antialiasing_moves_nothing_and_leaves_enlargements_alone():
    image = np.full((900, 700, 3), 255, np.uint8)
    cv2.circle(image, (420, 300), 60, (0, 0, 0), -1)
    centre, scale = box_to_center_scale(np.array([300.0, 150.0, 260.0, 330.0]))
    for rotation in (0.0, 25.0):
        affine = crop_affine(centre, scale, (96, 128), rotation)
        crops = [warp_crop(image, affine, (96, 128), pad_value=255, antialias=a)[..., 0] for a in (False, True)]
        centroids = [np.argwhere(c < 128).mean(axis=0) for c in crops]
        np.testing.assert_allclose(centroids[0], centroids[1], atol=0.3)
        assert abs((crops[0] < 128).sum() - (crops[1] < 128).sum()) < 0.05 * (crops[0] < 128).sum()
    # Partly off the image: the outside is pad_value with or without.
    off = crop_affine(np.array([20.0, 20.0]), np.array([600.0, 800.0]), (96, 128))
    crops = [warp_crop(image, off, (96, 128), pad_value=0, antialias=a) for a in (False, True)]
    assert (crops[1][:40, :40] == 0).all() and (crops[0][:40, :40] == 0).all()
    grown = crop_affine(centre, scale / 4, (96, 128))  # zoom above 1: the same bilinear crop
    np.testing.assert_array_equal(warp_crop(image, grown, (96, 128), antialias=True),
                                  warp_crop(image, grown, (96, 128)))
