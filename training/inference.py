"""The torch backend of the predictors in :mod:`amateur_drawings.inference`, for checkpoints and in-memory models.

A torch model gets the same metadata its ONNX export would carry (:func:`model_metadata`, which the exporter
writes too), so the pre- and post-processing of a checkpoint are exactly those of its export: one code path,
whichever runtime. :func:`load_predictor` opens a ``.pth`` checkpoint or an ``.onnx`` file for a role.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from amateur_drawings.inference import DEFAULT_DETECTION_LONG_SIDE_PX, DetectorPredictor, ModelError, PosePredictor
from amateur_drawings.inference.metadata import detector_metadata, parse_metadata, pose_metadata
from training.models import DetectorConfig, PoseConfig, model_from_checkpoint, read_model_checkpoint


def model_metadata(task: str, model: nn.Module, config_sha256: str,
                   input_size_wh: tuple[int, int] | None = None) -> dict[str, str]:
    """The string metadata of ``model`` (what its ONNX export carries): a detector's score threshold from its RoI
    heads, a pose model's input size (``input_size_wh``) and heatmap stride."""
    if task == "detector":
        return detector_metadata(config_sha256, float(model.roi_heads.score_thresh))
    if input_size_wh is None:
        raise ValueError("a pose model's metadata needs its input_size_wh")
    return pose_metadata(config_sha256, tuple(int(v) for v in input_size_wh), int(getattr(model, "heatmap_stride", 4)))


class TorchBackend:
    """``run(image) -> {output name: array}`` of a torch model, with the outputs of its ONNX export: a detector takes
    ``(3, H, W)`` and gives ``boxes``, ``labels``, ``scores``, ``masks``; a pose model takes ``(B, 3, h, w)`` and gives
    ``heatmaps``. The model runs in eval mode under ``torch.no_grad`` on ``device``."""

    def __init__(self, model: nn.Module, task: str, metadata: dict[str, str], source: str = "torch model",
                 device: str | torch.device = "cpu"):
        self.model = model.eval()
        if isinstance(model, nn.Module):
            self.model = self.model.to(device)
        self.task = task
        self.device = torch.device(device)
        self.source = source
        self.metadata: dict[str, Any] = parse_metadata(metadata, source=source)

    @torch.no_grad()
    def run(self, image: np.ndarray) -> dict[str, np.ndarray]:
        tensor = torch.from_numpy(np.ascontiguousarray(image, dtype=np.float32)).to(self.device)
        if self.task == "detector":
            output = self.model([tensor])[0]
            return {key: output[key].cpu().numpy() for key in ("boxes", "labels", "scores", "masks")}
        return {"heatmaps": self.model(tensor).float().cpu().numpy()}


def checkpoint_backend(path: str | os.PathLike, device: str | torch.device = "cpu") -> TorchBackend:
    """The backend of a ``training.models`` checkpoint (read with ``weights_only=True``)."""
    task, model, config, config_sha256 = model_from_checkpoint(read_model_checkpoint(path), source=str(path))
    size = config.input_size_wh if isinstance(config, PoseConfig) else None
    return TorchBackend(model, task, model_metadata(task, model, config_sha256, size), str(path), device)


def model_backend(model: nn.Module, config: DetectorConfig | PoseConfig, config_sha256: str = "",
                  device: str | torch.device = "cpu") -> TorchBackend:
    """The backend of a model in memory (evaluation during training), its metadata from its ``config``."""
    if isinstance(config, DetectorConfig):
        metadata = detector_metadata(config_sha256, config.box_score_threshold)
        return TorchBackend(model, "detector", metadata, "detector model", device)
    metadata = pose_metadata(config_sha256, tuple(config.input_size_wh), config.heatmap_stride)
    return TorchBackend(model, "pose", metadata, "pose model", device)


def load_predictor(path: str | os.PathLike, role: str | None = None, *, device: str = "cpu",
                   threads: int | None = None, flip_test: bool | None = None,
                   detection_long_side_px: int | None = DEFAULT_DETECTION_LONG_SIDE_PX):
    """The :class:`DetectorPredictor` or :class:`PosePredictor` of a ``.onnx`` or ``.pth`` file (``role``: the one
    expected, a file for the other role being a :class:`ModelError`; None: whichever the file holds)."""
    from amateur_drawings.inference import OnnxBackend
    from amateur_drawings.inference.metadata import read_metadata

    path = Path(path)
    if role not in (None, "detector", "pose"):
        raise ValueError(f"role must be 'detector', 'pose' or None, got {role!r}")
    if path.suffix.lower() == ".onnx":
        task = role or read_metadata(path).get("amateur_drawings.task")
        backend: Any = OnnxBackend(path, task, threads)
    else:
        if threads is not None:
            torch.set_num_threads(threads)
        backend = checkpoint_backend(path, device)
        if role is not None and backend.task != role:
            raise ModelError(f"{path}: a {backend.task} checkpoint, not a {role}")
    if backend.metadata["amateur_drawings.task"] == "detector":
        return DetectorPredictor(backend, detection_long_side_px)
    return PosePredictor(backend, flip_test)


__all__ = ["TorchBackend", "checkpoint_backend", "load_predictor", "model_backend", "model_metadata"]
