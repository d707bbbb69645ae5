"""Tests of amateur_drawings.viz.overlays: overlays, galleries and the dataset gallery PNG."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from amateur_drawings.coco import load_coco
from amateur_drawings.coco.masks import mask_bbox_xywh, mask_to_polygon, polygons_to_mask
from amateur_drawings.coco.schema import KEYPOINT_NAMES, category_dict
from amateur_drawings.errors import ImageLoadError
from amateur_drawings.images.load import load_image
from amateur_drawings.viz.overlays import (
    draw_annotations,
    image_caption,
    make_gallery,
    render_dataset_gallery,
    save_png,
)

K = {name: i for i, name in enumerate(KEYPOINT_NAMES)}


def _write_dataset(root: Path, count: int = 5, attributes: bool = True) -> tuple[Path, Path]:
    """``count`` white images with one filled-ellipse figure each, keypoints on the mask."""
    images_dir = root / "images"
    images_dir.mkdir(parents=True)
    images, annotations = [], []
    rng = np.random.default_rng(0)
    for image_id in range(1, count + 1):
        width, height = int(rng.integers(300, 500)), int(rng.integers(300, 500))
        mask = np.zeros((height, width), np.uint8)
        cx, cy = width // 2, height // 2
        cv2.ellipse(mask, (cx, cy), (width // 6, height // 3), 0, 0, 360, 1, -1)
        polygon = mask_to_polygon(mask)
        ys, xs = np.nonzero(mask)
        picks = rng.choice(len(xs), 17, replace=False)
        keypoints = np.stack([xs[picks], ys[picks], np.full(17, 2)], axis=1).astype(float)
        pixels = np.full((height, width, 3), 255, np.uint8)
        pixels[mask > 0] = (200, 200, 200)
        cv2.imwrite(str(images_dir / f"{image_id}.png"), pixels)
        record = {"id": image_id, "file_name": f"{image_id}.png", "width": width, "height": height}
        if attributes:
            record["attributes"] = {"schema": "tadpole", "style": "stick", "medium": "crayon",
                                    "failure_modes": {"open_outline": True, "detached_limb": False}}
        images.append(record)
        annotations.append({
            "id": image_id, "image_id": image_id, "category_id": 1, "iscrowd": 0,
            "bbox": mask_bbox_xywh(polygons_to_mask([polygon], height, width)).tolist(),
            "segmentation": [polygon.tolist()], "keypoints": keypoints.ravel().tolist(), "num_keypoints": 17,
        })
    path = root / "annotations.json"
    path.write_text(json.dumps({"images": images, "annotations": annotations, "categories": [category_dict()]}))
    return path, images_dir


def test_draw_annotations_changes_mask_pixels_only_where_asked(tmp_path):
    path, images_dir = _write_dataset(tmp_path, count=1)
    dataset = load_coco(path)
    (annotation,) = dataset.annotations_for(1)
    image = load_image(images_dir / "1.png")
    before = image.copy()
    drawn = draw_annotations(image, [annotation], show_box=False, show_skeleton=False)
    assert drawn.shape == image.shape and drawn.dtype == np.uint8
    np.testing.assert_array_equal(image, before)  # the input is not modified
    mask = annotation.mask(*image.shape[:2])
    changed = (drawn != image).any(axis=2)
    assert changed[mask].mean() > 0.95
    far = cv2.dilate(mask.astype(np.uint8), np.ones((9, 9), np.uint8)) == 0
    assert not changed[far].any()


def test_draw_annotations_skeleton_and_box(tmp_path):
    image = np.full((200, 200, 3), 255, np.uint8)
    keypoints = np.zeros((1, 17, 3))
    keypoints[0, K["left_shoulder"]] = (150, 50, 2)
    keypoints[0, K["left_elbow"]] = (150, 150, 2)
    keypoints[0, K["right_shoulder"]] = (60, 70, 2)
    keypoints[0, K["right_elbow"]] = (60, 170, 2)
    keypoints[0, K["right_wrist"]] = (20, 20, 0)  # unlabelled: not drawn
    arrays = {"boxes_xyxy": np.array([[10.0, 10.0, 100.0, 60.0]]), "keypoints": keypoints}
    drawn = draw_annotations(image, arrays)
    assert (drawn[100, 150] != 255).any()  # the upper-arm limb's midpoint
    assert (drawn[10, 50] != 255).any() and (drawn[35, 50] == 255).all()  # box edge drawn, inside left alone
    red, green, blue = drawn[100, 150].astype(int)
    assert blue > red + 100 and blue > green + 50  # the figure's left limbs are blue
    red, green, blue = drawn[120, 60].astype(int)
    assert red > blue + 100 and red > green + 100  # its right limbs red
    assert (drawn[20, 20] == 255).all()
    bare = draw_annotations(image, arrays, show_box=False, show_skeleton=False)
    np.testing.assert_array_equal(bare, image)


def test_make_gallery_grid_size():
    tiles = [np.full((30 + 10 * i, 50, 3), 40 * i, np.uint8) for i in range(5)]
    gallery = make_gallery(tiles, [f"tile {i}" for i in range(5)], columns=2, tile_size=64, gap_px=6)
    assert gallery.dtype == np.uint8 and gallery.ndim == 3
    assert gallery.shape[1] == 2 * 64 + 3 * 6
    rows = 3
    cell_height = (gallery.shape[0] - (rows + 1) * 6) / rows
    assert cell_height == int(cell_height) and cell_height > 64
    # Column count never exceeds the tile count.
    assert make_gallery(tiles[:1], ["one"], columns=4, tile_size=64, gap_px=6).shape[1] == 64 + 2 * 6
    with pytest.raises(ValueError):
        make_gallery(tiles, ["too few captions"], columns=2, tile_size=64)


def test_image_caption_lists_attributes():
    caption = image_caption(7, 2, {"schema": "tadpole", "style": "stick", "paper": "lined",
                                   "failure_modes": {"open_outline": True, "detached_limb": False}})
    assert caption.splitlines() == ["id 7  (2 figures)", "tadpole/stick", "lined", "! open_outline"]
    assert image_caption(3, 1, {}) == "id 3  (1 figure)"


def test_render_dataset_gallery_writes_png(tmp_path):
    path, images_dir = _write_dataset(tmp_path, count=5)
    dataset = load_coco(path)
    out = render_dataset_gallery(dataset, images_dir, tmp_path / "out" / "gallery.png", num=3, columns=2, tile_size=128)
    assert out == tmp_path / "out" / "gallery.png"
    gallery = load_image(out)
    assert gallery.shape[1] == 2 * 128 + 3 * 6
    assert not list(out.parent.glob(".*tmp*"))  # written atomically, no temporary left
    everything = load_image(render_dataset_gallery(dataset, images_dir, tmp_path / "all.png", num=16, columns=5,
                                                   tile_size=128))
    assert everything.shape[1] == 5 * 128 + 6 * 6


def test_render_dataset_gallery_missing_image_names_file_and_id(tmp_path):
    path, images_dir = _write_dataset(tmp_path, count=2, attributes=False)
    (images_dir / "2.png").unlink()
    with pytest.raises(ImageLoadError, match=r"image id 2.*2\.png"):
        render_dataset_gallery(load_coco(path), images_dir, tmp_path / "g.png")
    assert not (tmp_path / "g.png").exists()


def test_save_png_round_trip(tmp_path):
    image = np.zeros((4, 5, 3), np.uint8)
    image[0, 0] = (255, 0, 0)
    np.testing.assert_array_equal(load_image(save_png(tmp_path / "x.png", image)), image)
