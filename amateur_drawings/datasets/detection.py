"""Detection samples for Mask R-CNN (paper, Figure Detection): image, boxes, masks, labels and keypoints per image.

Built on ``torchvision.transforms.v2``: the target holds ``tv_tensors`` so one ``transforms(image, target)`` call
moves the image, boxes, masks and keypoints together. Keypoints travel as ``tv_tensors.KeyPoints`` ``(N, 17, 2)``
with their visibility beside them (``keypoints_visibility``, ``(N, 17)``) and are merged into the ``(N, 17, 3)``
float tensor of torchvision's keypoint R-CNN after the transforms.

A mirror must also swap left and right keypoints (COCO's ``left_wrist`` is the figure's left, at the image's right,
before and after a flip). ``v2.RandomHorizontalFlip`` mirrors the coordinates without swapping, so the dataset
refuses it; use :class:`RandomHorizontalFlip` from this module, which does both.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Sequence

import cv2
import numpy as np
import torch
from pycocotools import mask as coco_mask
from torchvision import tv_tensors
from torchvision.transforms import v2

from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.coco.masks import polygons_to_rles
from amateur_drawings.coco.schema import NUM_KEYPOINTS, flip_index
from amateur_drawings.datasets import load_dataset_image
from amateur_drawings.errors import AnnotationError

_FLIP_INDEX = flip_index()


def _masks(dataset: CocoDataset, rows: np.ndarray, height: int, width: int) -> np.ndarray:
    """``(N, H, W)`` uint8 masks of annotation ``rows``, decoded in one pycocotools call (same rule as
    ``Annotation.mask``). Annotations without a segmentation give an all-zero mask."""
    table = dataset.annotations
    rles, positions = [], []
    for position, row in enumerate(rows):
        row = int(row)
        rle = table.rles.get(row)
        if rle is not None:
            if [int(v) for v in rle["size"]] != [height, width]:
                raise AnnotationError(
                    f"{dataset.source}: annotation id {int(table.ids[row])}: segmentation.size {rle['size']} "
                    f"differs from its image's [height, width] [{height}, {width}]"
                )
            if isinstance(rle["counts"], list):
                rle = coco_mask.frPyObjects(rle, height, width)
        else:
            polygon_rles = polygons_to_rles(table.polygons(row), height, width)
            if not polygon_rles:
                continue
            rle = coco_mask.merge(polygon_rles)
        rles.append(rle)
        positions.append(position)
    masks = np.zeros((len(rows), height, width), dtype=np.uint8)
    if rles:
        # decode gives (H, W, n) in column-major order, so decoded.T is a free C-order (n, W, H) view; OpenCV's
        # transpose then writes each plane in place, about 8x faster than a numpy transposed copy.
        planes = coco_mask.decode(rles).T
        for plane, position in zip(planes, positions):
            cv2.transpose(plane, masks[position])
    return masks


class DrawingsDetectionDataset(torch.utils.data.Dataset):
    """``(image, target)`` per image, as torchvision's detection models and references take them.

    ``image`` is a ``tv_tensors.Image`` uint8 ``(3, H, W)``; ``target`` has ``boxes`` (``BoundingBoxes`` XYXY,
    ``canvas_size=(H, W)``, float32 ``(N, 4)``), ``masks`` (``Mask`` uint8 ``(N, H, W)``), ``labels`` (int64, all 1:
    the single class "human figure"), ``image_id`` (int), ``area`` and ``iscrowd`` ``(N,)``, and ``keypoints``
    float32 ``(N, 17, 3)`` (x, y, visibility; v = 0 where a keypoint is unlabelled, missing or left the canvas).
    Images without annotations give tensors with N = 0.

    ``transforms`` is called as ``transforms(image, target)`` before the keypoints are merged; see
    :func:`detection_transforms`.
    """

    def __init__(
        self,
        dataset: CocoDataset,
        images_dir: str | os.PathLike,
        transforms: Callable | None = None,
        image_ids: Sequence[int] | None = None,
    ):
        unsafe = _unsafe_flips(transforms)
        if unsafe:
            raise ValueError(
                f"transforms contain {unsafe}: it mirrors keypoints without swapping left and right; use "
                "amateur_drawings.datasets.detection.RandomHorizontalFlip instead"
            )
        self.dataset = dataset
        self.images_dir = Path(images_dir)
        self.transforms = transforms
        self.image_ids = dataset.image_ids if image_ids is None else [int(i) for i in image_ids]
        for image_id in self.image_ids:
            dataset.image_row(image_id)  # unknown ids fail here, not in a DataLoader worker

    def __len__(self) -> int:
        return len(self.image_ids)

    def __getitem__(self, index: int) -> tuple[tv_tensors.Image, dict[str, Any]]:
        image_id = self.image_ids[index]
        pixels = load_dataset_image(self.dataset, self.images_dir, image_id)
        height, width = pixels.shape[:2]
        image = tv_tensors.Image(torch.from_numpy(pixels).permute(2, 0, 1))  # a view, as v2.ToImage gives for PIL
        target = self.raw_target(image_id, height, width)
        if self.transforms is not None:
            image, target = self.transforms(image, target)
        return image, _merge_keypoints(target)

    def raw_target(self, image_id: int, height: int, width: int) -> dict[str, Any]:
        """The target before transforms, with keypoints still split into ``keypoints`` and ``keypoints_visibility``."""
        table = self.dataset.annotations
        rows = self.dataset.annotation_rows(image_id)
        boxes_xywh = table.bbox_xywh[rows]
        boxes_xyxy = np.concatenate([boxes_xywh[:, :2], boxes_xywh[:, :2] + boxes_xywh[:, 2:]], axis=1)
        keypoints = table.keypoints[rows]
        return {
            "boxes": tv_tensors.BoundingBoxes(
                torch.from_numpy(boxes_xyxy.astype(np.float32)), format=tv_tensors.BoundingBoxFormat.XYXY,
                canvas_size=(height, width),
            ),
            "masks": tv_tensors.Mask(torch.from_numpy(_masks(self.dataset, rows, height, width))),
            "labels": torch.ones(len(rows), dtype=torch.int64),
            "image_id": int(image_id),
            "area": torch.from_numpy(table.area[rows].astype(np.float32)),
            "iscrowd": torch.from_numpy(table.iscrowd[rows].astype(np.int64)),
            "keypoints": tv_tensors.KeyPoints(
                torch.from_numpy(keypoints[:, :, :2].astype(np.float32)).reshape(len(rows), NUM_KEYPOINTS, 2),
                canvas_size=(height, width),
            ),
            # Annotations without keypoints are stored as zeros: visibility 0.
            "keypoints_visibility": torch.from_numpy(keypoints[:, :, 2].astype(np.float32)),
        }


def _merge_keypoints(target: dict[str, Any]) -> dict[str, Any]:
    """``keypoints`` (N, 17, 2) + ``keypoints_visibility`` (N, 17) -> ``keypoints`` float32 (N, 17, 3)."""
    if "keypoints_visibility" not in target:
        return target
    target = dict(target)
    visibility = target.pop("keypoints_visibility").numpy()
    points = target["keypoints"]
    height, width = points.canvas_size if isinstance(points, tv_tensors.KeyPoints) else target["masks"].shape[-2:]
    # numpy rather than torch: a few hundred elements, where torch's per-operation overhead dominates.
    xy = points.as_subclass(torch.Tensor).numpy().reshape(len(visibility), NUM_KEYPOINTS, 2)
    outside = (xy[..., 0] < 0) | (xy[..., 0] >= width) | (xy[..., 1] < 0) | (xy[..., 1] >= height)
    labelled = (visibility > 0) & ~outside
    merged = np.zeros((len(visibility), NUM_KEYPOINTS, 3), dtype=np.float32)
    merged[..., :2] = np.where(labelled[..., None], xy, 0.0)  # COCO writes unlabelled keypoints as (0, 0, 0)
    merged[..., 2] = np.where(labelled, visibility, 0.0)
    target["keypoints"] = torch.from_numpy(merged)
    return target


class RandomHorizontalFlip(v2.Transform):
    """``v2.RandomHorizontalFlip`` that also swaps left/right keypoints (and their visibility) in target dicts.

    It looks for dicts holding ``keypoints`` ``(N, 17, 2)`` and ``keypoints_visibility`` ``(N, 17)``, the form
    :class:`DrawingsDetectionDataset` passes to its transforms.
    """

    def __init__(self, p: float = 0.5):
        super().__init__()
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"p must be in [0, 1], got {p}")
        self.p = p
        self._flip = v2.RandomHorizontalFlip(p=1.0)

    def forward(self, *inputs: Any) -> Any:
        sample = inputs if len(inputs) > 1 else inputs[0]
        if torch.rand(1).item() >= self.p:
            return sample
        return _swap_keypoint_pairs(self._flip(sample))


def _swap_keypoint_pairs(item: Any) -> Any:
    if isinstance(item, dict):
        item = {key: _swap_keypoint_pairs(value) for key, value in item.items()}
        if "keypoints" in item and "keypoints_visibility" in item:
            points = item["keypoints"]
            item["keypoints"] = tv_tensors.wrap(points[:, _FLIP_INDEX], like=points) if isinstance(
                points, tv_tensors.TVTensor) else points[:, _FLIP_INDEX]
            item["keypoints_visibility"] = item["keypoints_visibility"][:, _FLIP_INDEX]
        return item
    if isinstance(item, (tuple, list)):
        return type(item)(_swap_keypoint_pairs(value) for value in item)
    return item


def _unsafe_flips(transform: Any) -> str | None:
    """The name of a torchvision flip (which cannot swap keypoints) nested anywhere in ``transform``, or None."""
    if transform is None:
        return None
    if type(transform) in (v2.RandomHorizontalFlip, v2.RandomVerticalFlip):
        return f"v2.{type(transform).__name__}"
    for child in getattr(transform, "transforms", None) or ():
        found = _unsafe_flips(child)
        if found:
            return found
    return None


def detection_transforms(
    train: bool, min_size: int | None = None, max_size: int | None = None, flip_prob: float = 0.5
) -> v2.Compose:
    """torchvision's detection preset: optional resize of the shorter side to ``min_size`` (longer side at most
    ``max_size``), a keypoint-aware horizontal flip when ``train``, then float32 images in [0, 1].

    Mask R-CNN resizes again inside (``GeneralizedRCNNTransform``, 800/1333 by default); ``min_size`` here only
    saves the cost of moving full-size masks through the pipeline.
    """
    steps: list = []
    if min_size is not None:
        steps.append(v2.Resize(min_size, max_size=max_size, antialias=True))
    if train:
        steps.append(RandomHorizontalFlip(flip_prob))
    steps.append(v2.ToDtype(torch.float32, scale=True))  # images only; masks stay uint8
    return v2.Compose(steps)


def collate_detection(batch: Sequence[tuple[Any, dict]]) -> tuple[list, list]:
    """``(images, targets)`` lists, as torchvision's detection references collate (images differ in size)."""
    images = [image for image, _ in batch]
    targets = [target for _, target in batch]
    return images, targets
