"""The pose task (paper, "Pose Estimation"): heatmap MSE on crops of the training figures, OKS mAP on val.

Validation follows mmpose's top-down COCO evaluation with ground-truth boxes: one crop per annotated figure of the
val split, flip test (``task.flip_test``), argmax decoding, keypoints mapped back to the image, the instance score
the mean of its keypoint scores, and ``COCOeval(iouType="keypoints")`` with COCO's per-keypoint sigmas.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, default_collate

from amateur_drawings.coco.schema import CATEGORY_ID, COCO_KEYPOINT_SIGMAS
from amateur_drawings.datasets.heatmaps import crop_to_image
from amateur_drawings.datasets.pose import DrawingsPoseDataset
from training.config import TrainConfig
from training.models import build_pose_model, pose_loss, predict_keypoints, save_model_checkpoint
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
            sigma=self.section.sigma, train=train, flip_prob=self.section.flip_prob, image_ids=ids,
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
        loader = DataLoader(self._dataset(train=False), batch_size=self.config.data.val_batch_size,
                            num_workers=self.config.data.num_workers)
        results = []
        for batch in loader:
            coords, scores = predict_keypoints(model, batch["image"].to(device), flip_test=self.section.flip_test)
            for crop_xy, score, affine, image_id in zip(coords, scores, batch["affine"].numpy(), batch["image_id"]):
                keypoints = np.concatenate([crop_to_image(crop_xy, affine), score[:, None]], axis=1)
                results.append({"image_id": int(image_id), "category_id": CATEGORY_ID,
                                "keypoints": keypoints.reshape(-1).astype(float).tolist(),
                                "score": float(score.mean())})
        if self._ground_truth is None:
            self._ground_truth = coco_ground_truth(self.data.val, self.data.val_ids)
        metrics = coco_map(self._ground_truth, results, "keypoints", COCO_KEYPOINT_SIGMAS)
        return {"keypoints_mAP": metrics["mAP"], "keypoints_AP50": metrics["AP50"]}

    def export(self, path: Path, model: nn.Module, config_sha256: str) -> None:
        save_model_checkpoint(path, model, "pose", self.section.model, config_sha256)
