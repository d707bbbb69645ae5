"""A small resumable contrastive training loop for the curation embedding.

Until the project trainer (``training/trainer.py``) is ready this loop is self-contained; it should move onto
that trainer later. Behaviour: crops decoded once into memory (unreadable images reported, skipped); batch ``s``
and its augmentations seeded by ``(seed, s)``, so a resumed run is the run that was not interrupted; an atomic
checkpoint every ``checkpoint_every_steps`` and at the end; a run directory with a different config is refused.

Outputs in ``work_dir``: ``checkpoint.pt`` (resume state), ``embedding_model.pt`` (the trunk only, what
extraction loads), ``train_log.jsonl``, ``train_failures.json``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import time
from pathlib import Path

import cv2
import numpy as np
import torch
from tqdm import tqdm

from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.fileio import append_jsonl, atomic_path, atomic_write_json
from filtering.config import EmbedTrainConfig
from filtering.embed_model import ContrastiveModel, TwoViewTransform
from filtering.items import Item, load_crop

logger = logging.getLogger(__name__)

CHECKPOINT_FILE = "checkpoint.pt"
MODEL_FILE = "embedding_model.pt"
LOG_FILE = "train_log.jsonl"
FAILURES_FILE = "train_failures.json"


def config_hash(config: EmbedTrainConfig) -> str:
    return hashlib.sha256(json.dumps(config.model_dump(mode="json"), sort_keys=True).encode()).hexdigest()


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
    for item in tqdm(items, desc="load crops", unit="img", disable=not progress):
        try:
            crop, _ = load_crop(images_dir, item, margin)
        except ImageLoadError as error:
            logger.warning("skipped unreadable image: %s", error)
            failures.append({"row": item.row, "file_name": item.file_name, "error": str(error)})
            continue
        crops.append(_resize_long_side(crop, long_side_px))
    return crops, failures


def _learning_rate(config: EmbedTrainConfig, step: int) -> float:
    """Linear warm-up over the first 5% of steps, then cosine decay (SimCLR, MoCo v2)."""
    warmup = max(1, config.steps // 20)
    if step < warmup:
        return config.learning_rate * (step + 1) / warmup
    progress = (step - warmup) / max(1, config.steps - warmup)
    return config.learning_rate * 0.5 * (1 + math.cos(math.pi * progress))


def _batch(crops: list[np.ndarray], transform: TwoViewTransform, config: EmbedTrainConfig,
           step: int) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng([config.seed, step])
    torch.manual_seed(int(rng.integers(2**62)))
    indices = rng.choice(len(crops), size=config.batch_size, replace=len(crops) < config.batch_size)
    views = [transform(crops[i]) for i in indices]
    return torch.stack([v[0] for v in views]), torch.stack([v[1] for v in views])


def _save_checkpoint(path: Path, model: ContrastiveModel, optimizer: torch.optim.Optimizer, step: int,
                     config: EmbedTrainConfig) -> None:
    with atomic_path(path) as tmp:
        torch.save({"step": step, "model": model.state_dict(), "optimizer": optimizer.state_dict(),
                    "config": config.model_dump(mode="json"), "config_hash": config_hash(config)}, tmp)


def train_embedding(config: EmbedTrainConfig, images_dir: str | os.PathLike, items: list[Item],
                    work_dir: str | os.PathLike, bbox_margin: float = 0.05, max_steps_this_call: int | None = None,
                    progress: bool = True) -> Path | None:
    """Train (or resume training) in ``work_dir``; returns the path of ``embedding_model.pt`` once all
    ``config.steps`` are done, or None when ``max_steps_this_call`` stopped it earlier (call again to go on)."""
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    if config.threads:
        torch.set_num_threads(config.threads)
    checkpoint_path = work_dir / CHECKPOINT_FILE
    torch.manual_seed(config.seed)  # the initial weights (and MoCo queue) are part of the run
    model = ContrastiveModel(config.model, config.moco)
    optimizer = torch.optim.SGD(model.parameters(), lr=config.learning_rate, momentum=config.momentum,
                                weight_decay=config.weight_decay)
    step = 0
    if checkpoint_path.exists():
        state = torch.load(checkpoint_path, map_location="cpu", weights_only=False)
        if state["config_hash"] != config_hash(config):
            raise ConfigError(f"{checkpoint_path}: this run directory was trained with another embed config; "
                              f"use a new work directory or the config recorded in the checkpoint")
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
        step = int(state["step"])
        logger.info("resumed embedding training at step %d of %d", step, config.steps)
    if step >= config.steps and (work_dir / MODEL_FILE).exists():
        return work_dir / MODEL_FILE

    if config.max_train_images is not None and len(items) > config.max_train_images:
        chosen = np.sort(np.random.default_rng([config.seed, 1]).choice(len(items), config.max_train_images, False))
        items = [items[i] for i in chosen]
    crops, failures = load_training_crops(images_dir, items, config.cache_long_side_px, bbox_margin, progress)
    atomic_write_json(work_dir / FAILURES_FILE, failures, indent=1)
    if len(crops) < 2:
        raise ImageLoadError(f"{images_dir}: fewer than two readable images to train on ({len(failures)} failed)")
    transform = TwoViewTransform(config.augment)
    model.train()
    last = config.steps if max_steps_this_call is None else min(config.steps, step + max_steps_this_call)
    with tqdm(total=config.steps, initial=step, desc="embed train", unit="step", disable=not progress) as bar:
        while step < last:
            started = time.perf_counter()
            for group in optimizer.param_groups:
                group["lr"] = _learning_rate(config, step)
            view1, view2 = _batch(crops, transform, config, step)
            loss = model.loss(view1, view2, config.temperature)
            loss_value = float(loss.detach())
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            step += 1
            append_jsonl(work_dir / LOG_FILE, {"step": step, "loss": round(loss_value, 5),
                                               "lr": optimizer.param_groups[0]["lr"],
                                               "step_time_s": round(time.perf_counter() - started, 4)})
            bar.update(1)
            bar.set_postfix(loss=f"{loss_value:.3f}")
            if step % config.checkpoint_every_steps == 0 or step == last:
                _save_checkpoint(checkpoint_path, model, optimizer, step, config)
    if step < config.steps:
        return None
    return save_embedding_model(model, config, work_dir / MODEL_FILE)


def save_embedding_model(model: ContrastiveModel, config: EmbedTrainConfig, path: str | os.PathLike) -> Path:
    """Write the trunk (no head, no momentum copy) with what extraction needs to rebuild it."""
    trunk_state = {k: v for k, v in model.trunk.state_dict().items()}
    digest = hashlib.sha256()
    for key in sorted(trunk_state):
        digest.update(key.encode())
        digest.update(trunk_state[key].detach().cpu().numpy().tobytes())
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
