"""The pose task (paper, "Pose Estimation"): heatmap MSE on crops of the training figures, OKS mAP on val.

Validation follows mmpose's top-down COCO evaluation with ground-truth boxes, through
:class:`amateur_drawings.inference.PosePredictor` (the predictor ``eval success`` and ``animate`` use): one crop per
annotated figure of the val split, flip test (``task.flip_test``), argmax decoding, keypoints mapped back to the
image, the instance score the mean of its keypoint scores, and ``COCOeval(iouType="keypoints")`` with COCO's
per-keypoint sigmas.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torch.utils.data import Dataset, default_collate

from amateur_drawings.coco.schema import COCO_KEYPOINT_SIGMAS
from amateur_drawings.datasets.pose import DrawingsPoseDataset
from amateur_drawings.inference import PosePredictor
from amateur_drawings.inference.dataset import predict_dataset
from training.config import TrainConfig
from training.inference import model_backend
from training.models import build_pose_model, pose_loss, save_model_checkpoint
from training.tasks import annotated_image_ids, coco_ground_truth, coco_map, load_task_data
from training.trainer import TrainingError


class PoseTask:
    name = "pose"
    primary_metric = "keypoints_mAP"

    def __init__(self, config: TrainConfig):
        self.config = config
        self.section = config.task
        self.data = load_task_data(config.data)
        self.train_ids = annotated_image_ids(self.data.train, self.data.train_ids, "pose training split")
        if not self.train_ids:
            raise TrainingError(f"{config.data.annotations}: no training image has an annotation")
        self._ground_truth = None

    def _dataset(self, train: bool) -> DrawingsPoseDataset:
        model = self.section.model
        coco, ids = (self.data.train, self.train_ids) if train else (self.data.val, self.data.val_ids)
        return DrawingsPoseDataset(
            coco, self.data.images_dir, input_size=tuple(model.input_size_wh), heatmap_stride=model.heatmap_stride,
            sigma=self.section.sigma, train=train, flip_prob=self.section.flip_prob,
            photo_prob=self.section.photo_prob, image_ids=ids,
        )

    def build_model(self) -> nn.Module:
        return build_pose_model(self.section.model)

    def train_dataset(self) -> Dataset:
        return self._dataset(train=True)

    def collate(self, samples):
        return default_collate(samples)

    def loss(self, model: nn.Module, batch, device: torch.device) -> dict[str, torch.Tensor]:
        heatmaps = model(batch["image"].to(device))
        return {"loss_heatmap": pose_loss(heatmaps, batch["heatmaps"].to(device), batch["target_weight"].to(device))}

    def evaluate(self, model: nn.Module, device: torch.device) -> dict[str, float]:
        # The predictor eval success and animate use, on the model in memory, on the val figures' own boxes.
        predictor = PosePredictor(model_backend(model, self.section.model, device=device),
                                  flip_test=self.section.flip_test, batch_size=self.config.data.val_batch_size)
        results = predict_dataset(predictor, self.data.val, self.data.images_dir, self.data.val_ids)
        if self._ground_truth is None:
            self._ground_truth = coco_ground_truth(self.data.val, self.data.val_ids)
        metrics = coco_map(self._ground_truth, results, "keypoints", COCO_KEYPOINT_SIGMAS)
        return {"keypoints_mAP": metrics["mAP"], "keypoints_AP50": metrics["AP50"]}

    def export(self, path: Path, model: nn.Module, config_sha256: str) -> None:
        save_model_checkpoint(path, model, "pose", self.section.model, config_sha256)
