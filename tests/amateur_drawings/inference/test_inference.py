"""The inference layer without torch: the detection copy's size and the exact mapping back to the photo, the
predictors' metadata checks, and one-line errors for tiny and blank photos."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from onnx_stand_ins import constant_model, detector_model
from PIL import Image

from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.inference import (
    DetectorPredictor, ModelError, PosePredictor, check_photo, onnx_session, resized_for_detection,
)
from amateur_drawings.inference.metadata import pose_metadata


def copy_frame_detector(path, boxes_xyxy, copy_hw, rectangles) -> str:
    """Detections given in the copy's frame: boxes, and masks that are the given rectangles (x0, y0, x1, y1)."""
    masks = np.zeros((len(boxes_xyxy), 1, *copy_hw), np.float32)
    for mask, (x0, y0, x1, y1) in zip(masks, rectangles):
        mask[0, y0:y1, x0:x1] = 1.0
    return detector_model(path, boxes_xyxy, np.full(len(boxes_xyxy), 0.9, np.float32), masks)


def test_the_detector_sees_a_1000_px_copy_and_boxes_and_masks_map_back_exactly(tmp_path):
    photo = np.full((1500, 2000, 3), 200, np.uint8)
    copy, scale = resized_for_detection(photo, 1000)
    assert copy.shape == (750, 1000, 3) and scale == (2.0, 2.0)
    assert resized_for_detection(photo[:900, :800], 1000)[0].shape == (900, 800, 3)  # small photos go as they are
    # The stand-in's masks are (750, 1000): the predictor refuses outputs whose size is not the input's.
    path = copy_frame_detector(tmp_path / "det.onnx", [[100, 50, 300, 400]], (750, 1000), [(100, 50, 300, 400)])
    detections = DetectorPredictor.from_onnx(path)(photo)
    np.testing.assert_array_equal(detections.boxes_xyxy, [[200, 100, 600, 800]])
    expected = np.zeros((1500, 2000), bool)
    expected[100:800, 200:600] = True
    np.testing.assert_array_equal(detections.mask(0), expected)
    np.testing.assert_array_equal(detections.union_mask([0, 0, 400, 1500]), expected & (np.arange(2000) < 400))
    with pytest.raises(ModelError, match="detector outputs disagree"):
        DetectorPredictor.from_onnx(path, detection_long_side_px=None)(photo)  # the full photo, masks of the copy
    with pytest.raises(ConfigError, match="detection long side 10 px: give at least 32"):
        DetectorPredictor.from_onnx(path, detection_long_side_px=10)


def test_an_uneven_resize_maps_each_axis_by_its_own_factor(tmp_path):
    photo = np.full((1001, 1333, 3), 90, np.uint8)
    copy, (sx, sy) = resized_for_detection(photo, 1000)
    assert copy.shape == (751, 1000, 3) and sx == 1333 / 1000 and sy == 1001 / 751
    path = copy_frame_detector(tmp_path / "det.onnx", [[10, 20, 500, 700]], (751, 1000), [(10, 20, 500, 700)])
    box = DetectorPredictor.from_onnx(path)(photo).boxes_xyxy[0]
    np.testing.assert_allclose(box, [10 * sx, 20 * sy, 500 * sx, 700 * sy], rtol=0, atol=1e-9)


def test_predictors_check_the_role_and_the_metadata(tmp_path):
    det = copy_frame_detector(tmp_path / "det.onnx", [[0, 0, 4, 4]], (64, 64), [(0, 0, 4, 4)])
    with pytest.raises(ModelError, match="expected 'pose'"):
        PosePredictor.from_onnx(det)
    with pytest.raises(ModelError, match="no such ONNX model"):
        DetectorPredictor.from_onnx(tmp_path / "missing.onnx")
    bad = pose_metadata("stand-in", (192, 256), 4)
    bad["keypoint_names"] = '["nose"]'
    path = constant_model(tmp_path / "pose.onnx", {"heatmaps": np.zeros((1, 17, 64, 48), np.float32)},
                          ["batch", 3, 256, 192], bad)
    with pytest.raises(ModelError, match="not the 17 COCO keypoints"):
        PosePredictor.from_onnx(path)
    assert onnx_session(det, threads=1).get_session_options().intra_op_num_threads == 1


def test_tiny_and_blank_photos_get_one_line_errors_naming_the_file(tmp_path):
    with pytest.raises(ImageLoadError, match=r"^a\.png: photo is 1x1 px, too small"):
        check_photo(np.zeros((1, 1, 3), np.uint8), "a.png")
    with pytest.raises(ImageLoadError, match=r"^b\.png: photo is blank"):
        check_photo(np.full((400, 300, 3), 255, np.uint8), "b.png")
    ink = np.full((400, 300, 3), 255, np.uint8)
    ink[200, 10:20] = 0
    check_photo(ink, "ink.png")  # one short stroke is not blank


@pytest.mark.parametrize("size, message", [((1, 1), "photo is 1x1 px, too small"), ((500, 400), "photo is blank")])
def test_the_animate_command_names_the_bad_photo_on_one_line(tmp_path, size, message):
    det = copy_frame_detector(tmp_path / "det.onnx", [[0, 0, 4, 4]], (64, 64), [(0, 0, 4, 4)])
    pose = constant_model(tmp_path / "pose.onnx", {"heatmaps": np.zeros((1, 17, 64, 48), np.float32)},
                          ["batch", 3, 256, 192], pose_metadata("stand-in", (192, 256), 4))
    photo = tmp_path / "photo.png"
    Image.new("RGB", size, (255, 255, 255)).save(photo)
    run = subprocess.run([sys.executable, "-m", "amateur_drawings.cli.main", "animate", str(photo), "--detector", det,
                          "--pose", pose, "--out", str(tmp_path / "out.gif"), "--detect-long-side", "800"],
                         capture_output=True, text=True)
    assert run.returncode != 0
    lines = [line for line in run.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and str(photo) in lines[0] and message in lines[0], run.stderr
