"""Model builders: 2-class Mask R-CNN with a really frozen trunk, SimpleBaseline pose model, its loss and flip test."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pydantic
import pytest
import torch
import torchvision
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor
from torchvision.models.detection.mask_rcnn import MaskRCNNPredictor
from torchvision.ops import FrozenBatchNorm2d

from amateur_drawings.coco.schema import flip_index
from amateur_drawings.config import ConfigError, validate
from amateur_drawings.synth import SynthConfig, generate_sample
from training.models import (
    DetectorConfig,
    PoseConfig,
    build_detector,
    build_pose_model,
    load_model_from_checkpoint,
    pose_loss,
    save_model_checkpoint,
)
from training.models.detector import trunk_parameters
from training.weights import WeightsError, WeightsFile, file_sha256

TINY = {"backbone": "resnet18", "min_size": 128, "max_size": 160}


def _synthetic_batch(count: int = 1) -> tuple[list[torch.Tensor], list[dict]]:
    """Synthetic drawings as Mask R-CNN inputs and targets (boxes x0, y0, x1, y1; label 1; masks)."""
    config = SynthConfig.model_validate({"photo": {"image_long_side_px": 128}})
    images, targets = [], []
    for index in range(count):
        sample = generate_sample(index, 0, config)
        images.append(torch.from_numpy(sample.image.transpose(2, 0, 1).copy()).float() / 255)
        boxes = np.array([f.bbox_xywh for f in sample.figures], dtype=np.float32)
        boxes[:, 2:] += boxes[:, :2]
        targets.append({"boxes": torch.from_numpy(boxes), "labels": torch.ones(len(boxes), dtype=torch.int64),
                        "masks": torch.from_numpy(np.stack([f.mask for f in sample.figures]).astype(np.uint8))})
    return images, targets


def _coco_style_file(tmp_path: Path) -> Path:
    """A full detector state dict with COCO's 91-class predictors, as torchvision's file has."""
    donor = build_detector(DetectorConfig(**TINY, freeze_trunk=False))
    donor.roi_heads.box_predictor = FastRCNNPredictor(1024, 91)
    donor.roi_heads.mask_predictor = MaskRCNNPredictor(256, 256, 91)
    path = tmp_path / "maskrcnn_tiny_coco.pth"
    torch.save(donor.state_dict(), path)
    return path


def test_detector_has_two_class_predictors_and_trains_from_scratch():
    model = build_detector(DetectorConfig(**TINY, freeze_trunk=False))
    assert model.roi_heads.box_predictor.cls_score.out_features == 2
    assert model.roi_heads.box_predictor.bbox_pred.out_features == 8
    assert model.roi_heads.mask_predictor.mask_fcn_logits.out_channels == 2
    assert all(p.requires_grad for p in trunk_parameters(model))
    assert not any(isinstance(m, FrozenBatchNorm2d) for m in model.backbone.body.modules())
    losses = model(*_synthetic_batch())
    assert set(losses) == {"loss_classifier", "loss_box_reg", "loss_mask", "loss_objectness", "loss_rpn_box_reg"}
    assert all(torch.isfinite(v) for v in losses.values())


def test_frozen_trunk_does_not_move_in_a_train_step(tmp_path):
    path = _coco_style_file(tmp_path)
    file_state = torch.load(path, weights_only=True)
    config = DetectorConfig(**TINY, weights=WeightsFile(path=path, sha256=file_sha256(path)), freeze_trunk=True)
    model = build_detector(config)

    # Everything that fits came from the file; the 91-class predictors did not, and were replaced by 2-class ones.
    own = model.state_dict()
    for key in ("backbone.body.conv1.weight", "backbone.fpn.inner_blocks.0.0.weight", "rpn.head.conv.0.0.weight",
                "roi_heads.mask_predictor.conv5_mask.weight"):
        torch.testing.assert_close(own[key], file_state[key])
    assert own["roi_heads.box_predictor.cls_score.weight"].shape[0] == 2

    assert not any(p.requires_grad for p in trunk_parameters(model))
    norms = [m for m in model.backbone.body.modules() if "BatchNorm" in type(m).__name__]
    assert norms and all(isinstance(m, FrozenBatchNorm2d) for m in norms)

    before = {k: v.clone() for k, v in model.backbone.body.state_dict().items()}
    fpn_before = model.backbone.fpn.layer_blocks[0][0].weight.detach().clone()
    trainable = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.SGD(trainable, lr=0.02, momentum=0.9, weight_decay=1e-4)
    model.train()
    losses = model(*_synthetic_batch())
    total = sum(losses.values())
    assert torch.isfinite(total)
    optimizer.zero_grad()
    total.backward()
    optimizer.step()
    for key, value in model.backbone.body.state_dict().items():  # weights and BN statistics alike
        torch.testing.assert_close(value, before[key], rtol=0, atol=0, msg=key)
    assert not torch.equal(model.backbone.fpn.layer_blocks[0][0].weight, fpn_before)


def test_trunk_from_imagenet_weights(tmp_path):
    classifier = torchvision.models.resnet18(weights=None)
    path = tmp_path / "resnet18-f37072fd.pth"
    torch.save(classifier.state_dict(), path)
    model = build_detector(DetectorConfig(**TINY, backbone_weights=WeightsFile(path=path)))
    torch.testing.assert_close(model.backbone.body.layer4[1].conv2.weight, classifier.layer4[1].conv2.weight)
    assert not any(p.requires_grad for p in trunk_parameters(model))


def test_mobilenet_trunk_from_imagenet_weights(tmp_path):
    classifier = torchvision.models.mobilenet_v3_large(weights=None)
    path = tmp_path / "mobilenet_v3_large-8738ca79.pth"
    torch.save(classifier.state_dict(), path)
    config = DetectorConfig(backbone="mobilenet_v3_large", min_size=128, max_size=160,
                            backbone_weights=WeightsFile(path=path))
    model = build_detector(config).eval()
    torch.testing.assert_close(model.backbone.body["16"][0].weight, classifier.features[16][0].weight)
    out = model([torch.rand(3, 96, 128)])[0]
    assert out["masks"].shape[1:] == (1, 96, 128)


def test_wrong_weights_file_lists_the_keys(tmp_path):
    path = tmp_path / "pose_weights.pth"
    torch.save(build_pose_model(PoseConfig(backbone="resnet18", input_size_wh=(64, 96))).state_dict(), path)
    with pytest.raises(WeightsError) as error:
        build_detector(DetectorConfig(**TINY, weights=WeightsFile(path=path)))
    message = str(error.value)
    assert str(path) in message and "missing keys" in message and "unexpected keys" in message
    assert "backbone.conv1.weight" in message  # a pose key the detector does not have


def test_frozen_trunk_without_weights_is_a_config_error():
    with pytest.raises(pydantic.ValidationError, match="freeze_trunk: false"):
        DetectorConfig(backbone="resnet18")
    with pytest.raises(ConfigError, match="freeze_trunk: false"):
        validate({"backbone": "resnet18", "freeze_trunk": True}, DetectorConfig, source="configs/_base_/models/x.yaml")
    DetectorConfig(backbone="resnet18", freeze_trunk=False)  # from scratch, trunk trained: fine


def test_pose_config_rejects_inconsistent_geometry():
    with pytest.raises(pydantic.ValidationError, match="heatmap_stride"):
        PoseConfig(heatmap_stride=8)
    with pytest.raises(pydantic.ValidationError, match="multiples of 32"):
        PoseConfig(input_size_wh=(100, 256))


@pytest.mark.parametrize("backbone", ["resnet18", "resnet34"])
def test_pose_forward_shapes(backbone):
    model = build_pose_model(PoseConfig(backbone=backbone, input_size_wh=(64, 96)))
    assert model(torch.randn(2, 3, 96, 64)).shape == (2, 17, 24, 16)


def test_pose_trunk_from_imagenet_weights(tmp_path):
    classifier = torchvision.models.resnet18(weights=None)
    path = tmp_path / "resnet18-f37072fd.pth"
    torch.save(classifier.state_dict(), path)
    model = build_pose_model(PoseConfig(backbone="resnet18", backbone_weights=WeightsFile(path=path)))
    torch.testing.assert_close(model.backbone.layer1[0].conv1.weight, classifier.layer1[0].conv1.weight)


def test_pose_loss_is_half_mean_weighted_squared_error():
    heatmaps = torch.rand(2, 17, 6, 4, requires_grad=True)
    target = torch.rand(2, 17, 6, 4)
    weight = torch.ones(2, 17)
    weight[0, 3] = 0.0
    loss = pose_loss(heatmaps, target, weight)
    expected = 0.5 * (((heatmaps - target) * weight[:, :, None, None]) ** 2).mean()
    torch.testing.assert_close(loss, expected)
    torch.testing.assert_close(pose_loss(heatmaps, target, weight[:, :, None]), expected)
    loss.backward()
    assert torch.all(heatmaps.grad[0, 3] == 0) and torch.any(heatmaps.grad[1, 3] != 0)
    assert pose_loss(target, target, weight).item() == 0.0


def _pose_model_with_positive_maps():
    """A random pose model whose maps vary far above float32 resolution and all have a positive maximum."""
    torch.manual_seed(0)
    model = build_pose_model(PoseConfig(backbone="resnet18", input_size_wh=(64, 96))).eval()
    with torch.no_grad():
        for module in [*model.deconv, model.final]:
            if isinstance(module, (torch.nn.ConvTranspose2d, torch.nn.Conv2d)):
                torch.nn.init.normal_(module.weight, std=0.05)  # SimpleBaseline's 0.001 gives near-flat maps: ties
        # Shift each map so that its maximum is positive (a map whose maximum is <= 0 decodes to (0, 0)).
        lowest_max = model(torch.randn(4, 3, 96, 64)).amax(dim=(2, 3)).min()
        model.final.bias.fill_(float(-lowest_max) + 1.0)
    return model.train()


def _predictor(model):
    """The pose predictor on ``model`` (the one flip test and decoding of eval, animate and training validation)."""
    from amateur_drawings.inference import PosePredictor
    from training.inference import model_backend

    return PosePredictor(model_backend(model, PoseConfig(backbone="resnet18", input_size_wh=(64, 96))))


def _keypoints(predictor, crops: torch.Tensor) -> np.ndarray:
    """``(B, 17, 2)`` crop coordinates of a batch of normalised crops (identity affines: crop = image)."""
    identity = np.tile(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), (len(crops), 1, 1))
    return predictor.decode(predictor.heatmaps(crops.numpy()), identity)[..., :2]


def test_flip_test_on_a_symmetric_input_mirrors_left_and_right():
    predictor = _predictor(_pose_model_with_positive_maps())
    assert predictor.flip_test  # the exported metadata's default
    half = torch.randn(1, 3, 96, 32)
    image = torch.cat([half, torch.flip(half, dims=[3])], dim=3)  # mirror-symmetric, 64 wide
    coords = _keypoints(predictor, image)
    assert coords.shape == (1, 17, 2)
    order = flip_index()
    paired = [k for k in range(17) if order[k] != k]  # the nose's own map is symmetric: its argmax is a tie
    np.testing.assert_allclose(coords[0, order, 0][paired], 63 - coords[0, paired, 0], atol=1e-5)
    np.testing.assert_allclose(coords[0, order, 1][paired], coords[0, paired, 1], atol=1e-5)
    heatmaps = predictor.heatmaps(image.numpy())
    np.testing.assert_allclose(heatmaps, heatmaps[:, order, :, ::-1], rtol=1e-5, atol=1e-6)


def test_flip_test_predictions_mirror_with_the_input():
    model = _pose_model_with_positive_maps()
    predictor = _predictor(model)
    image = torch.randn(2, 3, 96, 64)
    coords, mirrored = _keypoints(predictor, image), _keypoints(predictor, torch.flip(image, dims=[3]))
    order = flip_index()
    np.testing.assert_allclose(mirrored[:, order, 0], 63 - coords[:, :, 0], atol=1e-5)
    np.testing.assert_allclose(mirrored[:, order, 1], coords[:, :, 1], atol=1e-5)
    predictor.flip_test = False
    assert _keypoints(predictor, image).shape == coords.shape


def test_checkpoint_round_trip(tmp_path):
    config = PoseConfig(backbone="resnet18", input_size_wh=(64, 96))
    model = build_pose_model(config).eval()
    path = save_model_checkpoint(tmp_path / "model.pt", model, "pose", config, "abc123", step=7)
    task, loaded, loaded_config = load_model_from_checkpoint(path)
    assert task == "pose" and loaded_config == config and not loaded.training
    image = torch.randn(1, 3, 96, 64)
    with torch.no_grad():
        torch.testing.assert_close(loaded(image), model(image))
    torch.save({"model_state": {}, "task": "pose"}, tmp_path / "bad.pt")
    with pytest.raises(WeightsError, match="missing keys"):
        load_model_from_checkpoint(tmp_path / "bad.pt")


@pytest.mark.parametrize("name", ["maskrcnn_r50_fpn_paper", "maskrcnn_r18_cpu", "maskrcnn_r18_narrow_cpu",
                                  "maskrcnn_r18w16_cpu", "pose_r50_paper", "pose_r18_cpu", "pose_r18w32_cpu"])
def test_model_configs_validate(name):
    from amateur_drawings.config import load_config

    root = Path(__file__).resolve().parents[2] / "configs" / "_base_" / "models"
    model_cls = DetectorConfig if name.startswith("maskrcnn") else PoseConfig
    config = load_config(root / f"{name}.yaml", model_cls).model
    if name.endswith("_paper"):
        assert config.backbone == "resnet50"
    else:
        assert config.backbone == "resnet18" and (model_cls is PoseConfig or not config.freeze_trunk)


def test_detector_sampling_counts_come_from_the_config():
    from training.models.detector import DetectorConfig, build_detector

    model = build_detector(DetectorConfig(backbone="resnet18", freeze_trunk=False, min_size=64, max_size=96,
                                          box_batch_size_per_image=16, rpn_post_nms_top_n_train=64,
                                          rpn_batch_size_per_image=32))
    assert model.roi_heads.fg_bg_sampler.batch_size_per_image == 16
    assert model.rpn.fg_bg_sampler.batch_size_per_image == 32
    assert model.rpn._post_nms_top_n["training"] == 64


def test_default_detector_has_torchvision_maskrcnn_keys_and_shapes():
    reference = torchvision.models.detection.maskrcnn_resnet50_fpn(weights=None, weights_backbone=None).state_dict()
    own = build_detector(DetectorConfig(freeze_trunk=False)).state_dict()
    assert set(own) == set(reference)
    assert all(own[k].shape == v.shape for k, v in reference.items() if not k.startswith(CLASS_SPECIFIC))


CLASS_SPECIFIC = ("roi_heads.box_predictor.", "roi_heads.mask_predictor.mask_fcn_logits.")


def test_slim_detector_trains_and_is_small():
    from training.models.trunks import resnet_trunk

    config = DetectorConfig(backbone="resnet18", trunk_width=16, freeze_trunk=False, min_size=64, max_size=96,
                            fpn_channels=32, box_head_dim=64, mask_head_channels=32, mask_head_layers=2,
                            box_batch_size_per_image=16)
    model = build_detector(config)
    assert sum(p.numel() for p in model.parameters()) < 1.5e6
    assert model.backbone.body.layer4[-1].conv2.out_channels == 128 and model.backbone.out_channels == 32
    assert model.roi_heads.box_predictor.cls_score.in_features == 64
    assert len(model.roi_heads.mask_head) == 2
    images, targets = _synthetic_batch(2)
    losses = model(images, targets)
    sum(losses.values()).backward()
    assert all(torch.isfinite(v) for v in losses.values())
    assert sum(p.numel() for p in resnet_trunk("resnet18").parameters()) == sum(
        p.numel() for p in torchvision.models.resnet18().parameters())


def test_narrow_trunks_reject_weights_files(tmp_path):
    weights = WeightsFile(path=tmp_path / "w.pth", sha256="abcd1234")
    with pytest.raises(pydantic.ValidationError, match="trunk_width"):
        DetectorConfig(backbone="resnet18", trunk_width=32, backbone_weights=weights, freeze_trunk=False)
    with pytest.raises(pydantic.ValidationError, match="head widths"):
        DetectorConfig(backbone="resnet18", fpn_channels=64, weights=weights)
    with pytest.raises(pydantic.ValidationError, match="trunk_width"):
        PoseConfig(backbone="resnet18", trunk_width=32, backbone_weights=weights)


def test_narrow_pose_model_forward_shapes():
    model = build_pose_model(PoseConfig(backbone="resnet18", trunk_width=16, input_size_wh=(64, 96),
                                        deconv_channels=32))
    assert model(torch.zeros(2, 3, 96, 64)).shape == (2, 17, 24, 16)
    assert sum(p.numel() for p in model.parameters()) < 1e6


def test_train_configs_take_their_model_from_one_fragment_and_sizes_live_only_there():
    """mmdetection's way: a model is defined once under configs/_base_/models/ and every train config names it (a
    `_base_` at task.model), so no config copies another's model settings, and the input size (min_size, max_size)
    is set in one place."""
    import yaml

    configs = Path(__file__).resolve().parents[2] / "configs"
    train_configs = sorted((configs / "train").glob("*.yaml"))
    assert len(train_configs) >= 5  # a moved folder must not leave nothing to check
    for path in train_configs:
        model = yaml.safe_load(path.read_text())["task"]["model"]
        assert (path.parent / model["_base_"]).resolve().parent == (configs / "_base_" / "models").resolve(), path

    def keys(tree):
        if isinstance(tree, dict):
            for key, value in tree.items():
                yield key
                yield from keys(value)

    sized = [str(path.relative_to(configs)) for path in sorted(configs.rglob("*.yaml"))
             if {"min_size", "max_size"} & set(keys(yaml.safe_load(path.read_text())))]
    assert sized and all(name.startswith("_base_/models/") for name in sized), sized
