"""The detector task (paper, "Figure Detection"): Mask R-CNN losses on the training split, bbox and segm mAP on val.

Images without annotations are left out of training, as mmdetection's ``filter_empty_gt`` does. Validation runs
on the images at their own size (Mask R-CNN resizes inside and maps its boxes and masks back), so the predictions
are in the coordinates of the ground truth; masks are thresholded at 0.5 and RLE-encoded for ``COCOeval``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from pycocotools import mask as coco_mask
from torch import nn
from torch.utils.data import DataLoader, Dataset

from amateur_drawings.coco.schema import CATEGORY_ID
from amateur_drawings.datasets.detection import DrawingsDetectionDataset, collate_detection, detection_transforms
from training.config import TrainConfig
from training.models import build_detector, save_model_checkpoint
from training.tasks import annotated_image_ids, coco_ground_truth, coco_map, load_task_data
from training.trainer import TrainingError

_TARGET_KEYS = ("boxes", "labels", "masks")
MASK_THRESHOLD = 0.5


class DetectionTask:
    name = "detector"
    primary_metric = "bbox_mAP"

    def __init__(self, config: TrainConfig):
        self.config = config
        self.section = config.task
        self.data = load_task_data(config.data)
        self.train_ids = annotated_image_ids(self.data.train, self.data.train_ids, "detector training split")
        if not self.train_ids:
            raise TrainingError(f"{config.data.annotations}: no training image has an annotation")
        self._ground_truth = None

    def build_model(self) -> nn.Module:
        return build_detector(self.section.model)

    def train_dataset(self) -> Dataset:
        transforms = detection_transforms(True, self.section.min_size, self.section.max_size, self.section.flip_prob)
        return DrawingsDetectionDataset(self.data.train, self.data.images_dir, transforms, self.train_ids)

    def collate(self, samples):
        return collate_detection(samples)

    def loss(self, model: nn.Module, batch, device: torch.device) -> dict[str, torch.Tensor]:
        images, targets = batch
        images = [image.to(device) for image in images]
        targets = [{key: target[key].to(device) for key in _TARGET_KEYS} for target in targets]
        return model(images, targets)

    def evaluate(self, model: nn.Module, device: torch.device) -> dict[str, float]:
        dataset = DrawingsDetectionDataset(self.data.val, self.data.images_dir, detection_transforms(False),
                                           self.data.val_ids)
        loader = DataLoader(dataset, batch_size=self.config.data.val_batch_size, collate_fn=collate_detection,
                            num_workers=self.config.data.num_workers)
        boxes, segments = [], []
        for images, targets in loader:
            outputs = model([image.to(device) for image in images])
            for output, target in zip(outputs, targets):
                image_id = int(target["image_id"])
                xyxy = output["boxes"].cpu().numpy().astype(np.float64)
                scores = output["scores"].cpu().numpy().tolist()
                masks = (output["masks"][:, 0] > MASK_THRESHOLD).cpu().numpy().astype(np.uint8)
                rles = coco_mask.encode(np.asfortranarray(masks.transpose(1, 2, 0))) if len(masks) else []
                for box, score, rle in zip(xyxy, scores, rles):
                    xywh = [float(box[0]), float(box[1]), float(box[2] - box[0]), float(box[3] - box[1])]
                    common = {"image_id": image_id, "category_id": CATEGORY_ID, "score": float(score)}
                    boxes.append({**common, "bbox": xywh})
                    segments.append({**common, "segmentation": rle})
        if self._ground_truth is None:
            self._ground_truth = coco_ground_truth(self.data.val, self.data.val_ids)
        bbox = coco_map(self._ground_truth, boxes, "bbox")
        segm = coco_map(self._ground_truth, segments, "segm")
        return {"bbox_mAP": bbox["mAP"], "bbox_AP50": bbox["AP50"], "segm_mAP": segm["mAP"], "segm_AP50": segm["AP50"]}

    def export(self, path: Path, model: nn.Module, config_sha256: str) -> None:
        save_model_checkpoint(path, model, "detector", self.section.model, config_sha256)
