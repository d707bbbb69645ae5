"""Contrastive training of the curation embedding on the project's one trainer (:mod:`training.trainer`).

:class:`ContrastiveTask` implements the trainer's task interface (:class:`training.trainer.Task`, as
:mod:`training.tasks.detection` and :mod:`training.tasks.pose` do): the model is :class:`ContrastiveModel`
(trunk + projection head, optional MoCo queue), the training set is the decoded box crops (decoded once into memory,
unreadable images reported in ``train_failures.json`` and skipped), one sample is the two augmented views of one
crop, and the loss is NT-Xent (or MoCo's InfoNCE). The trainer brings everything else: atomic ``latest.pth``
checkpoints, exact resume after a kill (even SIGKILL: the views of sample ``i`` in epoch ``e`` depend only on
``(seed, e, i)``), non-finite loss detection, ``metrics.jsonl`` and the progress bar.

Validation is label-free (:meth:`ContrastiveTask.evaluate`): on a fixed subset of crops, two views each; the
fraction of first views whose nearest second view (L2-normalised trunk features, the ones extracted) is their own
(``view_top1``), and the distances between the two views of one crop (``positive_distance_*``) and from a view to
the nearest view of another crop (``negative_distance_*``). The near-duplicate threshold can be read off these.

Mapping of :class:`filtering.config.EmbedTrainConfig` onto the trainer's config: ``steps`` -> iterations
(``schedule.max_iterations``), ``batch_size`` -> ``data.batch_size`` (one epoch: every crop once; the last batch
is filled up by wrapping around, so every batch has ``batch_size`` images), ``num_workers`` -> ``data.num_workers``,
``optimizer`` (SGD by default) with ``learning_rate`` unscaled, linear warm-up over the first 5% of steps, then
the trainer's step schedule (x0.1 at 70% and 90% of the epochs; SimCLR uses a cosine, which the trainer does not
have), no early stopping, ``checkpoint_every_steps`` -> ``checkpoint.interval_iterations``, ``log_every_steps``
-> ``log_interval``, ``eval_every_steps`` -> ``evaluation.interval_iterations`` (the last step is always
evaluated; ``best.pth`` holds the trunk with the best ``view_top1``, ``embedding_model.pt`` the final one).

Outputs in ``work_dir``: the trainer's files (``latest.pth``, ``metrics.jsonl``, ``config.resolved.yaml``,
``environment.json``, ``results.json``, ``best.pth``), ``embedding_model.pt`` (the final trunk only, what
extraction loads) and ``train_failures.json``.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import time
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from pydantic import Field
from torch import nn
from torch.utils.data import Dataset, default_collate
from amateur_drawings.util.progress import progress_bar

from amateur_drawings.config import load_config
from amateur_drawings.config.base import StrictModel
from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.util.fileio import atomic_path, atomic_write_json
from filtering.config import EmbedTrainConfig
from filtering.embed_model import ContrastiveModel, TwoViewTransform
from filtering.items import Item, load_crop
from training import trainer
from training.weights import load_torch_file
from training.config import CheckpointConfig, EarlyStoppingConfig, EvaluationConfig, OptimizerConfig, \
    ScheduleConfig, TrainConfig

logger = logging.getLogger(__name__)

CHECKPOINT_FILE = trainer.CHECKPOINT_FILE
LOG_FILE = trainer.METRICS_FILE
MODEL_FILE = "embedding_model.pt"
FAILURES_FILE = "train_failures.json"


# --- the trainer's config for this task ---------------------------------------------------------------------------
class ContrastiveTaskConfig(StrictModel):
    name: Literal["contrastive"] = "contrastive"
    #: The whole embed config: its hash (the trainer's ``config_sha256``) covers augmentations, model, MoCo.
    embed: EmbedTrainConfig
    num_crops: int = Field(ge=2)


class ContrastiveDataConfig(StrictModel):
    """The fields of :class:`training.config.DataConfig` the trainer reads (the crops come from the task)."""

    batch_size: int = Field(ge=2)
    accumulation_steps: int = Field(1, ge=1)
    num_workers: int = Field(0, ge=0)


class EmbedTrainerConfig(TrainConfig):
    """:class:`training.config.TrainConfig` with the contrastive task and its data section."""

    task: ContrastiveTaskConfig  # type: ignore[assignment]
    data: ContrastiveDataConfig  # type: ignore[assignment]


def trainer_config(config: EmbedTrainConfig, num_crops: int):
    """The resolved trainer config (with its hash) of an embed config and a training set of ``num_crops``."""
    iterations_per_epoch = math.ceil(num_crops / config.batch_size)
    epochs = max(1, math.ceil(config.steps / iterations_per_epoch))
    steps = sorted({e for e in (math.ceil(0.7 * epochs), math.ceil(0.9 * epochs)) if 0 < e < epochs})
    tree = {
        "task": {"name": "contrastive", "embed": config.model_dump(mode="json"), "num_crops": num_crops},
        "data": {"batch_size": config.batch_size, "num_workers": config.num_workers},
        "optimizer": OptimizerConfig(name=config.optimizer, lr=config.learning_rate, scale_lr=False,
                                     momentum=config.momentum,
                                     weight_decay=config.weight_decay).model_dump(mode="json"),
        "schedule": ScheduleConfig(epochs=epochs, max_iterations=max(1, config.steps),
                                   warmup_iterations=max(1, config.steps // 20), warmup_ratio=0.01,
                                   step_epochs=tuple(steps), gamma=0.1).model_dump(mode="json"),
        "evaluation": EvaluationConfig(interval_epochs=0,
                                       interval_iterations=config.eval_every_steps).model_dump(mode="json"),
        "early_stopping": EarlyStoppingConfig(enabled=False).model_dump(mode="json"),
        "checkpoint": CheckpointConfig(interval_iterations=config.checkpoint_every_steps).model_dump(mode="json"),
        "seed": config.seed, "device": config.device, "log_interval": config.log_every_steps,
        "threads": config.threads,
    }
    return load_config(None, EmbedTrainerConfig, defaults=tree)


# --- data ---------------------------------------------------------------------------------------------------------
def _resize_long_side(image: np.ndarray, long_side_px: int) -> np.ndarray:
    height, width = image.shape[:2]
    factor = long_side_px / max(height, width)
    if factor >= 1:
        return np.ascontiguousarray(image)
    size = (max(1, round(width * factor)), max(1, round(height * factor)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def load_training_crops(images_dir: str | os.PathLike, items: list[Item], long_side_px: int, margin: float,
                        progress: bool = True) -> tuple[list[np.ndarray], list[dict]]:
    """Decoded, downscaled crops of ``items`` and the list of failures (``row``, ``file_name``, ``error``)."""
    crops, failures = [], []
    for item in progress_bar(items, desc="load crops", unit="img", disable=not progress):
        try:
            crop, _ = load_crop(images_dir, item, margin)
        except ImageLoadError as error:
            logger.warning("skipped unreadable image: %s", error)
            failures.append({"row": item.row, "file_name": item.file_name, "error": str(error)})
            continue
        crops.append(_resize_long_side(crop, long_side_px))
    return crops, failures


class TwoViewCrops(Dataset):
    """Sample ``i``: the two views of crop ``i mod N``; ``len`` is ``N`` rounded up to whole batches."""

    def __init__(self, crops: list[np.ndarray], transform: TwoViewTransform, batch_size: int):
        self.crops, self.transform = crops, transform
        self.length = math.ceil(len(crops) / batch_size) * batch_size

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self.transform(self.crops[index % len(self.crops)])


# --- the task -----------------------------------------------------------------------------------------------------
class ContrastiveTask:
    """The trainer's task interface for the self-supervised embedding."""

    name = "contrastive"
    primary_metric = "view_top1"

    def __init__(self, config: EmbedTrainConfig, crops: list[np.ndarray]):
        self.config = config
        self.crops = crops
        self.transform = TwoViewTransform(config.augment)
        self.model: ContrastiveModel | None = None
        count = min(len(crops), config.eval_images)
        self.eval_rows = np.sort(np.random.default_rng([config.seed, 2]).choice(len(crops), count, replace=False))

    def build_model(self) -> nn.Module:
        self.model = ContrastiveModel(self.config.model, self.config.moco)
        return self.model

    def train_dataset(self) -> Dataset:
        return TwoViewCrops(self.crops, self.transform, self.config.batch_size)

    def collate(self, samples):
        return default_collate(samples)

    def loss(self, model: nn.Module, batch, device: torch.device) -> dict[str, torch.Tensor]:
        view1, view2 = (view.to(device) for view in batch)
        return {"loss_contrastive": model(view1, view2, self.config.temperature)}

    def evaluate(self, model: nn.Module, device: torch.device) -> dict[str, float]:
        """Label-free view retrieval on the fixed subset (see the module docstring); the trainer runs it in eval
        mode, under ``no_grad`` and with its RNG state restored afterwards."""
        torch.manual_seed(self.config.seed)
        pairs = [self.transform(self.crops[int(r)]) for r in self.eval_rows]
        trunk = getattr(model, "module", model).trunk
        first, second = [], []
        for start in range(0, len(pairs), 128):
            chunk = pairs[start:start + 128]
            first.append(F.normalize(trunk(torch.stack([p[0] for p in chunk]).to(device)).float(), dim=1).cpu())
            second.append(F.normalize(trunk(torch.stack([p[1] for p in chunk]).to(device)).float(), dim=1).cpu())
        a, b = torch.cat(first), torch.cat(second)
        distances = torch.cdist(a, b)
        positive = distances.diagonal()
        negative = distances.masked_fill(torch.eye(len(a), dtype=torch.bool), float("inf")).min(dim=1).values
        return {"view_top1": float((distances.argmin(dim=1) == torch.arange(len(a))).float().mean()),
                "positive_distance_median": float(positive.median()),
                "positive_distance_p95": float(torch.quantile(positive, 0.95)),
                "negative_distance_p05": float(torch.quantile(negative, 0.05)),
                "negative_distance_median": float(negative.median())}

    def export(self, path: Path, model: nn.Module, config_sha256: str) -> None:
        save_embedding_model(getattr(model, "module", model), self.config, path)


class _Pause(Exception):
    pass


def train_embedding(config: EmbedTrainConfig, images_dir: str | os.PathLike, items: list[Item],
                    work_dir: str | os.PathLike, bbox_margin: float = 0.05, max_steps_this_call: int | None = None,
                    progress: bool = True) -> Path | None:
    """Train (or resume training) in ``work_dir`` on the one trainer; returns the path of ``embedding_model.pt``
    once all ``config.steps`` are done, or None when ``max_steps_this_call`` stopped it earlier (call again)."""
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    if config.threads:
        torch.set_num_threads(config.threads)
    if config.steps and not (work_dir / CHECKPOINT_FILE).exists():  # a run already started goes on
        check_cpu_time(config)
    if config.max_train_images is not None and len(items) > config.max_train_images:
        chosen = np.sort(np.random.default_rng([config.seed, 1]).choice(len(items), config.max_train_images, False))
        items = [items[i] for i in chosen]
    crops, failures = load_training_crops(images_dir, items, config.cache_long_side_px, bbox_margin, progress)
    atomic_write_json(work_dir / FAILURES_FILE, failures, indent=1)
    if len(crops) < 2:
        raise ImageLoadError(f"{images_dir}: fewer than two readable images to train on ({len(failures)} failed)")
    resolved = trainer_config(config, len(crops))
    checkpoint_path = work_dir / CHECKPOINT_FILE
    if checkpoint_path.exists():
        state = load_torch_file(checkpoint_path, what="embedding training checkpoint",
                                required=("config_sha256", "trainer"))
        if state.get("config_sha256") != resolved.sha256:
            raise ConfigError(f"{checkpoint_path}: this run directory was trained with another embed config; "
                              f"use a new work directory or the config recorded in {work_dir / 'config.resolved.yaml'}")
        if state["trainer"]["iteration"] >= config.steps and (work_dir / MODEL_FILE).exists():
            return work_dir / MODEL_FILE
        start = int(state["trainer"]["iteration"])
    else:
        start = 0
    task = ContrastiveTask(config, crops)

    def pause(iteration: int) -> None:  # called after the iteration's checkpoint (when one is due) is written
        stop_at = None if max_steps_this_call is None else start + max_steps_this_call
        if stop_at is not None and stop_at < config.steps and iteration >= stop_at:
            raise _Pause()

    if config.steps == 0:
        torch.manual_seed(config.seed)
        return save_embedding_model(task.build_model(), config, work_dir / MODEL_FILE)
    try:
        trainer.train(task, resolved.model, work_dir, resolved=resolved, progress=progress, on_iteration=pause)
    except _Pause:
        return None
    return save_embedding_model(task.model, config, work_dir / MODEL_FILE)


def measured_step_seconds(config: EmbedTrainConfig, device: torch.device, probe_images: int = 2) -> float:
    """Seconds one training step of ``config`` takes on ``device``, measured: the loss, forward and backward, of
    the model on two views of ``probe_images`` random images at the training resolution (timed after one untimed
    pass), scaled linearly to ``batch_size``."""
    torch.manual_seed(config.seed)
    model = ContrastiveModel(config.model, config.moco).to(device).train()
    probe = min(probe_images, config.batch_size)
    side = config.augment.resolution_px
    views = [torch.randn(probe, 3, side, side, device=device) for _ in range(2)]

    def step() -> None:
        model.zero_grad(set_to_none=True)
        model(*views, config.temperature).backward()

    step()
    start = time.perf_counter()
    step()
    return (time.perf_counter() - start) * config.batch_size / probe


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:,.1f} hours" if seconds >= 5400 else f"{seconds / 60:,.1f} minutes"


def check_cpu_time(config: EmbedTrainConfig, probe_images: int = 2) -> float | None:
    """On a CPU (``config.device`` resolved as the trainer does), the time ``config.steps`` steps would take from a
    measured step (:func:`measured_step_seconds`), logged before training starts; a :class:`ConfigError` naming
    the CPU config to use instead when it exceeds ``config.max_cpu_hours``. None on a GPU."""
    from training.distributed import resolve_device

    if resolve_device(config.device).type != "cpu":
        return None
    step_s = measured_step_seconds(config, torch.device("cpu"), probe_images)
    total_s = step_s * config.steps
    what = (f"embed: {config.steps:,} steps of {config.batch_size} images ({config.model.trunk} at "
            f"{config.augment.resolution_px} px{', MoCo' if config.moco.enabled else ''}) on this CPU: about "
            f"{step_s:.2f} s a step (measured on {min(probe_images, config.batch_size)} images, scaled to the "
            f"batch), {_duration(total_s)} in all")
    if total_s > config.max_cpu_hours * 3600:
        raise ConfigError(f"{what}, over embed.max_cpu_hours ({config.max_cpu_hours:g}): this config is a GPU job. On "
                          f"a CPU use configs/filter/uploads_cpu.yaml (a tiny trunk, 300 steps: minutes), "
                          f"or fewer steps (--set embed.steps=N), or --set embed.max_cpu_hours=H to run it anyway")
    logger.warning("%s", what)
    return total_s


def save_embedding_model(model: ContrastiveModel, config: EmbedTrainConfig, path: str | os.PathLike) -> Path:
    """Write the trunk (no head, no momentum copy) with what extraction needs to rebuild it."""
    trunk_state = {k: v.detach().cpu() for k, v in model.trunk.state_dict().items()}
    digest = hashlib.sha256()
    for key in sorted(trunk_state):
        digest.update(key.encode())
        digest.update(trunk_state[key].numpy().tobytes())
    with atomic_path(path) as tmp:
        torch.save({"trunk": config.model.trunk, "trunk_state": trunk_state, "feature_dim": model.feature_dim,
                    "resolution_px": config.augment.resolution_px, "train_config": config.model_dump(mode="json"),
                    "fingerprint": digest.hexdigest()[:16]}, tmp)
    return Path(path)


def untrained_embedding_model(trunk: str, resolution_px: int, path: str | os.PathLike,
                              imagenet_weights: str | None = None, seed: int = 0) -> Path:
    """An embedding model file from a randomly initialised (or ImageNet) trunk, without training: a baseline."""
    torch.manual_seed(seed)
    config = EmbedTrainConfig.model_validate({"model": {"trunk": trunk, "imagenet_weights": imagenet_weights},
                                              "augment": {"resolution_px": resolution_px}, "steps": 0})
    return save_embedding_model(ContrastiveModel(config.model), config, path)
