"""The export-time rewrites compute what the torch code they replace computes, and the exported graphs use them."""

from __future__ import annotations

import onnx
import pytest
import torch
from torch import nn
from torchvision.models.detection.roi_heads import paste_masks_in_image
from torchvision.ops import poolers

from training.onnx_rewrites import (
    PhaseConvTranspose,
    _merge_levels_by_gather,
    _paste_masks_separable,
    with_phase_deconvolutions,
)


def test_phase_convolutions_equal_the_transposed_convolution():
    torch.manual_seed(0)
    for bias in (False, True):
        deconv = nn.ConvTranspose2d(6, 5, 4, stride=2, padding=1, bias=bias)
        x = torch.randn(2, 6, 5, 7)
        torch.testing.assert_close(PhaseConvTranspose(deconv)(x), deconv(x), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="kernel 4, stride 2, padding 1"):
        PhaseConvTranspose(nn.ConvTranspose2d(6, 5, 3, stride=2, padding=1, output_padding=1))


def test_phase_rewrite_copies_the_model_and_keeps_other_deconvolutions():
    model = nn.Sequential(nn.ConvTranspose2d(3, 4, 4, 2, 1), nn.ConvTranspose2d(4, 4, 3, 2, 1, output_padding=1))
    rewritten = with_phase_deconvolutions(model)
    assert isinstance(rewritten[0], PhaseConvTranspose) and isinstance(rewritten[1], nn.ConvTranspose2d)
    assert isinstance(model[0], nn.ConvTranspose2d)  # the original is untouched
    x = torch.randn(1, 3, 6, 4)
    torch.testing.assert_close(rewritten(x), model(x), atol=1e-5, rtol=1e-5)


def test_separable_paste_equals_torchvisions_paste():
    torch.manual_seed(0)
    masks = torch.rand(7, 1, 28, 28)
    # Inside, over every edge, a box smaller than a pixel, the whole image, a thin sliver.
    boxes = torch.tensor([[3.2, 4.7, 50.1, 60.9], [-5.0, -3.0, 20.0, 30.0], [90.0, 70.0, 130.0, 110.0],
                          [10.0, 10.0, 10.4, 10.2], [0.0, 0.0, 119.0, 99.0], [33.3, 12.1, 34.9, 80.0],
                          [-40.0, 50.0, 200.0, 51.0]])
    expected = paste_masks_in_image(masks, boxes, (100, 120))
    torch.testing.assert_close(_paste_masks_separable(masks, boxes, (100, 120)), expected, atol=1e-5, rtol=0)
    assert _paste_masks_separable(masks[:0], boxes[:0], (100, 120)).shape == (0, 1, 100, 120)


def test_merge_by_gather_equals_torchvisions_merge():
    levels = torch.tensor([2, 0, 1, 0, 3, 2, 2])
    results = [torch.randn(int((levels == level).sum()), 3, 2, 2) for level in range(4)]
    torch.testing.assert_close(_merge_levels_by_gather(levels, results), poolers._onnx_merge_levels(levels, results))


def test_exported_graphs_use_the_rewrites(tmp_path):
    from training.export import export_detector, export_pose, synthetic_detector_images, synthetic_pose_crops
    from training.models import DetectorConfig, PoseConfig, build_detector, build_pose_model

    torch.manual_seed(0)
    config = DetectorConfig(backbone="resnet18", trunk_width=16, freeze_trunk=False, min_size=96, max_size=128,
                            fpn_channels=32, box_head_dim=64, mask_head_channels=32, mask_head_layers=1,
                            box_score_threshold=0.0, box_detections_per_img=5)
    export_detector(build_detector(config), tmp_path / "detector.onnx", synthetic_detector_images(2, 112), "x")
    pose_config = PoseConfig(backbone="resnet18", trunk_width=16, input_size_wh=(64, 96), deconv_channels=32)
    export_pose(build_pose_model(pose_config), tmp_path / "pose.onnx", synthetic_pose_crops(2, (64, 96)), "x")

    def op_types(name: str) -> set[str]:
        graph = onnx.load(str(tmp_path / name)).graph
        return {node.op_type for node in graph.node}

    assert not {"ScatterElements", "Loop"} & op_types("detector.onnx")
    assert "ConvTranspose" not in op_types("pose.onnx")
