"""COCO mAP: ground truth scores 1.0, a known perturbation matches pycocotools run directly, sigmas are checked, the
torch and ONNX prediction paths run through the CLI."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from amateur_drawings.cli.main import main
from amateur_drawings.coco import load_coco
from amateur_drawings.coco.masks import mask_to_rle
from amateur_drawings.coco.schema import COCO_KEYPOINT_SIGMAS
from amateur_drawings.coco.evaluation import EvaluationError, evaluate_results
from eval.predict import pose_rows, predict_dataset

# Not a COCO default: the nose and eyes four times as lenient, the rest as COCO.
CUSTOM_SIGMAS = tuple(s * (4 if k < 3 else 1) for k, s in enumerate(COCO_KEYPOINT_SIGMAS))


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> dict:
    """8 synthetic 128-px photos (polygons, 17 keypoints per figure; one photo has two figures) and their COCO file."""
    from amateur_drawings.synth import SynthConfig, write_dataset

    root = tmp_path_factory.mktemp("map_data")
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
    annotations = write_dataset(root / "data", 8, seed=3, config=config, progress=False)
    dataset = load_coco(annotations)
    assert dataset.num_annotations > len(dataset)  # a photo with two figures
    return {"annotations": annotations, "images": root / "data" / "images", "dataset": dataset}


def figures(dataset):
    """``(image, annotation)`` of every non-crowd figure, in a fixed order."""
    return [(image, annotation) for image in dataset.iter_images() for annotation in dataset.annotations_for(image.id)
            if not annotation.iscrowd]


def ground_truth_results(dataset) -> list[dict]:
    results = []
    for image, annotation in figures(dataset):
        results.append({
            "image_id": image.id, "category_id": annotation.category_id, "score": 1.0,
            "bbox": annotation.bbox_xywh.tolist(),
            "segmentation": mask_to_rle(annotation.mask(image.height, image.width)),
            "keypoints": annotation.keypoints.reshape(-1).tolist(),
        })
    return results


def perturbed_results(dataset, shift_px: float = 3.0, jitter_px: float = 2.0, seed: int = 0) -> list[dict]:
    """Boxes shifted right by ``shift_px``, masks shifted down by 2 px, keypoints jittered, scores varied."""
    rng = np.random.default_rng(seed)
    results = []
    for record, (image, annotation) in zip(ground_truth_results(dataset), figures(dataset)):
        mask = np.zeros((image.height, image.width), bool)
        source = annotation.mask(image.height, image.width)
        mask[2:] = source[:-2]
        keypoints = np.asarray(record["keypoints"], dtype=np.float64).reshape(17, 3)
        keypoints[:, :2] += rng.normal(0, jitter_px, (17, 2))
        x, y, w, h = record["bbox"]
        results.append({**record, "score": float(rng.uniform(0.3, 1.0)), "bbox": [x + shift_px, y, w, h],
                        "segmentation": mask_to_rle(mask), "keypoints": keypoints.reshape(-1).tolist()})
    return results


def pycocotools_direct(annotations: Path, results_file: Path, iou_type: str, sigmas=None) -> list[float]:
    with contextlib.redirect_stdout(io.StringIO()):
        ground_truth = COCO(str(annotations))
        evaluation = COCOeval(ground_truth, ground_truth.loadRes(str(results_file)), iou_type)
        if sigmas is not None:
            evaluation.params.kpt_oks_sigmas = np.asarray(sigmas)
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
    return evaluation.stats.tolist()


def test_ground_truth_as_predictions_scores_one(data):
    metrics = evaluate_results(data["dataset"], ground_truth_results(data["dataset"]))
    assert set(metrics) == {"bbox", "segm", "keypoints"}
    for iou_type, values in metrics.items():
        for name in ("mAP", "AP50", "AP75", "AR"):
            assert values[name] == pytest.approx(1.0), (iou_type, name, values)
        assert values["num_results"] == data["dataset"].num_annotations


@pytest.mark.parametrize("sigmas", [None, CUSTOM_SIGMAS], ids=["coco_sigmas", "custom_sigmas"])
def test_perturbation_matches_pycocotools_run_directly(data, tmp_path, sigmas):
    results = perturbed_results(data["dataset"])
    results_file = tmp_path / "results.json"
    results_file.write_text(json.dumps(results))
    ours = evaluate_results(data["dataset"], results_file, oks_sigmas=sigmas)
    for iou_type, ar_index in (("bbox", 8), ("segm", 8), ("keypoints", 5)):
        # One iou type per direct run: pycocotools would take the bbox of every record for "segm" too.
        only = [{k: v for k, v in r.items() if k in ("image_id", "category_id", "score", {
            "bbox": "bbox", "segm": "segmentation", "keypoints": "keypoints"}[iou_type])} for r in results]
        typed_file = tmp_path / f"results_{iou_type}.json"
        typed_file.write_text(json.dumps(only))
        direct = pycocotools_direct(data["annotations"], typed_file, iou_type,
                                    sigmas if iou_type == "keypoints" else None)
        expected = [direct[0], direct[1], direct[2], direct[ar_index]]
        got = [ours[iou_type][name] for name in ("mAP", "AP50", "AP75", "AR")]
        assert got == pytest.approx(expected, abs=1e-12), iou_type
        assert got[0] < 0.999  # the perturbation is seen: a scorer that ignores predictions would fail here


def test_custom_sigmas_change_the_keypoint_score(data):
    results = perturbed_results(data["dataset"], jitter_px=3.0)
    default = evaluate_results(data["dataset"], results, ("keypoints",))["keypoints"]["mAP"]
    lenient = evaluate_results(data["dataset"], results, ("keypoints",), oks_sigmas=CUSTOM_SIGMAS)
    assert lenient["keypoints"]["mAP"] > default


@pytest.mark.parametrize("sigmas", [COCO_KEYPOINT_SIGMAS[:16], (*COCO_KEYPOINT_SIGMAS, 0.1)])
def test_wrong_sigma_count_is_a_clear_error(data, sigmas):
    with pytest.raises(EvaluationError, match="expected 17 values.*got 1[68]"):
        evaluate_results(data["dataset"], ground_truth_results(data["dataset"]), oks_sigmas=sigmas)


def test_cli_rejects_bad_sigmas_in_one_line(data, tmp_path, capsys):
    results_file = tmp_path / "r.json"
    results_file.write_text(json.dumps(ground_truth_results(data["dataset"])))
    code = _map_main([str(data["annotations"]), "--results", str(results_file), "--oks-sigmas", "0.1,0.2"])
    assert code == 1
    assert "expected 17 values" in capsys.readouterr().err


def test_results_for_an_unknown_image_are_refused(data):
    results = ground_truth_results(data["dataset"])
    results[0]["image_id"] = 999_999
    with pytest.raises(EvaluationError, match="image_id 999999"):
        evaluate_results(data["dataset"], results)


def test_cli_results_file_prints_a_table_and_writes_metrics(data, tmp_path, capsys):
    results_file, out = tmp_path / "r.json", tmp_path / "metrics.json"
    results_file.write_text(json.dumps(perturbed_results(data["dataset"])))
    assert _map_main([str(data["annotations"]), "--results", str(results_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "mAP" in printed and "keypoints" in printed
    metrics = json.loads(out.read_text())["metrics"]
    assert metrics == evaluate_results(data["dataset"], results_file)


class _GroundTruthDetector:
    """A stand-in Mask R-CNN returning the ground truth of the image it is given (matched by its pixels' shape)."""

    def __init__(self, dataset):
        import torch

        self.torch, self.dataset, self.calls = torch, dataset, iter(dataset.image_ids)

    def eval(self):
        return self

    def __call__(self, images):
        image_id = next(self.calls)
        image = self.dataset.image(image_id)
        annotations = self.dataset.annotations_for(image_id)
        assert tuple(images[0].shape) == (3, image.height, image.width)
        boxes = np.array([a.bbox_xyxy for a in annotations], np.float32)
        masks = np.stack([a.mask(image.height, image.width) for a in annotations]).astype(np.float32)
        return [{"boxes": self.torch.from_numpy(boxes), "scores": self.torch.ones(len(boxes)),
                 "labels": self.torch.ones(len(boxes), dtype=self.torch.int64),
                 "masks": self.torch.from_numpy(masks[:, None])}]


def test_detector_prediction_path_scores_a_perfect_detector_one(data):
    from amateur_drawings.inference import DetectorPredictor
    from amateur_drawings.inference.metadata import detector_metadata
    from training.inference import TorchBackend

    backend = TorchBackend(_GroundTruthDetector(data["dataset"]), "detector", detector_metadata("test", 0.5))
    results = predict_dataset(DetectorPredictor(backend), data["dataset"], data["images"])
    metrics = evaluate_results(data["dataset"], results, ("bbox", "segm"))
    assert metrics["bbox"]["mAP"] == pytest.approx(1.0) and metrics["segm"]["mAP"] == pytest.approx(1.0)


def test_pose_checkpoint_and_its_onnx_export_through_the_cli(data, tmp_path):
    from training.export import export_pose, synthetic_pose_crops
    from training.models import PoseConfig, build_pose_model, save_model_checkpoint

    config = PoseConfig(backbone="resnet18", input_size_wh=(96, 128))
    model = build_pose_model(config)
    checkpoint, onnx_path = tmp_path / "pose.pth", tmp_path / "pose.onnx"
    save_model_checkpoint(checkpoint, model, "pose", config, "test")
    export_pose(model, onnx_path, synthetic_pose_crops(2, config.input_size_wh), "test")

    outputs = {}
    for flag, path in (("--checkpoint", checkpoint), ("--onnx", onnx_path)):
        out, saved = tmp_path / f"metrics{flag}.json", tmp_path / f"results{flag}.json"
        code = _map_main([str(data["annotations"]), "--images", str(data["images"]), flag, str(path),
                          "--out", str(out), "--save-results", str(saved)])
        assert code == 0
        metrics = json.loads(out.read_text())["metrics"]
        assert list(metrics) == ["keypoints"]
        assert metrics["keypoints"]["num_results"] == len(pose_rows(data["dataset"], data["dataset"].image_ids))
        assert 0.0 <= metrics["keypoints"]["mAP"] <= 1.0
        outputs[flag] = json.loads(saved.read_text())

    # The ONNX path (contract + numpy crop/decode) predicts what torch does, figure by figure.
    torch_points = np.array([r["keypoints"] for r in outputs["--checkpoint"]]).reshape(-1, 17, 3)
    onnx_points = np.array([r["keypoints"] for r in outputs["--onnx"]]).reshape(-1, 17, 3)
    distance = np.linalg.norm(torch_points[..., :2] - onnx_points[..., :2], axis=-1)
    assert np.mean(distance < 0.5) > 0.95
    np.testing.assert_allclose(torch_points[..., 2], onnx_points[..., 2], atol=1e-4)


# --- CLI plumbing: `eval map` once the eval group exists, else the subcommand alone ------------------------------


def _has_eval_group() -> bool:
    import argparse

    from amateur_drawings.cli.main import build_parser

    def subcommands(parser) -> dict:
        actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        return actions[0].choices if actions else {}

    group = subcommands(build_parser()).get("eval")
    return group is not None and "map" in subcommands(group)


def _map_main(argv: list[str]) -> int:
    """``amateur-drawings eval map ARGV`` through the real entry point when hooked, else through a bare parser."""
    if _has_eval_group():
        return main(["eval", "map", *argv])
    import argparse

    from amateur_drawings.cli.eval_map import add_map_subcommand
    from amateur_drawings.errors import AmateurDrawingsError

    parser = argparse.ArgumentParser(prog="eval")
    add_map_subcommand(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["map", *argv])
    try:
        return int(args.handler(args) or 0)
    except AmateurDrawingsError as error:
        import sys

        print(f"error: {error}", file=sys.stderr)
        return 1


def _contract_detector(path: Path, figure_box_xyxy=(4, 6, 40, 70)) -> None:
    """A hand-built ONNX detector honouring the contract: two fixed boxes (label 1 at ``figure_box_xyxy``, then a
    label-0 one that must be dropped) whose masks are the image's dark pixels (red channel < 0.5)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    from amateur_drawings.inference.metadata import detector_metadata

    constants = {
        "boxes": np.array([figure_box_xyxy, [0, 0, 5, 5]], np.float32), "labels": np.array([1, 0], np.int64),
        "scores": np.array([0.9, 0.8], np.float32), "start": np.array([0], np.int64), "end": np.array([1], np.int64),
        "threshold": np.array(0.5, np.float32), "axis": np.array([0], np.int64),
    }
    nodes = [helper.make_node("Constant", [], [name], value=numpy_helper.from_array(value, name))
             for name, value in constants.items()]
    nodes += [
        helper.make_node("Slice", ["image", "start", "end", "axis"], ["red"]),
        helper.make_node("Less", ["red", "threshold"], ["dark"]),
        helper.make_node("Cast", ["dark"], ["dark_float"], to=TensorProto.FLOAT),
        helper.make_node("Unsqueeze", ["dark_float", "axis"], ["one_mask"]),
        helper.make_node("Concat", ["one_mask", "one_mask"], ["masks"], axis=0),
    ]
    graph = helper.make_graph(
        nodes, "contract_detector", [helper.make_tensor_value_info("image", TensorProto.FLOAT, [3, "H", "W"])],
        [helper.make_tensor_value_info("boxes", TensorProto.FLOAT, [2, 4]),
         helper.make_tensor_value_info("labels", TensorProto.INT64, [2]),
         helper.make_tensor_value_info("scores", TensorProto.FLOAT, [2]),
         helper.make_tensor_value_info("masks", TensorProto.FLOAT, [2, 1, "H", "W"])])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for key, value in detector_metadata("test", 0.5).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    onnx.save(model, str(path))


def test_detector_onnx_path_follows_the_contract(data, tmp_path):
    from amateur_drawings.coco.masks import rle_to_mask
    from amateur_drawings.datasets import load_dataset_image
    from eval.predict import predict_file

    path = tmp_path / "detector.onnx"
    _contract_detector(path)
    task, results = predict_file(path, data["dataset"], data["images"])
    assert task == "detector" and len(results) == len(data["dataset"])  # the label-0 detection is dropped
    for record in results:
        assert record["bbox"] == [4.0, 6.0, 36.0, 64.0] and record["score"] == pytest.approx(0.9)
        dark = load_dataset_image(data["dataset"], data["images"], record["image_id"])[..., 0] < 127.5
        assert np.array_equal(rle_to_mask(record["segmentation"]), dark)
    out = tmp_path / "metrics.json"
    assert _map_main([str(data["annotations"]), "--images", str(data["images"]), "--onnx", str(path),
                      "--out", str(out)]) == 0
    metrics = json.loads(out.read_text())["metrics"]
    assert list(metrics) == ["bbox", "segm"]
    assert metrics["bbox"] == evaluate_results(data["dataset"], results, ("bbox",))["bbox"]


def test_polygon_segmentations_in_results_are_scored_as_their_masks(data):
    dataset = data["dataset"]
    results = ground_truth_results(dataset)
    for record, (_, annotation) in zip(results, figures(dataset)):
        record["segmentation"] = [p.tolist() for p in annotation.polygons]
    assert evaluate_results(dataset, results, ("segm",))["segm"]["mAP"] == pytest.approx(1.0)
