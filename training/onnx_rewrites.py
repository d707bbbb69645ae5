"""Export-time equivalents of the pieces whose ONNX form onnxruntime runs slowly (found with its profiler).

Each rewrite computes the same function as the torch code it stands in for, so the parity check of
:mod:`training.export` (torch eager, untouched, against onnxruntime) still judges the export. Measured shares of
onnxruntime's time before the rewrites (``bench/bench_onnx.py --profile``, one thread):

- torchvision's ONNX path of ``MultiScaleRoIAlign`` merges the per-level RoIAlign results with one
  ``ScatterElements`` per level over an index tensor expanded to the full ``(RoIs, C, 7, 7)`` result: 28% of the
  full-width ResNet-18 detector's time, more than its box head. :func:`_merge_levels_by_gather` concatenates the
  levels and puts the rows back in order with one ``Gather``.
- torchvision's ONNX path of ``paste_masks_in_image`` is a ``Loop`` over detections that resizes each mask and grows
  the output by one ``Concat`` per detection (quadratic in the detections, each a full-image copy).
  :func:`_paste_masks_separable` does every detection at once: bilinear resizing is separable, so each pasted mask is
  ``rows (H, M) @ mask (M, M) @ columns (M, W)``, the interpolation matrices built from the integer boxes exactly as
  ``F.interpolate(..., mode="bilinear", align_corners=False)`` samples (half-pixel centres, clamped at 0 and M - 1),
  zero outside the box.
- onnxruntime's CPU ``ConvTranspose`` (GEMM, then a col2im scatter) has no int8 kernel: a quantised pose head would
  run its deconvolutions in float between a dequantise and a quantise. :class:`PhaseConvTranspose` writes a
  stride-2, kernel-4, padding-1 transposed convolution as the four 2 x 2 convolutions of its output phases over the
  input padded by one, interleaved: the same multiply-adds, none on zeros, with the following BatchNorm folded and
  ReLU fused; plain ``Conv`` nodes, which quantise. In float it is as fast as ``ConvTranspose`` (full-width
  ResNet-18 pose, batch 8 of 96 x 128, one thread: 199-208 against 201-207 ms of CPU at load 18; the profiler's
  46% share for ``ConvTranspose`` was wall time inflated by the load).
"""

from __future__ import annotations

import contextlib
import copy
from typing import Iterator

import torch
from torch import Tensor, nn


def _merge_levels_by_gather(levels: Tensor, unmerged_results: list[Tensor]) -> Tensor:
    """``torchvision.ops.poolers._onnx_merge_levels``: row ``i`` of the result is RoI ``i``'s pooled features."""
    order = torch.cat([torch.where(levels == level)[0] for level in range(len(unmerged_results))])
    return torch.cat(unmerged_results)[torch.argsort(order)]


def _interpolation_matrix(start: Tensor, length: Tensor, out_size: Tensor, mask_size: int) -> Tensor:
    """``(N, out_size, mask_size)``: row ``p`` of detection ``n`` holds the bilinear weights with which
    ``F.interpolate(mask, size=length[n], mode="bilinear", align_corners=False)`` samples output pixel
    ``p - start[n]`` from the ``mask_size`` cells, and zeros where ``p`` lies outside ``[start, start + length)``."""
    positions = torch.arange(out_size, dtype=torch.float32)[None, :] - start.to(torch.float32)[:, None]
    inside = (positions >= 0) & (positions < length.to(torch.float32)[:, None])
    source = ((positions + 0.5) * (mask_size / length.to(torch.float32))[:, None] - 0.5).clamp(min=0.0)
    low = source.floor()
    weight_high = source - low
    low = low.to(torch.int64)
    high = (low + 1).clamp(max=mask_size - 1)
    cells = torch.arange(mask_size, dtype=torch.int64)[None, None, :]
    matrix = (cells == low[..., None]).to(torch.float32) * (1.0 - weight_high)[..., None] \
        + (cells == high[..., None]).to(torch.float32) * weight_high[..., None]
    return matrix * inside[..., None].to(torch.float32)


def _paste_masks_separable(masks: Tensor, boxes: Tensor, img_shape, padding: int = 1) -> Tensor:
    """``torchvision.models.detection.roi_heads.paste_masks_in_image`` for every detection at once:
    ``masks (N, 1, M, M)`` probabilities, ``boxes (N, 4)`` in image pixels -> ``(N, 1, H, W)``."""
    from torchvision.models.detection.roi_heads import expand_boxes, expand_masks

    masks, scale = expand_masks(masks, padding=padding)
    boxes = expand_boxes(boxes, scale).to(dtype=torch.int64)
    im_h, im_w = img_shape
    if not isinstance(im_h, Tensor):
        im_h, im_w = torch.tensor(im_h), torch.tensor(im_w)
    mask_size = masks.shape[-1]
    one = torch.ones(1, dtype=torch.int64)
    widths = torch.maximum(boxes[:, 2] - boxes[:, 0] + 1, one)
    heights = torch.maximum(boxes[:, 3] - boxes[:, 1] + 1, one)
    rows = _interpolation_matrix(boxes[:, 1], heights, im_h, mask_size)
    columns = _interpolation_matrix(boxes[:, 0], widths, im_w, mask_size)
    return torch.matmul(torch.matmul(rows, masks[:, 0]), columns.transpose(1, 2))[:, None]


class PhaseConvTranspose(nn.Module):
    """``nn.ConvTranspose2d(C, D, 4, stride=2, padding=1)`` as four 2 x 2 convolutions, one per output phase
    ``(a, b)`` (output pixel ``(2i + a, 2j + b)``), over the input padded by one pixel; an eval-mode ``BatchNorm2d``
    after it is folded into the kernels and a ``ReLU`` applied before the interleave (both commute with it), so
    onnxruntime fuses them into the convolution.

    Output row ``2i + a`` takes input rows ``i - 1, i`` (phase 0, kernel rows 3, 1) or ``i, i + 1`` (phase 1, kernel
    rows 2, 0); columns alike. On the padded input that is a valid 2 x 2 convolution whose output is cut at offset
    ``a``; the four phases are stacked and interleaved into ``(B, D, 2H, 2W)``.
    """

    _TAPS = ((3, 1), (2, 0))  # kernel index of the two input rows (or columns) each output phase uses, in order

    def __init__(self, deconv: nn.ConvTranspose2d, batch_norm: nn.BatchNorm2d | None = None, relu: bool = False):
        super().__init__()
        if (tuple(deconv.kernel_size), tuple(deconv.stride), tuple(deconv.padding), tuple(deconv.output_padding),
                tuple(deconv.dilation), deconv.groups) != ((4, 4), (2, 2), (1, 1), (0, 0), (1, 1), 1):
            raise ValueError(f"PhaseConvTranspose covers kernel 4, stride 2, padding 1 only, got {deconv}")
        weight = deconv.weight.detach()  # (C_in, C_out, 4, 4)
        bias = torch.zeros(deconv.out_channels) if deconv.bias is None else deconv.bias.detach()
        if batch_norm is not None:  # y = (x - mean) * gamma / sqrt(var + eps) + beta, per output channel
            scale = batch_norm.weight.detach() / torch.sqrt(batch_norm.running_var + batch_norm.eps)
            weight = weight * scale[None, :, None, None]
            bias = (bias - batch_norm.running_mean) * scale + batch_norm.bias.detach()
        kernels = []
        for a in range(2):
            for b in range(2):
                rows, columns = self._TAPS[a], self._TAPS[b]
                kernel = weight[:, :, list(rows)][:, :, :, list(columns)]  # (C_in, C_out, 2, 2)
                kernels.append(kernel.transpose(0, 1).contiguous())  # Conv2d layout (C_out, C_in, 2, 2)
        self.register_buffer("kernels", torch.cat(kernels))  # (4 C_out, C_in, 2, 2), phases in order (0,0) .. (1,1)
        has_bias = deconv.bias is not None or batch_norm is not None
        self.register_buffer("bias", bias.repeat(4) if has_bias else None)
        self.out_channels = deconv.out_channels
        self.relu = relu

    def forward(self, x: Tensor) -> Tensor:
        batch, _, height, width = x.shape
        phases = nn.functional.conv2d(nn.functional.pad(x, (1, 1, 1, 1)), self.kernels, self.bias)  # (B, 4D, H+1, W+1)
        if self.relu:
            phases = nn.functional.relu(phases)
        channels = self.out_channels
        cut = [phases[:, (2 * a + b) * channels:(2 * a + b + 1) * channels, a:a + height, b:b + width]
               for a in range(2) for b in range(2)]
        stacked = torch.stack(cut, dim=2).reshape(batch, channels, 2, 2, height, width)  # (B, D, a, b, H, W)
        return stacked.permute(0, 1, 4, 2, 5, 3).reshape(batch, channels, 2 * height, 2 * width)


def _fits_phases(module: nn.Module) -> bool:
    return isinstance(module, nn.ConvTranspose2d) and (
        tuple(module.kernel_size), tuple(module.stride), tuple(module.padding), tuple(module.output_padding),
        tuple(module.dilation), module.groups) == ((4, 4), (2, 2), (1, 1), (0, 0), (1, 1), 1)


def with_phase_deconvolutions(model: nn.Module) -> nn.Module:
    """An eval-mode copy of ``model`` with every kernel-4, stride-2, padding-1 ``ConvTranspose2d`` as a
    :class:`PhaseConvTranspose`, folding the ``BatchNorm2d`` and ``ReLU`` that follow it in an ``nn.Sequential``
    (SimpleBaseline's head); other modules are kept and ``model`` itself is unchanged."""
    model = copy.deepcopy(model).eval()
    for module in list(model.modules()):
        children = list(module.named_children())
        for index, (name, child) in enumerate(children):
            if not _fits_phases(child):
                continue
            following = [c for _, c in children[index + 1:index + 3]]
            if isinstance(module, nn.Sequential) and following and isinstance(following[0], nn.BatchNorm2d):
                relu = len(following) > 1 and isinstance(following[1], nn.ReLU)
                setattr(module, name, PhaseConvTranspose(child, following[0], relu))
                for folded_name, _ in children[index + 1:index + 2 + int(relu)]:
                    setattr(module, folded_name, nn.Identity())
            else:
                setattr(module, name, PhaseConvTranspose(child))
    return model


@contextlib.contextmanager
def detector_rewrites() -> Iterator[None]:
    """While tracing Mask R-CNN for export: the RoI merge by gather and the separable mask paste."""
    from torchvision.models.detection import transform
    from torchvision.ops import poolers

    saved = poolers._onnx_merge_levels, transform.paste_masks_in_image
    poolers._onnx_merge_levels, transform.paste_masks_in_image = _merge_levels_by_gather, _paste_masks_separable
    try:
        yield
    finally:
        poolers._onnx_merge_levels, transform.paste_masks_in_image = saved

