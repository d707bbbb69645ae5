"""Shared fixtures: small, valid COCO dicts built here (the synthetic generator makes images, not COCO files),
a writer for them, the reader's block size, and a column-by-column comparison of two datasets."""

from __future__ import annotations

import copy
import dataclasses
import json
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from pycocotools import mask as coco_mask

from amateur_drawings.coco import CocoDataset
from amateur_drawings.coco import io as coco_io
from amateur_drawings.coco.schema import NUM_KEYPOINTS, category_dict
from amateur_drawings.sample_data import SAMPLE_DATA_DIR


def rectangle_mask(height: int, width: int, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
    """A bool ``(height, width)`` mask that is True on columns ``x0:x1`` and rows ``y0:y1``."""
    mask = np.zeros((height, width), dtype=bool)
    mask[y0:y1, x0:x1] = True
    return mask


def uncompressed_counts(mask: np.ndarray) -> list[int]:
    """COCO's uncompressed RLE counts: run lengths over the column-major pixels, starting with a run of zeros."""
    flat = mask.ravel(order="F").astype(np.int8)
    change = np.flatnonzero(np.diff(flat)) + 1
    bounds = np.concatenate([[0], change, [flat.size]])
    counts = np.diff(bounds).tolist()
    return counts if flat[0] == 0 else [0] + counts


def keypoints_in_box(x0: float, y0: float, x1: float, y1: float, visibility: list[int]) -> list:
    """17 keypoints spread inside a box (ints when the box is integral); unlabelled ones are 0, 0, 0."""
    values: list = []
    for k, v in enumerate(visibility):
        if v == 0:
            values += [0, 0, 0]
            continue
        fx, fy = ((k * 7) % 17 + 0.5) / 17, (k + 0.5) / 17
        x, y = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
        if float(x0).is_integer() and float(x1).is_integer():
            x, y = int(x), int(y)
        values += [x, y, v]
    return values


def make_tiny_coco() -> dict:
    """A valid 3-image Amateur Drawings COCO dict.

    Image 1: one annotation with an integer polygon and 17 integer keypoints on it. Image 2 (unicode name): two
    float polygons, float keypoints with visibilities 0/1/2 and extra annotation keys. Image 3 (CJK + emoji name):
    one annotation with a compressed-string RLE and keypoints on its mask, one crowd annotation with an
    uncompressed-list RLE and no keypoints. Integral numbers are Python ints and every float is non-integral, so
    a faithful writer reproduces the dict exactly.
    """
    mask_30 = rectangle_mask(80, 100, 20, 10, 50, 40)
    mask_31 = rectangle_mask(80, 100, 60, 45, 90, 70)
    rle_30 = coco_mask.encode(np.asfortranarray(mask_30.astype(np.uint8)))
    visibility_20 = [2, 2, 2, 1, 0, 2, 2, 1, 1, 2, 2, 2, 2, 0, 0, 2, 1]
    visibility_30 = [2] * 5 + [0] * 4 + [2] * 8
    return {
        "info": {"description": "tiny amateur drawings", "version": "1.0", "year": 2024, "contributor": "tests"},
        "licenses": [{"id": 1, "name": "CC BY 4.0", "url": "https://creativecommons.org/licenses/by/4.0/"}],
        "images": [
            {"id": 1, "file_name": "drawing_001.png", "width": 200, "height": 240, "license": 1,
             "attributes": {"medium": "crayon", "paper": "plain", "strokes": [{"width_px": 3}, {"width_px": 5}]}},
            {"id": 2, "file_name": "dessin_é_02.png", "width": 160, "height": 120, "attributes": {"medium": "marker"}},
            {"id": 3, "file_name": "绘画_🎨_03.png", "width": 100, "height": 80},
        ],
        "annotations": [
            {"id": 10, "image_id": 1, "category_id": 1, "bbox": [60, 40, 80, 160], "area": 12800, "iscrowd": 0,
             "segmentation": [[60, 40, 140, 40, 140, 120, 140, 200, 60, 200, 60, 120]],
             "keypoints": keypoints_in_box(60, 40, 140, 200, [2] * NUM_KEYPOINTS), "num_keypoints": NUM_KEYPOINTS},
            {"id": 20, "image_id": 2, "category_id": 1, "bbox": [20.5, 10.25, 109.8, 90.65], "area": 5890.123456789012,
             "iscrowd": 0,
             "segmentation": [[20.5, 10.25, 70.125, 10.25, 70.125, 90.75, 20.5, 90.75],
                              [90.1, 30.2, 130.3, 30.2, 110.7, 100.9]],
             "keypoints": keypoints_in_box(20.5, 10.25, 70.125, 90.75, visibility_20),
             "num_keypoints": sum(v > 0 for v in visibility_20),
             "score": 0.875, "annotator": "rater_7"},
            {"id": 30, "image_id": 3, "category_id": 1, "bbox": [20, 10, 30, 30], "area": int(mask_30.sum()),
             "iscrowd": 0, "segmentation": {"size": [80, 100], "counts": rle_30["counts"].decode("ascii")},
             "keypoints": keypoints_in_box(20, 10, 50, 40, visibility_30), "num_keypoints": sum(visibility_30) // 2},
            {"id": 31, "image_id": 3, "category_id": 1, "bbox": [60, 45, 30, 25], "area": int(mask_31.sum()),
             "iscrowd": 1, "segmentation": {"size": [80, 100], "counts": uncompressed_counts(mask_31)}},
        ],
        "categories": [category_dict()],
    }


def make_many_coco(num_images: int = 40, seed: int = 0) -> dict:
    """A larger valid dict (0-3 annotations per image) full of what trips a hand-written reader: strings holding
    ``},{`` and ``}]``, records with nested lists of dicts, unicode, RLE and polygon masks, extra keys."""
    rng = np.random.default_rng(seed)
    coco = make_tiny_coco()
    coco["images"], coco["annotations"] = [], []
    names = ["plain", "é", "绘画", "🎨", 'quote"},{"x":1}', "brace},{", "end}]", "back\\slash"]
    next_annotation_id = 1
    for image_id in range(1, num_images + 1):
        width, height = int(rng.integers(60, 200)), int(rng.integers(60, 200))
        image = {"id": image_id, "file_name": f"{image_id:04d}_{names[image_id % len(names)]}.png",
                 "width": width, "height": height}
        if image_id % 3 == 0:
            image["attributes"] = {"layers": [{"name": f"layer{k}", "points": [{"x": k}]} for k in range(6)]}
        coco["images"].append(image)
        for _ in range(int(rng.integers(0, 4))):
            x0, y0 = int(rng.integers(0, width // 2)), int(rng.integers(0, height // 2))
            x1, y1 = int(rng.integers(x0 + 5, width)), int(rng.integers(y0 + 5, height))
            record: dict = {"id": next_annotation_id, "image_id": image_id, "category_id": 1,
                            "bbox": [x0, y0, x1 - x0, y1 - y0], "area": float((x1 - x0) * (y1 - y0)) + 0.5,
                            "iscrowd": 0}
            kind = next_annotation_id % 4
            if kind == 3:
                mask = rectangle_mask(height, width, x0, y0, x1, y1)
                rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
                record["segmentation"] = {"size": [height, width], "counts": rle["counts"].decode("ascii")}
            else:
                polygon = np.array([x0, y0, x1, y0, x1, y1, x0, y1], dtype=np.float64) + rng.uniform(0, 0.5, 8)
                record["segmentation"] = [polygon.round(3).tolist()]
            if kind != 1:
                visibility = rng.integers(0, 3, NUM_KEYPOINTS).tolist()
                record["keypoints"] = keypoints_in_box(x0 + 0.25, y0 + 0.25, x1 - 0.25, y1 - 0.25, visibility)
                record["num_keypoints"] = int(sum(v > 0 for v in visibility))
            if kind == 2:
                record["notes"] = [{"text": "arm},{leg}]"}, {"text": "x"}, {"t": 1}, {"t": 2}, {"t": 3}, {"t": 4}]
            coco["annotations"].append(record)
            next_annotation_id += 1
    return coco


@pytest.fixture
def tiny_coco_dict() -> Callable[[], dict]:
    """Factory: each call returns a fresh copy of :func:`make_tiny_coco`'s dict, free to mutate."""
    template = make_tiny_coco()
    return lambda: copy.deepcopy(template)


@pytest.fixture
def many_coco_dict() -> Callable[..., dict]:
    """Factory for :func:`make_many_coco` dicts."""
    return make_many_coco


@pytest.fixture
def write_coco(tmp_path: Path) -> Callable[..., Path]:
    """Write a COCO dict (``json.dumps`` with ``dumps_options``), a str or bytes to ``tmp_path / name``."""

    def write(content: dict | str | bytes, name: str = "annotations.json", **dumps_options) -> Path:
        path = tmp_path / name
        if isinstance(content, dict):
            content = json.dumps(content, **dumps_options)
        if isinstance(content, str):
            content = content.encode("utf-8")
        path.write_bytes(content)
        return path

    return write


@pytest.fixture
def set_block_chars(monkeypatch: pytest.MonkeyPatch) -> Callable[[int], None]:
    """Set the streaming reader's block size (characters per read) for the rest of the test."""

    def set_block(block_chars: int) -> None:
        monkeypatch.setattr(coco_io, "BLOCK_CHARS", block_chars)

    return set_block


def assert_datasets_equal(first: CocoDataset, second: CocoDataset, source_index: bool = True) -> None:
    """Every column of both tables equal (NaN equal to NaN), plus categories, info and licenses."""
    for name, a_table, b_table in (("images", first.images, second.images),
                                   ("annotations", first.annotations, second.annotations)):
        for column in dataclasses.fields(a_table):
            if column.name == "source_index" and not source_index:
                continue
            a, b = getattr(a_table, column.name), getattr(b_table, column.name)
            where = f"{name}.{column.name}"
            if isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"
                np.testing.assert_array_equal(a, b, err_msg=where)
            else:
                assert a == b, where
    assert first.categories == second.categories
    assert first.info == second.info
    assert first.licenses == second.licenses


@pytest.fixture
def assert_same_dataset() -> Callable[..., None]:
    return assert_datasets_equal


@pytest.fixture(scope="session")
def sample_data_dir() -> Path:
    """The real drawings (``characters/char1..3``) and motion clips (``motions/``) shipped with the package."""
    return SAMPLE_DATA_DIR


CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture
def browser_page():
    """A Playwright page in Debian's headless Chromium, with page errors collected in ``page.errors``.

    Review pages are for people: they are tested in a real browser, never skipped (`.ci/run` installs both)."""
    import shutil
    try:
        import playwright.sync_api as playwright_api
    except ImportError:
        pytest.fail("playwright is missing: pip install -e '.[test]'")
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.fail("no chromium on this machine: apt-get install -y chromium (Debian's package)")
    with playwright_api.sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=chromium, args=CHROMIUM_ARGS)
        context = browser.new_context(accept_downloads=True)
        page = context.new_page()
        page.errors = []
        page.on("pageerror", lambda error: page.errors.append(str(error)))
        yield page
        browser.close()


def _download_export(page, keys, target: Path) -> Path:
    for key in keys:
        page.keyboard.press(key)
    with page.expect_download() as info:
        page.keyboard.press("e")
    info.value.save_as(target)
    return target


@pytest.fixture
def download_export():
    """``download_export(page, keys, target)``: press ``keys`` on a review page, then ``e``, and save the
    downloaded export at ``target``."""
    return _download_export


@pytest.fixture(scope="session")
def synthetic_split_data(tmp_path_factory) -> Callable[..., dict[str, Path]]:
    """``synthetic_split_data(num_images, val_size, pool_size, train_sizes)``: that many synthetic 128-px photos
    (seed 0) with COCO labels, clean and noisy, and their nested splits, in a fresh folder. Returns the paths:
    ``annotations``, ``noisy_annotations``, ``images_dir``, ``splits_dir`` and ``root``."""

    def make(num_images: int, val_size: int, pool_size: int, train_sizes: tuple[int, ...]) -> dict[str, Path]:
        from amateur_drawings.coco import load_coco
        from amateur_drawings.dataset_tools.splits import SplitConfig, make_splits, write_splits
        from amateur_drawings.synth import SynthConfig, write_dataset

        root = tmp_path_factory.mktemp("synthetic")
        config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
        annotations = write_dataset(root / "data", num_images, seed=0, config=config, progress=False)
        split_config = SplitConfig(val_size=val_size, pool_size=pool_size, train_sizes=train_sizes)
        write_splits(make_splits(load_coco(annotations).image_ids, split_config), root / "splits")
        return {"annotations": annotations, "noisy_annotations": root / "data" / "annotations_noisy.json",
                "images_dir": root / "data" / "images", "splits_dir": root / "splits", "root": root}

    return make
