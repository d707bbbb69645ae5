"""ONNX export: the contract's names, shapes and metadata, parity with torch on synthetic drawings, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import onnx
import onnxruntime
import pytest
import torch

from amateur_drawings.cli.main import main
from amateur_drawings.inference.metadata import ModelMetadataError, read_metadata
from training import export as export_module
from training.export import (
    ExportError,
    compare_detections,
    export_detector,
    export_pose,
    int8_path,
    parity_path,
    quantize_int8,
    synthetic_detector_images,
    synthetic_pose_crops,
)
from training.models import DetectorConfig, PoseConfig, build_detector, build_pose_model, save_model_checkpoint

POSE = PoseConfig(backbone="resnet18", input_size_wh=(64, 96))


@pytest.fixture(scope="module")
def pose_crops() -> torch.Tensor:
    return synthetic_pose_crops(2, POSE.input_size_wh)


def _session(path):
    from amateur_drawings.inference import onnx_session

    return onnx_session(path)


def test_pose_export_contract_parity_and_int8(tmp_path, pose_crops):
    model = build_pose_model(POSE)
    out = tmp_path / "pose.onnx"
    report = export_pose(model, out, pose_crops, config_sha256="c0ffee")
    assert report["passed"] and report["max_abs_heatmap_diff"] < 1e-4
    assert json.loads(parity_path(out).read_text())["passed"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pose.onnx", "pose.onnx.parity.json"]  # one file

    onnx.checker.check_model(str(out))
    session = _session(out)
    assert [(i.name, i.shape[1:]) for i in session.get_inputs()] == [("image", [3, 96, 64])]
    assert [o.name for o in session.get_outputs()] == ["heatmaps"]
    batch = torch.cat([pose_crops, pose_crops[:1]])  # batch 3: the axis is dynamic (the trace used 1)
    heatmaps = session.run(None, {"image": batch.numpy()})[0]
    with torch.no_grad():
        np.testing.assert_allclose(heatmaps, model.eval()(batch).numpy(), atol=1e-4)
    assert heatmaps.shape == (3, 17, 24, 16)

    metadata = read_metadata(out)
    assert metadata["amateur_drawings.task"] == "pose"
    assert metadata["input_size_wh"] == [64, 96] and metadata["heatmap_stride"] == 4
    assert metadata["normalization_mean"] == [0.485, 0.456, 0.406]
    assert metadata["input_format"] == "RGB float32 NCHW ImageNet-normalised"
    assert metadata["flip_index"][1:3] == [2, 1] and len(metadata["keypoint_names"]) == 17
    # The crop aspect of the training crops: the input's (0.75 for the paper's 192 x 256).
    assert metadata["bbox_padding"] == 1.25 and metadata["aspect_ratio_wh"] == pytest.approx(64 / 96)
    assert metadata["config_sha256"] == "c0ffee"
    assert {p.key: p.value for p in onnx.load(str(out)).metadata_props}["heatmap_stride"] == "4"  # strings

    int8 = quantize_int8(out, "pose", pose_crops)
    assert int8["ok"], int8
    assert {"max_abs_heatmap_diff", "max_keypoint_diff_px"} <= set(int8)
    assert read_metadata(int8_path(out))["amateur_drawings.task"] == "pose"


def test_failed_parity_raises_and_leaves_no_model(tmp_path, pose_crops, monkeypatch):
    monkeypatch.setattr(export_module, "HEATMAP_TOLERANCE", -1.0)
    out = tmp_path / "pose.onnx"
    with pytest.raises(ExportError, match="disagrees"):
        export_pose(build_pose_model(POSE), out, pose_crops, config_sha256="x")
    assert not out.exists()
    assert not json.loads(parity_path(out).read_text())["passed"]  # the evidence stays


def test_detector_export_contract_and_parity(tmp_path):
    # A random detector scores its boxes around 0.5: threshold 0 keeps detections for the parity check to compare.
    config = DetectorConfig(backbone="resnet18", freeze_trunk=False, min_size=128, max_size=160,
                            box_score_threshold=0.0, box_detections_per_img=10)
    torch.manual_seed(0)
    model = build_detector(config)
    images = synthetic_detector_images(2, long_side_px=128)
    assert images[0].shape[1:] != images[1].shape[1:]  # parity runs a size other than the traced one
    out = tmp_path / "detector.onnx"
    report = export_detector(model, out, images, config_sha256="feed")
    assert report["passed"] and report["total_detections"] == 20
    for image_report in report["images"]:
        assert image_report["max_box_diff_px"] < 1.0 and image_report["min_decisive_mask_iou"] > 0.99
        assert image_report["max_mask_prob_diff"] < 0.05

    session = _session(out)
    assert [i.name for i in session.get_inputs()] == ["image"]
    assert [o.name for o in session.get_outputs()] == ["boxes", "labels", "scores", "masks"]
    boxes, labels, scores, masks = session.run(None, {"image": torch.rand(3, 100, 140).numpy()})
    assert boxes.shape == (10, 4) and labels.dtype == np.int64 and scores.shape == (10,)
    assert masks.shape == (10, 1, 100, 140) and masks.dtype == np.float32
    assert np.all(boxes[:, 2] <= 140) and np.all(np.diff(scores) <= 0)

    metadata = read_metadata(out)
    assert metadata["amateur_drawings.task"] == "detector"
    assert metadata["class_names"] == ["background", "human figure"]
    assert metadata["score_threshold"] == 0.0 and metadata["mask_threshold"] == 0.5
    assert metadata["input_format"] == "RGB float32 CHW in [0,1]"


def test_fixed_size_detector_export_and_its_predictor(tmp_path):
    """``export_detector(fixed_hw=...)``: a static (3, H, W) input, metadata input_hw, parity on the samples fitted
    into it; the predictor fits any photo into it and maps boxes and masks back to the photo."""
    import cv2

    from amateur_drawings.errors import ConfigError
    from amateur_drawings.inference import DetectorPredictor, OnnxBackend
    from amateur_drawings.inference.detector import check_fixed_hw, letterbox

    config = DetectorConfig(backbone="resnet18", freeze_trunk=False, min_size=128, max_size=160,
                            box_score_threshold=0.0, box_detections_per_img=10)
    torch.manual_seed(0)
    model = build_detector(config)
    images = synthetic_detector_images(2, long_side_px=128)
    fixed, dynamic = tmp_path / "fixed.onnx", tmp_path / "dynamic.onnx"
    report = export_detector(model, fixed, images, config_sha256="feed", fixed_hw=(128, 160))
    assert report["passed"] and report["total_detections"] == 20
    assert all(image["image_hw"] == [128, 160] for image in report["images"])  # the samples, fitted
    export_detector(model, dynamic, images, config_sha256="feed")
    session = _session(fixed)
    assert session.get_inputs()[0].shape == [3, 128, 160] and session.get_outputs()[3].shape[1:] == [1, 128, 160]
    assert read_metadata(fixed)["input_hw"] == [128, 160] and "input_hw" not in read_metadata(dynamic)

    photo = (images[0].numpy().transpose(1, 2, 0) * 255).round().astype(np.uint8)
    exact = cv2.resize(photo, (160, 128), interpolation=cv2.INTER_AREA)  # fills the input: no padding
    predictors = [DetectorPredictor(OnnxBackend(path, "detector"), detection_long_side_px=None)
                  for path in (fixed, dynamic)]
    on_fixed, on_dynamic = (predictor(exact) for predictor in predictors)
    assert len(on_fixed) == len(on_dynamic) == 10
    np.testing.assert_allclose(on_fixed.boxes_xyxy, on_dynamic.boxes_xyxy, atol=0.05)
    np.testing.assert_allclose(on_fixed.mask_probabilities, on_dynamic.mask_probabilities, atol=1e-3)
    # Another aspect (100 x 70): fitted at 128 / 100 = 1.28 into 128 x 90 of the input, the rest padding.
    narrow = cv2.resize(photo, (70, 100), interpolation=cv2.INTER_AREA)
    canvas, fitted_hw = letterbox(narrow, (128, 160))
    assert fitted_hw == (128, 90) and canvas.shape == (3, 128, 160)
    np.testing.assert_allclose(canvas[:, :, 90:], np.broadcast_to(np.array([0.485, 0.456, 0.406], np.float32)[
        :, None, None], (3, 128, 70)))
    detections = predictors[0](narrow)
    assert detections.mask_probabilities.shape[1:] == (128, 90) and detections.photo_hw == (100, 70)
    assert np.all(detections.boxes_xyxy >= 0) and np.all(detections.boxes_xyxy[:, [0, 2]] <= 70 + 1e-6)
    assert np.all(detections.boxes_xyxy[:, [1, 3]] <= 100 + 1e-6)
    assert detections.mask(0).shape == (100, 70)
    with pytest.raises(ConfigError, match=r"^export --fixed-size: 100x160: each side a multiple of 32"):
        check_fixed_hw((100, 160), "export --fixed-size")
    with pytest.raises(ConfigError, match="multiple of 32 from 32 to 2048"):
        export_detector(model, tmp_path / "big.onnx", images, config_sha256="feed", fixed_hw=(4096, 160))


def test_opsets_other_than_the_contract_s_export_with_parity(tmp_path, pose_crops, capsys):
    model = build_pose_model(POSE)
    report = export_pose(model, tmp_path / "pose13.onnx", pose_crops, config_sha256="x", opset=13)
    assert report["passed"] and onnx.load(str(tmp_path / "pose13.onnx")).opset_import[0].version == 13
    with pytest.raises(ValueError, match="opset 8: the export is checked at opsets"):
        export_pose(model, tmp_path / "pose8.onnx", pose_crops, config_sha256="x", opset=8)
    checkpoint = save_model_checkpoint(tmp_path / "pose.pt", model, "pose", POSE, "beef")
    assert main(["export", str(checkpoint), "--out", str(tmp_path / "p.onnx"), "--opset", "30"]) == 1
    assert "export --opset 30: the export is checked at opsets" in capsys.readouterr().err
    assert main(["export", str(checkpoint), "--out", str(tmp_path / "p.onnx"), "--fixed-size", "128x96"]) == 1
    assert "a pose model's input is fixed already" in capsys.readouterr().err
    assert not (tmp_path / "p.onnx").exists()


def _detections(masks: np.ndarray, shift_px: int = 0) -> dict:
    masks = np.roll(masks, shift_px, axis=-1)
    count = len(masks)
    return {"boxes": np.tile(np.array([[10.0, 10.0, 30.0, 30.0]], np.float32), (count, 1)),
            "labels": np.ones(count, np.int64), "scores": np.linspace(0.9, 0.5, count, dtype=np.float32),
            "masks": masks}


def test_detection_comparison_ignores_threshold_ties_but_not_a_misplaced_mask():
    masks = np.zeros((2, 1, 40, 40), np.float32)
    masks[:, :, 10:30, 10:30] = 0.95
    masks[1, :, 30:32, 10:30] = 0.5  # a band sitting on the threshold, where rounding decides
    nudged = masks.copy()
    nudged[1, :, 30:32, 10:30] = 0.5 + 1e-6
    report = compare_detections(_detections(masks), _detections(nudged))
    assert report["min_mask_iou"] < 0.99 and report["min_decisive_mask_iou"] == 1.0
    assert not export_module._detector_failures(0, report)

    shifted = compare_detections(_detections(masks), _detections(masks, shift_px=2))
    failures = export_module._detector_failures(0, shifted)
    assert any("mask IoU" in f for f in failures) and any("probabilities differ" in f for f in failures)


def test_detection_comparison_leaves_out_the_masks_of_boxes_thinner_than_a_pixel():
    """torchvision's and onnxruntime's RoIAlign sample a sliver at the image edge differently (the paper-size detector
    from random weights: a 0.02-px-wide box at x = W, masks 0.5 apart down the column); its box still counts."""
    masks = np.zeros((1, 1, 40, 40), np.float32)
    masks[:, :, :, 39] = 0.5
    other = masks.copy()
    other[:, :, :, 39] = 0.001
    sliver = {**_detections(masks), "boxes": np.array([[38.98, 1.0, 39.0, 40.0]], np.float32)}
    report = compare_detections(sliver, {**_detections(other), "boxes": sliver["boxes"]})
    assert report["thin_boxes"] == 1 and not export_module._detector_failures(0, report)
    moved = compare_detections(sliver, {**_detections(other), "boxes": sliver["boxes"] + 2.0})
    assert any("box differs" in f for f in export_module._detector_failures(0, moved))
    wide = compare_detections(_detections(masks), _detections(other))  # a 20-px box: its masks are compared
    assert wide["thin_boxes"] == 0 and any("probabilities differ" in f for f in export_module._detector_failures(0, wide))


def test_export_cli_on_a_checkpoint(tmp_path, capsys):
    checkpoint = save_model_checkpoint(tmp_path / "pose.pt", build_pose_model(POSE), "pose", POSE, "beef")
    out = tmp_path / "exported" / "pose.onnx"
    # A random model's flat heatmaps make its PCK a coin toss: the limit here is loose, the gate is tested below.
    assert main(["export", str(checkpoint), "--out", str(out), "--quantize-int8", "--int8-max-loss", "100",
                 "--int8-validation-images", "2"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["parity"] == "passed" and summary["int8"] == str(int8_path(out))
    assert set(summary["int8_loss_points"]) == {"keypoint_map", "pck_0.1"}
    report = json.loads(parity_path(out).read_text())
    assert report["int8"]["ok"] and report["checkpoint"] == str(checkpoint)
    assert read_metadata(out)["config_sha256"] == "beef"


def test_export_cli_reports_a_bad_checkpoint_in_one_line(tmp_path, capsys):
    torch.save({"task": "pose"}, tmp_path / "bad.pt")
    assert main(["export", str(tmp_path / "bad.pt"), "--out", str(tmp_path / "m.onnx")]) == 1
    assert "missing keys" in capsys.readouterr().err


def test_read_metadata_rejects_foreign_models(tmp_path):
    graph = onnx.helper.make_graph(
        [onnx.helper.make_node("Identity", ["x"], ["y"])], "g",
        [onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1])],
        [onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1])],
    )
    path = tmp_path / "foreign.onnx"
    onnx.save(onnx.helper.make_model(graph), str(path))
    with pytest.raises(ModelMetadataError, match="amateur_drawings.task"):
        read_metadata(path)


def test_metadata_reader_does_not_import_torch():
    code = "import sys, amateur_drawings.inference.metadata; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_int8_is_static_qdq_and_the_gate_refuses_a_copy_that_loses_too_much(tmp_path, pose_crops):
    from training.quantize import synthetic_validation_set

    out = tmp_path / "pose.onnx"
    export_pose(build_pose_model(POSE), out, pose_crops, config_sha256="x")
    validation = synthetic_validation_set(2, 192)
    kept = quantize_int8(out, "pose", pose_crops, validation=validation, max_loss_points=1000.0)
    assert kept["ok"] and int8_path(out).exists(), kept
    assert set(kept["accuracy"]["loss_points"]) == {"keypoint_map", "pck_0.1"}
    op_types = {node.op_type for node in onnx.load(str(int8_path(out))).graph.node}
    assert {"QuantizeLinear", "DequantizeLinear"} <= op_types and "ConvInteger" not in op_types  # static, not dynamic
    # 7-bit weights (reduce_range: AVX2's paired uint8 x int8 sums saturate at 8 bits on the stem's image input).
    int8_graph = onnx.load(str(int8_path(out))).graph
    initializers = {t.name: onnx.numpy_helper.to_array(t) for t in int8_graph.initializer}
    dequantised = {node.output[0]: node.input[0] for node in int8_graph.node if node.op_type == "DequantizeLinear"}
    weights = {node.name: initializers[dequantised[node.input[1]]] for node in int8_graph.node
               if node.op_type == "Conv" and node.input[1] in dequantised}
    assert "/backbone/conv1/Conv" in weights and "/backbone/layer1/layer1.0/conv1/Conv" in weights
    assert all(w.dtype == np.int8 and 32 < np.abs(w).max() <= 64 for w in weights.values())
    # A limit no copy can meet (a gain of 1000 points): refused, and no INT8 file is left.
    refused = quantize_int8(out, "pose", pose_crops, validation=validation, max_loss_points=-1000.0)
    assert not refused["ok"] and refused["refused"] and "not written" in refused["error"]
    assert not int8_path(out).exists() and out.exists()


def test_tied_scores_check_counts_and_scores_but_not_which_boxes():
    masks = np.zeros((3, 1, 40, 40), np.float32)
    masks[:, :, 5:20, 5:20] = 0.9
    reference = _detections(masks)
    moved = {**_detections(masks, shift_px=9), "boxes": reference["boxes"] + 9.0}
    untied = compare_detections(reference, moved)
    assert any("box differs" in f for f in export_module._detector_failures(0, untied))
    tied_reference = {**reference, "scores": np.full(3, 0.99999, np.float32)}
    tied = compare_detections(tied_reference, {**moved, "scores": np.full(3, 0.99999, np.float32)})
    assert tied["reference_score_spread"] == 0.0 and not export_module._detector_failures(0, tied)
    fewer = compare_detections(tied_reference, {k: v[:2] for k, v in moved.items()})
    assert any("detections" in f for f in export_module._detector_failures(0, fewer))
