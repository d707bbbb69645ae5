"""eval real: the sim-to-real benchmark on the shipped real characters (AnimatedDrawings folders)."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest
import torch
import yaml
from PIL import Image

from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.rig import keypoints_from_skeleton
from amateur_drawings.cli.main import main
from amateur_drawings.inference import Detections
from amateur_drawings.coco.evaluation import EvaluationError
from character_photos import add_photo
from eval.real import (DRAWING, PHOTO, SYNTHETIC_PHOTO, character_views, evaluate_real, keypoint_scores, score_view,
                       summary_markdown)


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory, sample_data_dir):
    """Untrained narrow detector and pose model, exported as the toolkit exports them (parity checked)."""
    from training.export import export_detector, export_pose, synthetic_detector_images, synthetic_pose_crops
    from training.models.detector import DetectorConfig, build_detector
    from training.models.pose import PoseConfig, build_pose_model

    torch.set_num_threads(1)
    torch.manual_seed(0)
    out = tmp_path_factory.mktemp("models")
    detector = build_detector(DetectorConfig(backbone="resnet18", trunk_width=8, freeze_trunk=False, min_size=64,
                                             max_size=96, fpn_channels=16, box_head_dim=32, mask_head_channels=8,
                                             mask_head_layers=1, box_score_threshold=0.0, box_detections_per_img=5))
    export_detector(detector, out / "detector.onnx", synthetic_detector_images(1, long_side_px=96), "test")
    pose = build_pose_model(PoseConfig(backbone="resnet18", trunk_width=8, input_size_wh=(64, 96), deconv_channels=16))
    export_pose(pose, out / "pose.onnx", synthetic_pose_crops(1, (64, 96)), "test")
    return out / "detector.onnx", out / "pose.onnx"


def test_the_joints_both_skeletons_name_are_the_thirteen_mapped_keypoints(sample_data_dir):
    character = load_character(sample_data_dir / "characters" / "char1")
    keypoints = keypoints_from_skeleton(character.skeleton)
    assert int((keypoints[:, 2] > 0).sum()) == 13
    np.testing.assert_allclose(keypoints[0, :2], character.skeleton.position("neck"))  # nose = the reference's neck
    np.testing.assert_allclose(keypoints[9, :2], character.skeleton.position("left_hand"))  # left wrist
    assert not keypoints[1:5].any()  # eyes and ears: no rig joint


def test_keypoint_scores_use_the_box_size_and_only_labelled_joints():
    truth = np.zeros((17, 3))
    truth[:4] = [[0, 0, 2], [10, 0, 2], [20, 0, 2], [30, 0, 2]]
    predicted = truth[:, :2] + np.array([[3, 0], [7, 0], [30, 0], [0, 0]] + [[999, 999]] * 13)
    scores = keypoint_scores(predicted, truth, np.array([0, 0, 100, 50]))  # size = max(w, h) = 100
    assert scores["pck_0.05"] == 0.5 and scores["pck_0.1"] == 0.75  # 3 and 0 within 5 px; 7 within 10; 30 not
    assert scores["joint_error_px"] == pytest.approx(10.0) and scores["joints"] == 4


def test_the_synthetic_photo_carries_the_real_ground_truth(sample_data_dir):
    folder = sample_data_dir / "characters" / "char2"
    drawing, photo = character_views(folder, [DRAWING, SYNTHETIC_PHOTO])
    assert photo.image.shape[:2] != drawing.image.shape[:2] and photo.image.dtype == np.uint8
    # The sheet is larger than the figure, so a box around the whole image is measurably wrong.
    x0, y0, x1, y1 = photo.box_xyxy
    assert (x1 - x0) * (y1 - y0) < 0.6 * photo.image.shape[0] * photo.image.shape[1]
    # The mask keeps its area up to the camera's zoom, the joints keep their places on the figure: joints inside
    # the drawing's mask stay inside the photo's.
    inside = [drawing.mask[int(y), int(x)] for x, y, v in drawing.keypoints if v > 0]
    moved = [photo.mask[int(round(y)), int(round(x))] for x, y, v in photo.keypoints if v > 0]
    assert sum(moved) >= sum(inside) - 1 and sum(inside) >= 10
    # The figure holds the ink: darker than the paper in a ring just around it (the drawing went through the camera).
    ring = cv2.dilate(photo.mask.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool) & ~photo.mask
    assert photo.image[photo.mask].mean() < photo.image[ring].mean() - 10
    again = character_views(folder, [SYNTHETIC_PHOTO])[0]
    np.testing.assert_array_equal(again.image, photo.image)  # seeded per character
    other = character_views(folder, [SYNTHETIC_PHOTO], seed=1)[0]
    assert other.image.shape != photo.image.shape or not np.array_equal(other.image, photo.image)


class _Truth:
    """Stand-in predictors with the inference layer's call signatures that return a view's ground truth."""

    def __init__(self, view):
        self.view = view

    def detector(self, image):
        x0, y0, x1, y1 = self.view.box_xyxy
        return Detections(boxes_xyxy=np.array([[x0, y0, x1, y1]]), scores=np.ones(1),
                          mask_probabilities=self.view.mask[None].astype(np.float32), mask_threshold=0.5,
                          photo_hw=self.view.mask.shape)

    def pose(self, image, box_xywh):
        keypoints = self.view.keypoints.copy()
        keypoints[:, 2] = 1.0
        return keypoints


@pytest.mark.parametrize("view_name", [DRAWING, SYNTHETIC_PHOTO])
def test_perfect_predictions_score_perfectly_through_the_animation_path(sample_data_dir, view_name):
    view = character_views(sample_data_dir / "characters" / "char3", [view_name])[0]
    truth = _Truth(view)
    score = score_view(view, (truth.detector, truth.pose), segmentation="maskrcnn")
    metrics = score.metrics
    assert metrics["box_iou"] == pytest.approx(1.0)
    assert metrics["mask_iou"] > 0.99  # the rig keeps the largest region with its holes filled
    assert metrics["pck_0.05"] == 1.0 and metrics["pck_0.1"] == 1.0 and metrics["joint_error_px"] < 1e-6
    # A prediction shifted by 8% of the figure size drops PCK@0.05 to 0 but keeps PCK@0.1.
    size = max(view.box_xyxy[2:] - view.box_xyxy[:2])
    shifted = lambda image, box: truth.pose(image, box) + [0.08 * size, 0, 0]  # noqa: E731
    metrics = score_view(view, (truth.detector, shifted), segmentation="maskrcnn").metrics
    assert metrics["pck_0.05"] == 0.0 and metrics["pck_0.1"] == 1.0
    assert metrics["joint_error_fraction"] == pytest.approx(0.08)


def test_a_photo_with_its_bounding_box_is_a_third_view(sample_data_dir, tmp_path):
    folder = tmp_path / "char1"
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    width, height = add_photo(folder, left=70, top=100)
    views = {view.name: view for view in character_views(folder)}
    assert set(views) == {DRAWING, SYNTHETIC_PHOTO, PHOTO}
    np.testing.assert_allclose(views[PHOTO].box_xyxy, views[DRAWING].box_xyxy + [70, 100, 70, 100])
    labelled = views[DRAWING].keypoints[:, 2] > 0
    np.testing.assert_allclose(views[PHOTO].keypoints[labelled, :2], views[DRAWING].keypoints[labelled, :2] + [70, 100])
    (folder / "bounding_box.yaml").write_text(yaml.safe_dump({"left": 70, "top": 100, "right": 70 + width}))
    with pytest.raises(EvaluationError, match="bounding_box.yaml: needs integer left, top, right, bottom"):
        character_views(folder)
    # A box that holds no texture in any frame: the texture is searched for, and found where it is.
    (folder / "bounding_box.yaml").write_text(yaml.safe_dump({"left": 70, "top": 100, "right": 71, "bottom": 101}))
    view = character_views(folder, [PHOTO])[0]
    assert "template search" in view.source
    np.testing.assert_allclose(view.box_xyxy, views[PHOTO].box_xyxy, atol=2)


def _reference_folder(sample_data_dir, tmp_path, name: str, photo_wh: tuple[int, int], box_ltrb, place_xy, scale):
    """A reference-style folder: char1 whose image.png is ``photo_wh`` with the texture at ``place_xy`` scaled by
    ``scale``, and ``bounding_box.yaml`` as given (None: no file)."""
    folder = tmp_path / name
    shutil.copytree(sample_data_dir / "characters" / "char1", folder)
    texture = load_character(folder).texture[..., :3]
    photo = np.full((photo_wh[1], photo_wh[0], 3), 244, np.uint8)
    size = (round(texture.shape[1] * scale), round(texture.shape[0] * scale))
    x, y = place_xy
    photo[y:y + size[1], x:x + size[0]] = cv2.resize(texture, size, interpolation=cv2.INTER_AREA)
    Image.fromarray(photo).save(folder / "image.png")
    if box_ltrb is not None:
        (folder / "bounding_box.yaml").write_text(yaml.safe_dump(dict(zip(("left", "top", "right", "bottom"),
                                                                          box_ltrb))))
    return folder, texture.shape[1], texture.shape[0]


@pytest.mark.parametrize("photo_wh, factor", [((2000, 1500), 2.0), ((600, 450), 0.6)])
def test_a_box_in_the_reference_s_1000_px_frame_is_read_in_the_frame_it_was_written_in(
        sample_data_dir, tmp_path, photo_wh, factor):
    # The reference writes bounding_box.yaml in the photo resized to a 1,000 px long side (1000 x 750 here),
    # with the texture at that frame's size, while image.png is kept at another size.
    width, height = load_character(sample_data_dir / "characters" / "char1").mask.shape[::-1]
    left, top = 150, 40
    folder, width, height = _reference_folder(sample_data_dir, tmp_path, "ref", photo_wh,
                                              (left, top, left + width, top + height),
                                              (round(left * factor), round(top * factor)), factor)
    views = {view.name: view for view in character_views(folder)}
    assert "1000 px frame" in views[PHOTO].source
    np.testing.assert_allclose(views[PHOTO].box_xyxy, views[DRAWING].box_xyxy * factor
                               + [left * factor, top * factor] * 2, atol=2)
    labelled = views[DRAWING].keypoints[:, 2] > 0
    np.testing.assert_allclose(views[PHOTO].keypoints[labelled, :2],
                               views[DRAWING].keypoints[labelled, :2] * factor + [left * factor, top * factor],
                               atol=1)


def test_a_photo_without_a_box_is_searched_and_one_without_the_texture_fails_alone(
        sample_data_dir, tmp_path, tiny_models):
    folder, width, height = _reference_folder(sample_data_dir, tmp_path, "nobox", (1600, 1200), None, (300, 200),
                                              1.5)
    view = character_views(folder, [PHOTO])[0]
    assert view.source == "image.png (template search)"
    drawing = character_views(folder, [DRAWING])[0]
    np.testing.assert_allclose(view.box_xyxy, drawing.box_xyxy * 1.5 + [300, 200, 300, 200], atol=3)
    # A photo of something else: that view fails with the file's name, the folder's other views still count.
    blank = tmp_path / "other"
    shutil.copytree(sample_data_dir / "characters" / "char2", blank)
    rng = np.random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (300, 400, 3), dtype=np.uint8)).save(blank / "image.png")
    with pytest.raises(EvaluationError, match=r"other/image.png: the \d+x\d+ texture is not in the 400x300 photo"):
        character_views(blank, [PHOTO])
    detector, pose = tiny_models
    summary = evaluate_real([blank], detector, pose, views=[DRAWING, PHOTO])
    assert [(r["view"], "error" in r) for r in summary["records"]] == [(DRAWING, False), (PHOTO, True)]
    assert summary["means"][PHOTO]["failed"] == 1


def test_eval_real_uses_the_built_default_models(sample_data_dir, tiny_models, tmp_path, monkeypatch, capsys):
    detector, pose = tiny_models
    models = tmp_path / "models"
    models.mkdir()
    monkeypatch.setenv("AMATEUR_DRAWINGS_MODELS", str(models))
    character = str(sample_data_dir / "characters" / "char1")
    assert main(["eval", "real", character, "--views", "drawing", "--out", str(tmp_path / "a")]) == 1
    assert "models build" in capsys.readouterr().err
    shutil.copy(detector, models / "detector.onnx")
    shutil.copy(pose, models / "pose.onnx")
    assert main(["eval", "real", character, "--views", "drawing", "--out", str(tmp_path / "b")]) == 0
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summary["detector"] == str(models / "detector.onnx") and summary["records"][0]["source"] == "texture.png"


def test_eval_real_on_the_shipped_characters_with_exported_models(sample_data_dir, tiny_models, tmp_path, capsys):
    detector, pose = tiny_models
    characters = [str(sample_data_dir / "characters" / name) for name in ("char1", "char2", "char3")]
    out = tmp_path / "real"
    assert main(["eval", "real", *characters, "--detector", str(detector), "--pose", str(pose),
                 "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [(r["character"], r["view"]) for r in summary["records"]] == \
        [(c, v) for c in ("char1", "char2", "char3") for v in (DRAWING, SYNTHETIC_PHOTO)]
    for record in summary["records"]:
        for name in ("box_iou", "mask_iou", "pck_0.05", "pck_0.1"):
            assert 0.0 <= record[name] <= 1.0
        assert record["pck_0.05"] <= record["pck_0.1"]
        if "error" not in record:  # the chosen detection's own score, one of the candidates'
            assert 0.0 < record["detector_score"] <= 1.0
    assert set(summary["means"]) == {DRAWING, SYNTHETIC_PHOTO}
    assert summary["means"][DRAWING]["characters"] == 3
    table = (out / "summary.md").read_text()
    # Two tables (the scores; the boxes before refinement): a header and a row per character and view each.
    assert table.count("\n| char") == 2 * (1 + 6) and "**mean** (3)" in table
    assert summary_markdown(summary) in table
    for name in ("char1", "char2", "char3"):
        image = np.asarray(Image.open(out / "overlays" / f"{name}.png"))
        assert image.ndim == 3 and image.shape[1] > image.shape[0]  # two views side by side
    printed = capsys.readouterr().out
    assert "mask IoU" in printed and "summary.md" in printed


def test_eval_real_errors_name_the_folder(tiny_models, tmp_path, capsys):
    detector, pose = tiny_models
    assert main(["eval", "real", str(tmp_path / "nowhere"), "--detector", str(detector), "--pose", str(pose)]) == 1
    assert "nowhere" in capsys.readouterr().err
    with pytest.raises(EvaluationError, match="at least one character folder"):
        evaluate_real([], detector, pose)


def test_a_transparent_texture_is_seen_on_white_paper(sample_data_dir, tmp_path):
    folder = tmp_path / "char2"
    shutil.copytree(sample_data_dir / "characters" / "char2", folder)
    character = load_character(folder)
    texture = character.texture.copy()
    texture[~character.mask] = 0  # transparent black around the figure
    Image.fromarray(texture, mode="RGBA").save(folder / "texture.png")
    view = character_views(folder, [DRAWING])[0]
    assert (view.image[~character.mask] == 255).all()
    np.testing.assert_array_equal(view.image[character.mask], character.texture[character.mask][:, :3])


def test_eval_real_flip_test_follows_the_model_unless_turned_off(sample_data_dir, tiny_models, tmp_path):
    detector, pose = tiny_models
    character = str(sample_data_dir / "characters" / "char1")
    runs = {}
    for name, flags in (("model", []), ("off", ["--no-flip-test"])):
        assert main(["eval", "real", character, "--views", "drawing", "--detector", str(detector), "--pose",
                     str(pose), "--out", str(tmp_path / name), *flags]) == 0
        runs[name] = json.loads((tmp_path / name / "summary.json").read_text())
    assert runs["model"]["flip_test"] is True and runs["off"]["flip_test"] is False  # the export says true
    # Same boxes, other joints: only the pose model's input changed.
    model, off = runs["model"]["records"][0], runs["off"]["records"][0]
    assert model["box_xywh"] == off["box_xywh"]
    assert model["joint_error_px"] != off["joint_error_px"]
