"""The figure detector: torchvision Mask R-CNN + FPN with a 2-class head (paper, "Figure Detection").

The paper fine-tunes a COCO-pretrained Mask R-CNN R50-FPN whose backbone is frozen, with one class, *human figure*.
Here, as in mmdetection when the class count changes, every pretrained weight whose shape still fits is kept and
only the class-specific layers start fresh: the box classifier and regressor (``roi_heads.box_predictor``) and the
mask logits (``roi_heads.mask_predictor.mask_fcn_logits``); the mask head's upsampling conv is kept.

Freezing (``freeze_trunk``): the trunk (the ResNet or MobileNet body under the FPN) gets ``requires_grad=False`` and
:class:`torchvision.ops.FrozenBatchNorm2d`, so neither its weights nor its BN statistics move; the FPN, RPN and
RoI heads train. With ``freeze_trunk: false`` the whole trunk trains with ordinary ``nn.BatchNorm2d`` (statistics
updated in train mode). A trunk frozen at random initialisation is useless (and, with frozen unit BN statistics,
gives non-finite losses), so ``freeze_trunk`` needs ``weights`` or ``backbone_weights``.

Lighter trunks (``resnet18``, ``mobilenet_v3_large``) exist for CPU-scale runs; only ``resnet50`` has a published
COCO Mask R-CNN, so for the others ``weights`` is one of this toolkit's own detectors of that trunk.
"""

from __future__ import annotations

from functools import partial
from typing import Literal

import torch
from pydantic import Field, model_validator
from torch import nn
from torchvision.models.detection import MaskRCNN
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import _resnet_fpn_extractor, mobilenet_backbone
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.ops import FeaturePyramidNetwork, FrozenBatchNorm2d

from amateur_drawings.coco.schema import CATEGORY_NAME
from amateur_drawings.config import StrictModel
from training.models.trunks import DEFAULT_WIDTH, resnet_trunk
from training.weights import WeightsFile, apply_state_dict, load_state_dict

#: Index 0 is the background, as in every torchvision detector.
CLASS_NAMES: tuple[str, ...] = ("background", CATEGORY_NAME)
NUM_CLASSES = len(CLASS_NAMES)

#: Keys that depend on the number of classes; they start fresh when the file's class count differs.
CLASS_SPECIFIC_PREFIXES = ("roi_heads.box_predictor.", "roi_heads.mask_predictor.mask_fcn_logits.")


class DetectorConfig(StrictModel):
    """Architecture and initial weights of the detector. Defaults are the paper's (they need ``weights``)."""

    backbone: Literal["resnet50", "resnet18", "mobilenet_v3_large"] = "resnet50"
    #: A full Mask R-CNN state dict (torchvision ``maskrcnn_resnet50_fpn`` format, COCO's 91 classes or our 2).
    weights: WeightsFile | None = None
    #: An ImageNet trunk state dict (torchvision ``resnet50`` / ``mobilenet_v3_large`` format); unused with ``weights``.
    backbone_weights: WeightsFile | None = None
    #: Paper: backbone frozen (weights and BN statistics); FPN, RPN and heads train.
    freeze_trunk: bool = True
    min_size: int = 800
    max_size: int = 1333
    box_score_threshold: float = 0.05
    box_detections_per_img: int = 100
    #: Sampling and proposal counts (torchvision's and mmdetection's defaults). CPU-scale configs lower them: the
    #: box head on 512 sampled RoIs per image dominates a CPU training step.
    rpn_pre_nms_top_n_train: int = Field(2000, ge=1)
    rpn_post_nms_top_n_train: int = Field(2000, ge=1)
    rpn_pre_nms_top_n_test: int = Field(1000, ge=1)
    rpn_post_nms_top_n_test: int = Field(1000, ge=1)
    rpn_batch_size_per_image: int = Field(256, ge=1)
    box_batch_size_per_image: int = Field(512, ge=1)
    #: ResNet stage width (torchvision: 64; 32 halves every stage, about a quarter of the compute). Only 64 fits
    #: published weights; CPU-scale configs from scratch use less. Not used by mobilenet_v3_large.
    trunk_width: int = Field(DEFAULT_WIDTH, ge=8)
    #: Head widths (torchvision's defaults: FPN 256 channels, box head MLP 1024, mask head 4 convs of 256). CPU-scale
    #: configs from scratch narrow them: at 256 channels the mask head on the positive RoIs dominates a CPU step,
    #: and the 12.5M-weight box MLP dominates the checkpoint. Other widths cannot load COCO ``weights``.
    fpn_channels: int = Field(256, ge=8)
    box_head_dim: int = Field(1024, ge=8)
    mask_head_channels: int = Field(256, ge=8)
    mask_head_layers: int = Field(4, ge=1)

    @model_validator(mode="after")
    def _frozen_needs_weights(self) -> "DetectorConfig":
        if self.freeze_trunk and self.weights is None and self.backbone_weights is None:
            raise ValueError(
                "freeze_trunk: true keeps the trunk at its initial weights, but neither weights nor "
                "backbone_weights is set (a randomly initialised frozen trunk gives non-finite losses); "
                "set freeze_trunk: false for a from-scratch config, or give a weights file"
            )
        default_heads = (self.fpn_channels, self.box_head_dim, self.mask_head_channels, self.mask_head_layers) == (
            256, 1024, 256, 4)
        if self.trunk_width != DEFAULT_WIDTH and (self.weights is not None or self.backbone_weights is not None):
            raise ValueError(f"trunk_width {self.trunk_width}: no weights file fits a trunk of width other than "
                             f"{DEFAULT_WIDTH}; drop weights / backbone_weights (train from scratch)")
        if self.weights is not None and not default_heads:
            raise ValueError(
                "weights is a full Mask R-CNN state dict, which fits only the default head widths (fpn_channels 256, "
                "box_head_dim 1024, mask_head_channels 256, mask_head_layers 4); use backbone_weights instead"
            )
        if self.min_size > self.max_size:
            raise ValueError(f"min_size {self.min_size} is larger than max_size {self.max_size}")
        return self


def _trunk(config: DetectorConfig) -> nn.Module:
    trunk_and_fpn = _trunk_256(config)
    if config.fpn_channels != trunk_and_fpn.out_channels:
        fpn = trunk_and_fpn.fpn
        in_channels = [block[0].in_channels for block in fpn.inner_blocks]
        trunk_and_fpn.fpn = FeaturePyramidNetwork(in_channels, config.fpn_channels, extra_blocks=fpn.extra_blocks)
        trunk_and_fpn.out_channels = config.fpn_channels
    return trunk_and_fpn


def _trunk_256(config: DetectorConfig) -> nn.Module:
    norm_layer = FrozenBatchNorm2d if config.freeze_trunk else nn.BatchNorm2d
    if config.backbone == "mobilenet_v3_large":
        # MobileNetV3-Large has 6 stages (torchvision's count); trainable_layers=6 trains all of them.
        mobilenet_norm = FrozenBatchNorm2d if config.freeze_trunk else partial(nn.BatchNorm2d, eps=0.001, momentum=0.01)
        return mobilenet_backbone(
            backbone_name="mobilenet_v3_large", weights=None, fpn=True, norm_layer=mobilenet_norm,
            trainable_layers=0 if config.freeze_trunk else 6,
        )
    # torchvision's resnet_fpn_backbone, with the trunk's width a parameter.
    trunk = resnet_trunk(config.backbone, config.trunk_width, norm_layer=norm_layer)
    return _resnet_fpn_extractor(trunk, trainable_layers=0 if config.freeze_trunk else 5)


def _trunk_state_from_imagenet(config: DetectorConfig, state: dict) -> dict:
    """An ImageNet classifier's state dict keyed as ``backbone.body`` expects (classifier keys dropped)."""
    if config.backbone == "mobilenet_v3_large":
        return {k[len("features."):]: v for k, v in state.items() if k.startswith("features.")}
    return {k: v for k, v in state.items() if not k.startswith("fc.")}


def build_detector(config: DetectorConfig, *, load_weights: bool = True) -> MaskRCNN:
    """A 2-class (background, *human figure*) Mask R-CNN, in train mode, initialised from the config's files.

    ``load_weights=False`` skips reading weight files (the caller loads a checkpoint over the result; the
    freezing is the same).
    """
    trunk_and_fpn = _trunk(config)
    extra = {}
    if config.backbone == "mobilenet_v3_large":
        # Two FPN levels plus the pool level, as torchvision's fasterrcnn_mobilenet_v3_large_fpn.
        extra["rpn_anchor_generator"] = AnchorGenerator(((32, 64, 128, 256, 512),) * 3, ((0.5, 1.0, 2.0),) * 3)
    channels, resolution = config.fpn_channels, 7  # MultiScaleRoIAlign's box output size in torchvision
    mask_channels = config.mask_head_channels
    model = MaskRCNN(
        trunk_and_fpn,
        num_classes=None,
        # The class-specific layers are the 2-class (background, human figure) predictors given here.
        box_head=TwoMLPHead(channels * resolution**2, config.box_head_dim),
        box_predictor=FastRCNNPredictor(config.box_head_dim, NUM_CLASSES),
        mask_head=MaskRCNNHeads(channels, (mask_channels,) * config.mask_head_layers, 1),
        mask_predictor=MaskRCNNPredictor(mask_channels, mask_channels, NUM_CLASSES),
        min_size=config.min_size,
        max_size=config.max_size,
        box_score_thresh=config.box_score_threshold,
        box_detections_per_img=config.box_detections_per_img,
        rpn_pre_nms_top_n_train=config.rpn_pre_nms_top_n_train,
        rpn_post_nms_top_n_train=config.rpn_post_nms_top_n_train,
        rpn_pre_nms_top_n_test=config.rpn_pre_nms_top_n_test,
        rpn_post_nms_top_n_test=config.rpn_post_nms_top_n_test,
        rpn_batch_size_per_image=config.rpn_batch_size_per_image,
        box_batch_size_per_image=config.box_batch_size_per_image,
        **extra,
    )

    if load_weights and config.weights is not None:
        what = f"detector weights ({config.backbone})"
        state = load_state_dict(config.weights, what=what)
        own = model.state_dict()
        # COCO's 91-class predictor does not fit: drop it (mmdetection skips shape-mismatched keys the same way).
        state = {
            k: v for k, v in state.items()
            if not (k.startswith(CLASS_SPECIFIC_PREFIXES) and k in own and own[k].shape != v.shape)
        }
        class_specific = [k for k in own if k.startswith(CLASS_SPECIFIC_PREFIXES) and k not in state]
        apply_state_dict(model, state, what=f"{what} from {config.weights.path}", allow_missing=class_specific)
    elif load_weights and config.backbone_weights is not None:
        what = f"detector trunk weights ({config.backbone})"
        state = _trunk_state_from_imagenet(config, load_state_dict(config.backbone_weights, what=what))
        apply_state_dict(model.backbone.body, state, what=f"{what} from {config.backbone_weights.path}")
    return model


def trunk_parameters(model: MaskRCNN) -> list[torch.nn.Parameter]:
    """The trunk's parameters (the body under the FPN), frozen or not."""
    return list(model.backbone.body.parameters())
