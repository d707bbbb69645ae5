"""Task adapters: what the one trainer needs to know about the detector and the pose model.

A task (see :class:`training.trainer.Task`) builds its model, its training dataset from a split manifest, the loss
of one batch and the validation metrics, computed with pycocotools' ``COCOeval`` on the val split. This module holds
what both tasks share: reading the annotations and splits named by ``data``, and running ``COCOeval``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.errors import SplitError
from amateur_drawings.dataset_tools.splits import load_split
from training.config import DataConfig, TrainConfig

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class TaskData:
    """The training images (``train_ids`` of ``train``) and the validation images (``val_ids`` of ``val``)."""

    train: CocoDataset
    train_ids: tuple[int, ...]
    val: CocoDataset
    val_ids: tuple[int, ...]
    images_dir: Path


def train_split_path(data: DataConfig) -> Path:
    if data.train_split is not None:
        return Path(data.train_split)
    return Path(data.splits_dir) / f"train_{data.train_size}.json"  # type: ignore[arg-type]


def val_split_path(data: DataConfig) -> Path:
    return Path(data.val_split) if data.val_split is not None else Path(data.splits_dir) / "val.json"  # type: ignore[arg-type]


def load_task_data(data: DataConfig) -> TaskData:
    """Read the annotation file(s) and the two split manifests; unknown image ids are a :class:`SplitError`."""
    train = load_coco(data.annotations)
    val = train if data.val_annotations in (None, data.annotations) else load_coco(data.val_annotations)
    train_path = train_split_path(data)
    if data.train_split is None and not train_path.is_file():
        known = sorted(p.stem for p in Path(data.splits_dir).glob("train_*.json")) if data.splits_dir else []
        raise SplitError(
            f"{train_path}: no split of data.train_size {data.train_size} (splits there: {', '.join(known) or 'none'}); "
            "write them with `amateur-drawings data split`"
        )
    train_split = load_split(train_path, train.image_ids)
    val_split = load_split(val_split_path(data), val.image_ids)
    overlap = set(train_split.image_ids) & set(val_split.image_ids)
    if overlap:
        logger.warning("%d image(s) are in both the training and the validation split, e.g. %s",
                       len(overlap), sorted(overlap)[:5])
    return TaskData(train, train_split.image_ids, val, val_split.image_ids, Path(data.images_dir))


def annotated_image_ids(dataset: CocoDataset, image_ids: Sequence[int], what: str) -> tuple[int, ...]:
    """The ids of ``image_ids`` with at least one non-crowd annotation; the others are skipped with a count logged."""
    kept = tuple(i for i in image_ids if (~dataset.annotations.iscrowd[dataset.annotation_rows(i)]).any())
    if len(kept) < len(image_ids):
        logger.warning("%s: skipped %d of %d image(s) without annotations", what, len(image_ids) - len(kept),
                       len(image_ids))
    return kept


def coco_ground_truth(dataset: CocoDataset, image_ids: Sequence[int]):
    """A pycocotools ``COCO`` index of ``image_ids`` and their annotations (:func:`amateur_drawings.coco.evaluation.ground_truth_index`)."""
    from amateur_drawings.coco.evaluation import ground_truth_index

    return ground_truth_index(dataset, image_ids)


def coco_map(ground_truth, results: list[dict], iou_type: str, keypoint_sigmas: Sequence[float] | None = None) -> dict:
    """``COCOeval`` of ``results``: ``{"mAP": AP@[.5:.95], "AP50": ..., "AP75": ..., "AR": ...}`` (0 when nothing
    was found); the runner is :func:`amateur_drawings.coco.evaluation.cocoeval_metrics`, the one ``amateur-drawings eval map`` uses."""
    from amateur_drawings.coco.evaluation import cocoeval_metrics

    return cocoeval_metrics(ground_truth, results, iou_type, keypoint_sigmas)


def build_task(config: TrainConfig):
    """The task adapter of ``config.task`` (``DetectionTask`` or ``PoseTask``)."""
    if config.task.name == "detector":
        from training.tasks.detection import DetectionTask

        return DetectionTask(config)
    from training.tasks.pose import PoseTask

    return PoseTask(config)


__all__ = ["TaskData", "annotated_image_ids", "build_task", "coco_ground_truth", "coco_map", "load_task_data"]
