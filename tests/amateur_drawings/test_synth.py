"""The synthetic generator: exact, deterministic ground truth in a COCO file pycocotools reads."""

from __future__ import annotations

import json
import os

import cv2
import numpy as np
import pydantic
import pytest
from pycocotools.coco import COCO

from amateur_drawings.coco.schema import NUM_KEYPOINTS
from amateur_drawings.errors import ConfigError
from amateur_drawings.synth import SynthConfig, apply_label_noise, generate_sample, write_dataset
from amateur_drawings.synth.generate import NOISY_ANNOTATIONS_FILE, PART_DIR
from amateur_drawings.coco.masks import mask_to_polygon, polygon_iou
from amateur_drawings.synth.masks import fill_holes, solidify

SIZE = 256
SMALL = SynthConfig(photo={"image_long_side_px": SIZE})
#: Every failure mode and part option switched on, so the checks below see the hard cases too.
HARD = SynthConfig(
    photo={"image_long_side_px": SIZE},
    figure={"detached_limb_prob": 1.0, "open_outline_prob": 1.0, "limb_touching_body_prob": 1.0,
            "second_figure_prob": 0.5, "fingers_prob": 1.0, "tail_prob": 0.5, "animal_ears_prob": 0.5},
)


@pytest.fixture(scope="module")
def samples():
    return [generate_sample(i, 11, SMALL) for i in range(10)] + [generate_sample(i, 12, HARD) for i in range(8)]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth")
    path = write_dataset(out, 8, seed=5, workers=1, config=SMALL, noisy=True, progress=False)
    return out, path


def _near(mask: np.ndarray, x: float, y: float, tolerance_px: int) -> bool:
    ix, iy = int(round(x)), int(round(y))
    window = mask[max(0, iy - tolerance_px):iy + tolerance_px + 1, max(0, ix - tolerance_px):ix + tolerance_px + 1]
    return bool(window.any())


def test_same_seed_and_index_give_identical_samples():
    a, b = generate_sample(3, 7, SMALL), generate_sample(3, 7, SMALL)
    assert np.array_equal(a.image, b.image)
    assert a.attributes == b.attributes
    for fa, fb in zip(a.figures, b.figures):
        assert np.array_equal(fa.mask, fb.mask) and np.array_equal(fa.keypoints, fb.keypoints)
        assert np.array_equal(fa.polygon, fb.polygon)
    assert not np.array_equal(a.image, generate_sample(4, 7, SMALL).image)
    assert not np.array_equal(a.image, generate_sample(3, 8, SMALL).image)


def test_image_size_and_types(samples):
    for sample in samples:
        assert sample.image.dtype == np.uint8 and sample.image.ndim == 3 and sample.image.shape[2] == 3
        assert max(sample.image.shape[:2]) == SIZE
        for figure in sample.figures:
            assert figure.mask.dtype == bool and figure.mask.shape == sample.image.shape[:2]
            assert figure.keypoints.shape == (NUM_KEYPOINTS, 3)
            assert (figure.keypoints[:, 2] == 2).all()


def test_every_keypoint_lies_on_its_mask(samples):
    for sample in samples:
        for figure in sample.figures:
            for x, y, _ in figure.keypoints:
                assert figure.mask[int(round(y)), int(round(x))], (sample.index, x, y)


def test_figures_face_the_viewer_so_their_left_is_image_right(samples):
    upright = [s for s in samples if abs(s.attributes["rotation_deg"]) < 45]
    assert upright
    for sample in upright:
        for figure in sample.figures:
            left_eye, right_eye = figure.keypoints[1], figure.keypoints[2]
            assert left_eye[0] > right_eye[0], sample.index


def test_mask_is_one_solid_region_and_box_is_tight(samples):
    for sample in samples:
        for figure in sample.figures:
            mask = figure.mask.astype(np.uint8)
            assert cv2.connectedComponents(mask, connectivity=8)[0] == 2, sample.index  # background + one region
            assert np.array_equal(fill_holes(mask), mask), sample.index
            ys, xs = np.nonzero(mask)
            x, y, w, h = figure.bbox_xywh
            assert abs(x - xs.min()) <= 1 and abs(y - ys.min()) <= 1
            assert abs(x + w - (xs.max() + 1)) <= 1 and abs(y + h - (ys.max() + 1)) <= 1
            assert figure.area == int(mask.sum())


def test_polygon_rasterises_back_to_the_mask(samples):
    for sample in samples:
        for figure in sample.figures:
            assert figure.polygon.ndim == 1 and len(figure.polygon) >= 6 and len(figure.polygon) % 2 == 0
            assert polygon_iou(figure.polygon, figure.mask) > 0.95, sample.index


def test_mask_to_polygon_keeps_thin_strokes():
    # A contour through pixel centres loses half a pixel all round: a 1-px line would keep IoU ~0.5.
    mask = np.zeros((60, 80), np.uint8)
    cv2.line(mask, (5, 5), (70, 50), 1, 1)
    cv2.line(mask, (5, 50), (70, 5), 1, 2)
    solid, _ = solidify(mask, 2, 1)
    assert polygon_iou(mask_to_polygon(solid), solid) > 0.95


def test_detached_limbs_are_bridged_into_one_polygon():
    for index in range(4):
        sample = generate_sample(index, 21, HARD)
        assert sample.attributes["failure_modes"]["detached_limb"]
        assert sample.attributes["failure_modes"]["limb_touching_body"]
        for figure in sample.figures:
            assert figure.attributes["mask_bridges"] >= 1
            assert cv2.connectedComponents(figure.mask.astype(np.uint8))[0] == 2


def test_attributes_allow_slicing(samples):
    for sample in samples:
        attributes = sample.attributes
        assert attributes["schema"] in ("tadpole", "transitional", "conventional")
        assert attributes["style"] in ("stick", "hollow", "solid")
        assert attributes["medium"] in ("crayon", "marker", "pencil", "pen")
        assert attributes["paper"] in ("plain", "lined", "graph", "colored")
        assert attributes["num_figures"] == len(sample.figures)
        assert attributes["index"] == sample.index and attributes["seed"] == sample.seed
        for name in ("perspective", "rotation", "shadow", "blur", "noise", "jpeg", "uneven_lighting", "table"):
            assert isinstance(attributes["nuisances"][name], bool)
        assert set(attributes["failure_modes"]) == {"open_outline", "limb_touching_body", "detached_limb"}


def test_the_toolkits_strict_reader_accepts_both_files(dataset):
    from amateur_drawings.coco import load_coco

    out, path = dataset
    exact, noisy = load_coco(path), load_coco(out / NOISY_ANNOTATIONS_FILE)
    assert exact.num_annotations == noisy.num_annotations >= 8


def test_pycocotools_loads_the_dataset(dataset):
    out, path = dataset
    assert path == out / "annotations.json"
    coco = COCO(str(path))
    assert len(coco.getImgIds()) == 8
    for image in coco.loadImgs(coco.getImgIds()):
        assert (out / "images" / image["file_name"]).is_file()
        assert "attributes" in image and image["attributes"]["index"] == image["id"] - 1
        pixels = cv2.imread(str(out / "images" / image["file_name"]))
        assert pixels.shape[:2] == (image["height"], image["width"])
        for annotation in coco.loadAnns(coco.getAnnIds(imgIds=image["id"])):
            assert annotation["iscrowd"] == 0 and annotation["num_keypoints"] == NUM_KEYPOINTS
            assert len(annotation["segmentation"]) == 1
            mask = coco.annToMask(annotation).astype(bool)
            ys, xs = np.nonzero(mask)
            x, y, w, h = annotation["bbox"]
            assert abs(x - xs.min()) <= 1 and abs(y - ys.min()) <= 1
            assert abs(x + w - (xs.max() + 1)) <= 1 and abs(y + h - (ys.max() + 1)) <= 1
            assert abs(annotation["area"] - mask.sum()) <= 0.05 * annotation["area"]
            keypoints = np.array(annotation["keypoints"]).reshape(-1, 3)
            assert all(_near(mask, kx, ky, 2) for kx, ky, _ in keypoints)
    noisy = COCO(str(out / NOISY_ANNOTATIONS_FILE))
    assert sorted(noisy.getAnnIds()) == sorted(coco.getAnnIds())
    for annotation in noisy.loadAnns(noisy.getAnnIds()):
        assert set(annotation["noise"]) == {"bbox", "mask", "keypoints"}


def test_file_matches_generate_sample(dataset):
    out, path = dataset
    coco = json.loads(path.read_text())
    sample = generate_sample(2, 5, SMALL)
    records = [a for a in coco["annotations"] if a["image_id"] == 3]
    assert len(records) == len(sample.figures)
    np.testing.assert_allclose(np.array(records[0]["keypoints"]).reshape(-1, 3), sample.figures[0].keypoints, atol=0.01)
    # The file is the sample encoded at the quality its attributes name.
    quality = sample.attributes["jpeg_quality"]
    encoded = cv2.imencode(".jpg", np.ascontiguousarray(sample.image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])[1]
    assert (out / "images" / "000002.jpg").read_bytes() == encoded.tobytes()


def test_workers_do_not_change_the_output(tmp_path):
    one = write_dataset(tmp_path / "one", 6, seed=9, workers=1, config=SMALL, progress=False)
    two = write_dataset(tmp_path / "two", 6, seed=9, workers=2, config=SMALL, progress=False)
    assert one.read_bytes() == two.read_bytes()
    assert (one.parent / NOISY_ANNOTATIONS_FILE).read_bytes() == (two.parent / NOISY_ANNOTATIONS_FILE).read_bytes()
    for index in range(6):
        name = f"images/{index:06d}.jpg"
        assert (one.parent / name).read_bytes() == (two.parent / name).read_bytes()


def test_resume_skips_complete_images_and_remakes_incomplete_ones(tmp_path):
    out = tmp_path / "resume"
    first = write_dataset(out, 5, seed=4, config=SMALL, progress=False).read_bytes()
    stamps = {i: os.stat(out / "images" / f"{i:06d}.jpg").st_mtime_ns for i in range(5)}
    # A killed run: image 1 written but not its sidecar; image 3 lost entirely; annotations never written.
    (out / PART_DIR / "000001.json").unlink()
    (out / "images" / "000003.jpg").unlink()
    (out / "annotations.json").unlink()
    again = write_dataset(out, 5, seed=4, config=SMALL, progress=False).read_bytes()
    assert again == first
    for index in (0, 2, 4):
        assert os.stat(out / "images" / f"{index:06d}.jpg").st_mtime_ns == stamps[index]
    assert (out / "images" / "000003.jpg").is_file()
    # Growing the dataset keeps what is there.
    grown = json.loads(write_dataset(out, 7, seed=4, config=SMALL, progress=False).read_text())
    assert len(grown["images"]) == 7
    assert os.stat(out / "images" / "000000.jpg").st_mtime_ns == stamps[0]


def test_other_seed_or_config_in_same_folder_is_refused(tmp_path):
    write_dataset(tmp_path, 1, seed=1, config=SMALL, progress=False)
    with pytest.raises(ConfigError):
        write_dataset(tmp_path, 1, seed=2, config=SMALL, progress=False)
    with pytest.raises(ConfigError):
        write_dataset(tmp_path, 1, seed=1, config=SynthConfig(photo={"image_long_side_px": 128}), progress=False)


def test_config_rejects_unknown_keys_and_bad_values():
    with pytest.raises(pydantic.ValidationError):
        SynthConfig(figure={"tadpol_prob": 0.2})
    with pytest.raises(pydantic.ValidationError):
        SynthConfig(figure={"schema_weights": {"tadpole": -1.0, "transitional": 0.0, "conventional": 0.0}})
    with pytest.raises(pydantic.ValidationError):
        SynthConfig(label_noise={"bbox_rate": 1.5})
    assert SynthConfig().config_hash() == SynthConfig().config_hash() != SMALL.config_hash()


@pytest.fixture(scope="module")
def one_figure():
    hollow = SynthConfig(photo={"image_long_side_px": SIZE}, figure={"style_weights": {"stick": 0, "hollow": 1, "solid": 0}})
    return generate_sample(0, 11, hollow).figures[0]


def test_label_noise_follows_the_papers_rates(one_figure):
    rng = np.random.default_rng(0)
    counts = {"bbox": 0, "mask": 0, "keypoints": 0}
    trials = 400
    for _ in range(trials):
        label = apply_label_noise(one_figure.mask, one_figure.keypoints, one_figure.bbox_xywh, rng)
        for name in counts:
            counts[name] += bool(label.edits[name])
        # What is recorded is what happened.
        assert label.edits["bbox"] == (not np.array_equal(label.bbox_xywh, one_figure.bbox_xywh))
        assert bool(label.edits["mask"]) == (not np.array_equal(label.mask, one_figure.mask))
        assert bool(label.edits["keypoints"]) == (not np.array_equal(label.keypoints, one_figure.keypoints))
    # Paper: 35% of boxes, 20% of masks, 29% of skeletons modified; 400 draws give a standard error near 2.4%.
    assert abs(counts["bbox"] / trials - 0.35) < 0.08
    assert abs(counts["mask"] / trials - 0.20) < 0.07
    assert abs(counts["keypoints"] / trials - 0.29) < 0.08


def test_label_noise_edit_kinds(one_figure):
    config = SynthConfig(label_noise={"bbox_rate": 1.0, "mask_rate": 1.0, "keypoints_rate": 1.0}).label_noise
    rng = np.random.default_rng(1)
    seen_masks, seen_points = set(), set()
    for _ in range(60):
        label = apply_label_noise(one_figure.mask, one_figure.keypoints, one_figure.bbox_xywh, rng, config)
        assert all(label.edits.values())
        seen_masks.add(label.edits["mask"])
        seen_points.add(label.edits["keypoints"])
        # The demo's UI keeps one solid region after every mask edit.
        assert cv2.connectedComponents(label.mask.astype(np.uint8))[0] == 2
        if label.edits["keypoints"] == "swap":
            assert not np.array_equal(label.keypoints, one_figure.keypoints)
    assert seen_masks == {"dilate", "erode", "blob", "limb_cut"}
    assert seen_points == {"jitter", "swap", "displaced"}
    none = SynthConfig(label_noise={"bbox_rate": 0.0, "mask_rate": 0.0, "keypoints_rate": 0.0}).label_noise
    label = apply_label_noise(one_figure.mask, one_figure.keypoints, one_figure.bbox_xywh, rng, none)
    assert label.edits == {"bbox": False, "mask": False, "keypoints": False}
