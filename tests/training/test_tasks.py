"""The task adapters: COCOeval wiring checked with oracle models (ground truth in, mAP 1 out), the data errors,
and one short real training run of each model through the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from torch import nn

from amateur_drawings.cli.main import main
from amateur_drawings.config import load_config
from amateur_drawings.datasets.detection import DrawingsDetectionDataset, detection_transforms
from amateur_drawings.errors import SplitError
from training.config import TrainConfig
from training.tasks.detection import DetectionTask
from training.tasks.pose import PoseTask

REPO = Path(__file__).resolve().parents[2]
DETECTOR = REPO / "configs/train/maskrcnn_r18_synthetic.yaml"
POSE = REPO / "configs/train/pose_r18_synthetic.yaml"


def _config(path: Path, overrides: list[str]) -> TrainConfig:
    return load_config(path, TrainConfig, overrides).model


class OracleDetector(nn.Module):
    """Returns the ground truth of the val images, in loader order (``shift_px`` moves every box and mask)."""

    def __init__(self, targets: list[dict], shift_px: int = 0):
        super().__init__()
        self.targets, self.shift_px = list(targets), shift_px

    def forward(self, images):
        outputs = []
        for image in images:
            target = self.targets.pop(0)
            masks = torch.roll(target["masks"].float(), self.shift_px, dims=-1)[:, None]
            outputs.append({"boxes": target["boxes"].as_subclass(torch.Tensor) + torch.tensor([self.shift_px, 0, self.shift_px, 0]),
                            "scores": torch.ones(len(masks)), "labels": target["labels"], "masks": masks})
        return outputs


def test_detector_validation_gives_map_1_for_the_ground_truth(data_overrides):
    task = DetectionTask(_config(DETECTOR, data_overrides))
    val = DrawingsDetectionDataset(task.data.val, task.data.images_dir, detection_transforms(False), task.data.val_ids)
    targets = [val[index][1] for index in range(len(val))]
    metrics = task.evaluate(OracleDetector(targets), torch.device("cpu"))
    assert metrics["bbox_mAP"] == pytest.approx(1.0) and metrics["segm_mAP"] == pytest.approx(1.0)
    shifted = task.evaluate(OracleDetector(targets, shift_px=8), torch.device("cpu"))
    assert shifted["bbox_mAP"] < 0.9 and shifted["segm_mAP"] < 0.9


class OraclePose(nn.Module):
    """Returns the ground-truth heatmaps of the val crops, in loader order (or all zeros)."""

    def __init__(self, heatmaps: torch.Tensor, zeros: bool = False):
        super().__init__()
        self.heatmaps, self.position, self.zeros = heatmaps, 0, zeros

    def forward(self, images):
        batch = self.heatmaps[self.position:self.position + len(images)]
        self.position += len(images)
        return torch.zeros_like(batch) if self.zeros else batch


def test_pose_validation_gives_high_oks_map_for_the_ground_truth(data_overrides):
    overrides = [*data_overrides, "task.flip_test=false", "task.model.input_size_wh=[192,256]"]
    task = PoseTask(_config(POSE, overrides))
    val = task._dataset(train=False)
    heatmaps = torch.stack([val[index]["heatmaps"] for index in range(len(val))])
    assert task.evaluate(OraclePose(heatmaps), torch.device("cpu"))["keypoints_mAP"] > 0.8
    assert task.evaluate(OraclePose(heatmaps, zeros=True), torch.device("cpu"))["keypoints_mAP"] < 0.1


def test_split_naming_unknown_image_ids_is_one_line_error(data_overrides, tmp_path, capsys):
    split = json.loads((Path(data_overrides[2].split("=", 1)[1]) / "train_2.json").read_text())
    split["image_ids"] = [987654]
    bad = tmp_path / "bad_split.json"
    bad.write_text(json.dumps(split))
    with pytest.raises(SplitError, match="987654"):
        DetectionTask(_config(DETECTOR, [*data_overrides, f"data.train_split={bad}"]))
    assert main(["train", str(POSE), "--work-dir", str(tmp_path / "w"), "--set", *data_overrides,
                 f"data.train_split={bad}"]) == 1
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert error.startswith("error: ") and "987654" in error


def test_training_images_without_annotations_are_skipped_and_none_left_is_an_error(data_overrides, synthetic_data,
                                                                                    tmp_path, caplog):
    coco = json.loads(Path(synthetic_data["annotations"]).read_text())
    split = json.loads((synthetic_data["splits_dir"] / "train_2.json").read_text())
    first, second = split["image_ids"]
    coco["annotations"] = [a for a in coco["annotations"] if a["image_id"] != first]
    one_empty = tmp_path / "one_empty.json"
    one_empty.write_text(json.dumps(coco))
    task = DetectionTask(_config(DETECTOR, [*data_overrides, f"data.annotations={one_empty}"]))
    assert task.train_ids == (second,)
    assert "skipped 1 of 2 image(s) without annotations" in caplog.text
    coco["annotations"] = [a for a in coco["annotations"] if a["image_id"] != second]
    none_left = tmp_path / "none_left.json"
    none_left.write_text(json.dumps(coco))
    assert main(["train", str(POSE), "--work-dir", str(tmp_path / "w"), "--set", *data_overrides,
                 f"data.annotations={none_left}"]) == 1


def test_config_typo_and_missing_weights_are_one_line_errors(data_overrides, tmp_path, capsys):
    assert main(["train", str(POSE), "--work-dir", str(tmp_path / "w"), "--set", *data_overrides,
                 "optimizer.lrr=0.1"]) == 1
    assert "did you mean 'lr'" in capsys.readouterr().err
    assert main(["train", str(POSE), "--work-dir", str(tmp_path / "w"), "--set", *data_overrides,
                 "task.model.backbone_weights={path: nowhere/resnet18.pth}"]) == 1
    assert "nowhere/resnet18.pth not found" in capsys.readouterr().err


def test_pose_training_through_the_cli(data_overrides, tmp_path, capsys):
    work_dir = tmp_path / "pose"
    args = ["train", str(POSE), "--work-dir", str(work_dir), "--no-progress", "--set", *data_overrides,
            "schedule.max_iterations=2", "data.batch_size=2", "data.accumulation_steps=1"]
    assert main(args) == 0
    results = json.loads((work_dir / "results.json").read_text())
    assert results["iteration"] == 2 and "keypoints_mAP" in results["best_metrics"]
    from training.models import load_model_from_checkpoint

    assert load_model_from_checkpoint(work_dir / "best.pth")[0] == "pose"
    assert str(work_dir / "metrics.jsonl") in capsys.readouterr().err


def test_detector_training_through_the_cli(data_overrides, tmp_path):
    work_dir = tmp_path / "detector"
    # CPU time: the box head runs on 512 sampled RoIs per image by default; the config lowers the counts.
    fewer_rois = ["task.model.box_batch_size_per_image=16", "task.model.rpn_pre_nms_top_n_train=64",
                  "task.model.rpn_post_nms_top_n_train=64", "task.model.rpn_pre_nms_top_n_test=32",
                  "task.model.rpn_post_nms_top_n_test=32", "task.model.box_detections_per_img=10"]
    args = ["train", str(DETECTOR), "--work-dir", str(work_dir), "--no-progress", "--set", *data_overrides,
            "schedule.max_iterations=1", "task.model.min_size=64", "task.model.max_size=96", *fewer_rois]
    assert main(args) == 0
    results = json.loads((work_dir / "results.json").read_text())
    assert results["iteration"] == 1 and {"bbox_mAP", "segm_mAP"} <= results["best_metrics"].keys()
    from training.models import load_model_from_checkpoint

    assert load_model_from_checkpoint(work_dir / "best.pth")[0] == "detector"


def test_images_without_a_figure_train_the_detector_as_negatives(data_overrides, synthetic_data, tmp_path):
    """``task.train_on_empty_images`` (models build's recipe) keeps the generator's blank and scenery pages: the
    detector sees a page without a figure and its losses stay finite (torchvision's negative samples)."""
    coco = json.loads(Path(synthetic_data["annotations"]).read_text())
    first, second = json.loads((synthetic_data["splits_dir"] / "train_2.json").read_text())["image_ids"]
    coco["annotations"] = [a for a in coco["annotations"] if a["image_id"] != first]
    one_empty = tmp_path / "one_empty.json"
    one_empty.write_text(json.dumps(coco))
    overrides = [*data_overrides, f"data.annotations={one_empty}", "task.train_on_empty_images=true",
                 "task.model.min_size=64", "task.model.max_size=96"]
    task = DetectionTask(_config(DETECTOR, overrides))
    assert task.train_ids == (first, second)
    dataset = task.train_dataset()
    empty = dataset[task.train_ids.index(first)]
    assert empty[1]["boxes"].shape == (0, 4) and empty[1]["masks"].shape[0] == 0
    torch.manual_seed(0)
    model = task.build_model().train()
    for batch in ([empty], [empty, dataset[task.train_ids.index(second)]]):
        losses = task.loss(model, task.collate(batch), torch.device("cpu"))
        assert all(torch.isfinite(value) for value in losses.values())
    # Only the classifier and the RPN's objectness learn from a page without a figure: no box or mask loss there.
    losses = task.loss(model, task.collate([empty]), torch.device("cpu"))
    assert float(losses["loss_mask"].detach()) == 0.0 and float(losses["loss_classifier"].detach()) > 0.0
