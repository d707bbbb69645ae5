"""A tiny stand-in task for the trainer's tests: a 2-layer MLP with dropout on noisy regression data.

Dropout (the model's RNG) and the per-sample noise (the data's RNG) are both random, so a resume that restored
either one wrongly ends with different weights. Run as a script it trains one config in one work dir, the way a
subprocess (or ``torch.distributed.run``) does in the tests::

    python tests/training/toy_task.py CONFIG.yaml WORK_DIR [--sleep-after N] [KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Literal

import torch
from pydantic import Field
from torch import nn
from torch.utils.data import Dataset

from amateur_drawings.config import StrictModel, load_config
from amateur_drawings.util.fileio import atomic_path
from training.config import TrainConfig
from training.trainer import train


REPO = Path(__file__).resolve().parents[2]
TOY_SCRIPT = Path(__file__).resolve().parent / "toy_task.py"

TOY_CONFIG = """\
task: {name: toy}
data: {annotations: unused.json, images_dir: unused, train_split: unused.json, val_split: unused.json,
       batch_size: 2, accumulation_steps: 2}
optimizer: {name: sgd, lr: 0.05, lr_reference_batch: 4, momentum: 0.9, weight_decay: 0.0001}
schedule: {epochs: 2, warmup_iterations: 2, warmup_ratio: 0.1, step_epochs: [1], gamma: 0.5}
evaluation: {interval_epochs: 1}
early_stopping: {patience: 10}
checkpoint: {interval_iterations: 3}
log_interval: 1
threads: 1
seed: 3
"""


def subprocess_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(TOY_SCRIPT.parent), env.get("PYTHONPATH", "")])
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return env


def toy_command(config: Path, work_dir: Path, *extra: str) -> list[str]:
    return [sys.executable, str(TOY_SCRIPT), str(config), str(work_dir), *extra]


class ToyTaskConfig(StrictModel):
    name: Literal["toy"] = "toy"
    num_samples: int = 14
    hidden: int = 16
    #: Make the loss NaN from this (1-based) batch on.
    nan_from_batch: int | None = None
    #: Report the same validation metric every time (early stopping must then stop).
    constant_metric: bool = False
    noise: float = Field(0.1, ge=0)


class ToyTrainConfig(TrainConfig):
    task: ToyTaskConfig


class ToyDataset(Dataset):
    def __init__(self, num_samples: int, noise: float, seed: int = 123):
        generator = torch.Generator().manual_seed(seed)
        self.x = torch.randn(num_samples, 8, generator=generator)
        self.y = self.x @ torch.randn(8, 1, generator=generator)
        self.noise = noise

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, index: int):
        # Augmentation: drawn from torch's global RNG, as the real datasets draw theirs.
        return self.x[index] + self.noise * torch.randn(8), self.y[index]


class ToyTask:
    name = "toy"
    primary_metric = "neg_mse"

    def __init__(self, config: ToyTrainConfig):
        self.config = config.task
        self.batches_seen = 0

    def build_model(self) -> nn.Module:
        return nn.Sequential(nn.Linear(8, self.config.hidden), nn.ReLU(), nn.Dropout(0.3), nn.Linear(self.config.hidden, 1))

    def train_dataset(self) -> Dataset:
        return ToyDataset(self.config.num_samples, self.config.noise)

    def collate(self, samples):
        return torch.stack([x for x, _ in samples]), torch.stack([y for _, y in samples])

    def loss(self, model, batch, device):
        self.batches_seen += 1
        x, y = (t.to(device) for t in batch)
        loss = nn.functional.mse_loss(model(x), y)
        if self.config.nan_from_batch is not None and self.batches_seen >= self.config.nan_from_batch:
            loss = loss * float("nan")
        return {"loss_mse": loss}

    def evaluate(self, model, device):
        if self.config.constant_metric:
            return {"neg_mse": 0.0}
        data = ToyDataset(8, 0.0, seed=7)
        return {"neg_mse": -float(nn.functional.mse_loss(model(data.x.to(device)), data.y.to(device)))}

    def export(self, path, model, config_sha256):
        with atomic_path(path) as tmp:
            torch.save({"model_state": model.state_dict(), "task": self.name, "config_sha256": config_sha256}, tmp)


def run(config_path: str, work_dir: str, overrides=(), sleep_after: int | None = None, resume=None):
    resolved = load_config(config_path, ToyTrainConfig, overrides)
    hook = None
    if sleep_after is not None:
        def hook(iteration: int) -> None:  # slow down after the checkpoint so a test can kill the run there
            if iteration >= sleep_after:
                time.sleep(3.0)
    return train(ToyTask(resolved.model), resolved.model, work_dir, resolved=resolved, resume=resume,
                 progress=False, on_iteration=hook)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("config")
    parser.add_argument("work_dir")
    parser.add_argument("overrides", nargs="*")
    parser.add_argument("--sleep-after", type=int)
    args = parser.parse_args(argv)
    run(args.config, args.work_dir, args.overrides, args.sleep_after)
    return 0


if __name__ == "__main__":
    sys.exit(main())
