"""ResNet trunks of any width: torchvision's ResNet-18/34/50 with the stage widths scaled from 64.

``resnet_trunk(name, width=64)`` is exactly torchvision's ``resnet18`` / ``resnet34`` / ``resnet50`` (same module
names, same initialisation), so ImageNet files load into it. A smaller ``width`` (e.g. 32: stages of 32, 64, 128, 256
channels) keeps the depth and the strides but cuts the compute roughly by ``(64 / width) ** 2``: the CPU-scale
configs train such trunks from scratch in minutes on two cores. No published weights fit a width other than 64.
"""

from __future__ import annotations

from typing import Callable

from torch import nn
from torchvision.models import resnet

#: torchvision's stem and stage width.
DEFAULT_WIDTH = 64
_BLOCKS = {"resnet18": (resnet.BasicBlock, (2, 2, 2, 2)), "resnet34": (resnet.BasicBlock, (3, 4, 6, 3)),
           "resnet50": (resnet.Bottleneck, (3, 4, 6, 3))}


def trunk_channels(name: str, width: int = DEFAULT_WIDTH) -> int:
    """Channels of the last stage (``layer4``): 512 for ResNet-18/34, 2048 for ResNet-50 at width 64."""
    block, _ = _BLOCKS[name]
    return 8 * width * block.expansion


def resnet_trunk(name: str, width: int = DEFAULT_WIDTH, norm_layer: Callable[..., nn.Module] | None = None) -> resnet.ResNet:
    """A randomly initialised torchvision ResNet (classifier included, as torchvision builds it) of stage ``width``."""
    if name not in _BLOCKS:
        raise ValueError(f"unknown ResNet {name!r}; expected one of {sorted(_BLOCKS)}")
    if width == DEFAULT_WIDTH:
        return getattr(resnet, name)(weights=None, norm_layer=norm_layer)
    block, layers = _BLOCKS[name]
    model = resnet.ResNet(block, list(layers), norm_layer=norm_layer)
    norm = model._norm_layer
    # Rebuild the stem and the four stages at the new width (ResNet.__init__ hard-codes 64).
    model.inplanes = width
    model.conv1 = nn.Conv2d(3, width, kernel_size=7, stride=2, padding=3, bias=False)
    model.bn1 = norm(width)
    model.layer1 = model._make_layer(block, width, layers[0])
    model.layer2 = model._make_layer(block, 2 * width, layers[1], stride=2)
    model.layer3 = model._make_layer(block, 4 * width, layers[2], stride=2)
    model.layer4 = model._make_layer(block, 8 * width, layers[3], stride=2)
    model.fc = nn.Linear(8 * width * block.expansion, 1000)
    for module in model.modules():  # torchvision's initialisation
        if isinstance(module, nn.Conv2d):
            nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
        elif isinstance(module, (nn.BatchNorm2d, nn.GroupNorm)):
            nn.init.constant_(module.weight, 1)
            nn.init.constant_(module.bias, 0)
    return model


def measure_batch_norm_statistics(trunk: nn.Module, inputs) -> nn.Module:
    """Set the running mean and variance of every ``BatchNorm2d`` in ``trunk`` to their average over ``trunk``
    called on each of ``inputs`` (train mode, no gradients); returns ``trunk`` in eval mode.

    A random trunk's statistics are the identity (mean 0, variance 1), so a deep one's activations grow stage by stage
    in eval mode: the paper's ResNet-50 detector from random weights gives scores all within 1e-5 of each other, and
    float rounding alone then picks its detections. Measured on real inputs, they stay normalised (what a random
    model stands in for in tests and benches)."""
    import torch

    norms = [module for module in trunk.modules() if isinstance(module, nn.BatchNorm2d)]
    momenta = [module.momentum for module in norms]
    for module in norms:
        module.reset_running_stats()
        module.momentum = None  # a cumulative average over the calls below
    trunk.train()
    with torch.no_grad():
        for batch in inputs:
            trunk(batch)
    for module, momentum in zip(norms, momenta):
        module.momentum = momentum
    return trunk.eval()
