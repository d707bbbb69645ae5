"""The two fine-tuned models (detector, pose), built from typed configs, and the one model-checkpoint format.

A model checkpoint is a ``torch.save``'d dict with (at least) these keys; the trainer may add others
(optimizer state, step), which :func:`load_model_from_checkpoint` ignores:

- ``model_state``: the model's ``state_dict()``;
- ``task``: ``"detector"`` or ``"pose"``;
- ``model_config``: the :class:`DetectorConfig` / :class:`PoseConfig` as a JSON-able dict;
- ``config_sha256``: the hash of the run's resolved config (:class:`amateur_drawings.config.ResolvedConfig`).
"""

from __future__ import annotations

import io
from pathlib import Path

import pydantic
import torch
from torch import nn

from amateur_drawings.util.fileio import atomic_write_bytes
from training import TASKS, Task
from training.models.detector import CLASS_NAMES, DetectorConfig, build_detector
from training.models.pose import PoseConfig, build_pose_model, pose_loss
from training.weights import WeightsError, apply_state_dict

CONFIG_CLASSES: dict[str, type] = {"detector": DetectorConfig, "pose": PoseConfig}
CHECKPOINT_KEYS = ("model_state", "task", "model_config", "config_sha256")

__all__ = [
    "CHECKPOINT_KEYS", "CLASS_NAMES", "CONFIG_CLASSES", "CheckpointError", "DetectorConfig", "PoseConfig", "TASKS",
    "build_detector", "build_model", "build_pose_model", "load_model_from_checkpoint", "model_from_checkpoint",
    "pose_loss", "read_model_checkpoint", "save_model_checkpoint",
]


class CheckpointError(WeightsError):
    """A model checkpoint is missing, unreadable or lacks one of :data:`CHECKPOINT_KEYS`."""


def build_model(task: Task, config: DetectorConfig | PoseConfig, *, load_weights: bool = True) -> nn.Module:
    """The model of ``task`` (``build_detector`` or ``build_pose_model``)."""
    if task == "detector":
        return build_detector(config, load_weights=load_weights)
    if task == "pose":
        return build_pose_model(config, load_weights=load_weights)
    raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")


def save_model_checkpoint(
    path: str | Path, model: nn.Module, task: Task, model_config: DetectorConfig | PoseConfig | dict,
    config_sha256: str, **extra,
) -> Path:
    """Write a model checkpoint atomically (``extra`` keys, e.g. ``step``, are stored beside the four required)."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {TASKS}")
    if isinstance(model_config, pydantic.BaseModel):
        model_config = model_config.model_dump(mode="json")
    payload = {**extra, "model_state": model.state_dict(), "task": task, "model_config": dict(model_config),
               "config_sha256": str(config_sha256)}
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    return atomic_write_bytes(path, buffer.getvalue())


def read_model_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict, checked for :data:`CHECKPOINT_KEYS` (read with ``weights_only=True``)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} not found")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:
        raise CheckpointError(f"checkpoint {path}: cannot be read: {error}") from error
    if not isinstance(payload, dict):
        raise CheckpointError(f"checkpoint {path}: expected a dict, got {type(payload).__name__}")
    missing = [key for key in CHECKPOINT_KEYS if key not in payload]
    if missing:
        raise CheckpointError(f"checkpoint {path}: missing keys {missing} (has {sorted(payload)})")
    if payload["task"] not in TASKS:
        raise CheckpointError(f"checkpoint {path}: task {payload['task']!r} is not one of {TASKS}")
    return payload


def load_model_from_checkpoint(path: str | Path) -> tuple[str, nn.Module, DetectorConfig | PoseConfig]:
    """``(task, model in eval mode, config)`` from a checkpoint; no weight file named in the config is read."""
    return model_from_checkpoint(read_model_checkpoint(path), source=str(path))[:3]


def model_from_checkpoint(
    payload: dict, source: str = "checkpoint"
) -> tuple[str, nn.Module, DetectorConfig | PoseConfig, str]:
    """``(task, model in eval mode, config, config_sha256)`` from a dict :func:`read_model_checkpoint` returned."""
    task = payload["task"]
    try:
        config = CONFIG_CLASSES[task].model_validate(payload["model_config"])
    except pydantic.ValidationError as error:
        raise CheckpointError(f"{source}: model_config is not a valid {task} config: {error}") from error
    model = build_model(task, config, load_weights=False)
    apply_state_dict(model, payload["model_state"], what=source)
    model.eval()
    return task, model, config, str(payload["config_sha256"])
