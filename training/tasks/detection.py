"""The detector task (paper, "Figure Detection"): Mask R-CNN losses on the training split, bbox and segm mAP on val.

Images without annotations are left out of training, as mmdetection's ``filter_empty_gt`` does, unless
``task.train_on_empty_images`` keeps them as negatives (the generator's blank and scenery pages). Validation runs
the model through :class:`amateur_drawings.inference.DetectorPredictor` (the predictor ``eval success`` and
``animate`` use: a photo above 1,000 px is detected on a resized copy), so the predictions are in the coordinates
of the ground truth; masks at the model's mask threshold, RLE-encoded for ``COCOeval``.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn
from torch.utils.data import Dataset

from amateur_drawings.datasets.detection import DrawingsDetectionDataset, collate_detection, detection_transforms
from amateur_drawings.inference import DetectorPredictor
from amateur_drawings.inference.dataset import predict_dataset
from training.config import TrainConfig
from training.inference import model_backend
from training.models import build_detector, save_model_checkpoint
from training.tasks import annotated_image_ids, coco_ground_truth, coco_map, load_task_data
from training.trainer import TrainingError

_TARGET_KEYS = ("boxes", "labels", "masks")


class DetectionTask:
    name = "detector"
    primary_metric = "bbox_mAP"

    def __init__(self, config: TrainConfig):
        self.config = config
        self.section = config.task
        self.data = load_task_data(config.data)
        if self.section.train_on_empty_images:
            self.train_ids = tuple(self.data.train_ids)
            annotated = [i for i in self.train_ids if len(self.data.train.annotation_rows(i))]
        else:
            self.train_ids = annotated = annotated_image_ids(self.data.train, self.data.train_ids,
                                                             "detector training split")
        if not annotated:
            raise TrainingError(f"{config.data.annotations}: no training image has an annotation")
        self._ground_truth = None

    def build_model(self) -> nn.Module:
        return build_detector(self.section.model)

    def train_dataset(self) -> Dataset:
        model = self.section.model  # resized once to the model's own scale
        transforms = detection_transforms(True, model.min_size, model.max_size, self.section.flip_prob)
        return DrawingsDetectionDataset(self.data.train, self.data.images_dir, transforms, self.train_ids)

    def collate(self, samples):
        return collate_detection(samples)

    def loss(self, model: nn.Module, batch, device: torch.device) -> dict[str, torch.Tensor]:
        images, targets = batch
        images = [image.to(device) for image in images]
        targets = [{key: target[key].to(device) for key in _TARGET_KEYS} for target in targets]
        return model(images, targets)

    def evaluate(self, model: nn.Module, device: torch.device) -> dict[str, float]:
        # The predictor eval success and animate use, on the model in memory (its export's metadata).
        predictor = DetectorPredictor(model_backend(model, self.section.model, device=device))
        segments = predict_dataset(predictor, self.data.val, self.data.images_dir, self.data.val_ids)
        boxes = [{k: v for k, v in record.items() if k != "segmentation"} for record in segments]
        if self._ground_truth is None:
            self._ground_truth = coco_ground_truth(self.data.val, self.data.val_ids)
        bbox = coco_map(self._ground_truth, boxes, "bbox")
        segm = coco_map(self._ground_truth, segments, "segm")
        return {"bbox_mAP": bbox["mAP"], "bbox_AP50": bbox["AP50"], "segm_mAP": segm["mAP"], "segm_AP50": segm["AP50"]}

    def export(self, path: Path, model: nn.Module, config_sha256: str) -> None:
        save_model_checkpoint(path, model, "detector", self.section.model, config_sha256)
