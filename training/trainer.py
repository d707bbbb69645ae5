"""The one trainer, for the detector and the pose model: an iteration-based loop over epochs that resumes exactly.

What a task supplies (:class:`Task`, see :mod:`training.tasks`): the model, the training dataset and its collate
function, the loss of one batch and the validation metrics. Everything else lives here and reads top to bottom in
:func:`train`:

* **Iterations.** One iteration is one optimizer step over ``data.accumulation_steps`` batches (gradient
  accumulation); the effective batch is ``batch_size * accumulation_steps * world_size``. An epoch is one pass over
  the training set; its last iteration may accumulate fewer batches, so no sample is dropped.
* **Determinism.** Model initialisation follows ``seed``; epoch ``e`` visits the samples in the order of
  ``DistributedSampler(seed=seed).set_epoch(e)``; the augmentation of a sample depends only on
  ``(seed, epoch, sample index)`` (torch's RNG is seeded per sample, inside ``fork_rng``), not on which worker
  loads it or on what ran before. So a run resumed mid-epoch sees the same batches, augmented the same way.
* **Checkpoints.** ``latest.pth`` is written atomically (``torch.save`` to a temporary file, ``os.replace``) every
  ``checkpoint.interval_iterations`` iterations and at every epoch end. It holds the model, optimizer, scheduler,
  iteration, epoch, the early-stopping state and every RNG state (torch, CUDA, numpy, python, per rank); the data
  order is a function of the epoch and the position in it. A run started in a work dir that holds ``latest.pth``
  continues from it, so killing a run (even with SIGKILL) and starting it again ends with the same weights as an
  uninterrupted run.
* **Stopping.** After ``schedule.epochs`` epochs (or ``schedule.max_iterations``), or when the validation metric
  has not improved for ``early_stopping.patience`` evaluations ("trained until convergence", paper). A non-finite
  loss stops the run with a :class:`TrainingError` naming the iteration; ``latest.pth`` stays the last good one.
* **Outputs** in the work dir (names: :class:`training.sweep_layout.RunLayout`): ``config.resolved.yaml``,
  ``environment.json``, ``metrics.jsonl`` (one JSON line per logged iteration and per evaluation),
  ``train_log.jsonl`` / ``train_log.csv`` (every iteration's lr and losses) and ``loss_curves.png``
  (:mod:`training.train_log`; TensorBoard too with ``tensorboard: true``), ``latest.pth``, ``best.pth`` (the best
  weights in the shared checkpoint format of :mod:`training.export`) and, when the run is over, ``results.json``.

The steps, in the order :func:`train` calls them: :func:`start_work_dir`, :func:`prepare_run`,
:func:`resume_from_checkpoint`, then :func:`train_one_epoch` (:func:`train_one_iteration`, :func:`evaluate`,
:func:`write_checkpoint` on their schedules) until done, and :func:`finish_run`.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import platform
import random
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any, Callable, Iterator, Protocol

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler
from amateur_drawings.util.progress import progress_bar

from amateur_drawings.config import ResolvedConfig, dump_resolved
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import append_jsonl, atomic_path, atomic_write_json, atomic_write_text, read_bounded_text
from training import distributed
from training.config import TrainConfig
from training.sweep_layout import RunLayout
from training.train_log import TrainLog
from training.weights import load_torch_file

logger = logging.getLogger(__name__)

# The run folder's file names (their one owner is training.sweep_layout.RunLayout).
CHECKPOINT_FILE = RunLayout.CHECKPOINT
BEST_FILE = RunLayout.BEST
METRICS_FILE = RunLayout.METRICS
RESULTS_FILE = RunLayout.RESULTS
ENVIRONMENT_FILE = RunLayout.ENVIRONMENT
CHECKPOINT_FORMAT = "amateur-drawings-train-state/1"


class TrainingError(AmateurDrawingsError):
    """Training cannot start or cannot go on (empty training set, non-finite loss, a work dir of another run)."""


class Task(Protocol):
    """What the trainer needs from a task (:mod:`training.tasks.detection`, :mod:`training.tasks.pose`)."""

    name: str
    #: The validation metric early stopping follows by default (``bbox_mAP``, ``keypoints_mAP``).
    primary_metric: str

    def build_model(self) -> nn.Module: ...

    def train_dataset(self) -> Dataset: ...

    def collate(self, samples: list) -> Any: ...

    def loss(self, model: nn.Module, batch: Any, device: torch.device) -> dict[str, torch.Tensor]:
        """Named loss terms of one batch; the trainer minimises their sum."""

    def evaluate(self, model: nn.Module, device: torch.device) -> dict[str, float]:
        """Validation metrics of ``model`` (in eval mode, under ``torch.no_grad``)."""

    def export(self, path: Path, model: nn.Module, config_sha256: str) -> None:
        """Write ``model``'s weights in the shared checkpoint format, atomically."""


@dataclass
class TrainResult:
    work_dir: Path
    status: str  # "finished" | "early_stopped"
    iteration: int
    epoch: int
    best_metric: float | None
    best_iteration: int | None
    best_metrics: dict[str, float] = field(default_factory=dict)
    last_metrics: dict[str, float] = field(default_factory=dict)


# --- Determinism -------------------------------------------------------------------------------------------------


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _sample_seed(seed: int, epoch: int, index: int, stream: int = 0) -> int:
    entropy = [abs(seed), stream, epoch, index]
    return int(np.random.SeedSequence(entropy).generate_state(1, dtype=np.uint64)[0] % 2**63)


class SeededSamples(Dataset):
    """``dataset[i]`` with torch's RNG seeded from ``(seed, epoch, i)``: augmentation independent of the loader."""

    def __init__(self, dataset: Dataset, seed: int, epoch: int):
        self.dataset, self.seed, self.epoch = dataset, seed, epoch

    def __len__(self) -> int:
        return len(self.dataset)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> Any:
        with torch.random.fork_rng(devices=[]):  # the caller's RNG (the model's dropout) is left as it was
            torch.manual_seed(_sample_seed(self.seed, self.epoch, index))
            return self.dataset[index]


class SkipSampler(Sampler):
    """The indices of ``sampler`` after the first ``skip``: the rest of an epoch that was interrupted."""

    def __init__(self, sampler: Sampler, skip: int):
        self.sampler, self.skip = sampler, skip

    def __iter__(self) -> Iterator[int]:
        return islice(iter(self.sampler), self.skip, None)

    def __len__(self) -> int:
        return max(0, len(self.sampler) - self.skip)  # type: ignore[arg-type]


def _worker_init(worker_id: int) -> None:
    # torch seeds each worker from the loader's generator; numpy and python follow it.
    worker_seed = torch.initial_seed() % 2**32
    np.random.seed(worker_seed)
    random.seed(worker_seed)


def _rng_state() -> dict:
    """Every RNG state as tensors and plain numbers, so the checkpoint loads with ``weights_only=True``."""
    numpy_kind, numpy_keys, numpy_pos, numpy_has_gauss, numpy_gauss = np.random.get_state()
    python_version, python_internal, python_gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": {"kind": str(numpy_kind), "keys": torch.from_numpy(np.asarray(numpy_keys, dtype=np.int64)),
                  "pos": int(numpy_pos), "has_gauss": int(numpy_has_gauss), "gauss": float(numpy_gauss)},
        "python": {"version": int(python_version), "internal": torch.tensor(python_internal, dtype=torch.int64),
                   "gauss": python_gauss},
    }


def _set_rng_state(state: dict) -> None:
    torch.set_rng_state(state["torch"])
    if state["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])
    numpy = state["numpy"]
    np.random.set_state((numpy["kind"], numpy["keys"].numpy().astype(np.uint32), numpy["pos"], numpy["has_gauss"],
                         numpy["gauss"]))
    python = state["python"]
    random.setstate((python["version"], tuple(int(v) for v in python["internal"].tolist()), python["gauss"]))


# --- Learning rate -----------------------------------------------------------------------------------------------


def scaled_lr(config: TrainConfig, effective_batch: int) -> float:
    """The linear scaling rule: ``lr * effective_batch / lr_reference_batch`` (``lr`` when scaling is off)."""
    optimizer = config.optimizer
    if not optimizer.scale_lr:
        return optimizer.lr
    return optimizer.lr * effective_batch / optimizer.lr_reference_batch


def lr_factor(iteration: int, iterations_per_epoch: int, config: TrainConfig) -> float:
    """mmcv's step schedule with linear warm-up, as a factor of the base lr at (0-based) ``iteration``."""
    schedule = config.schedule
    epoch = iteration // iterations_per_epoch
    steps = sum(epoch >= step for step in schedule.step_epochs) + sum(iteration >= s for s in schedule.step_iterations)
    factor = schedule.gamma ** steps
    if iteration < schedule.warmup_iterations:
        factor *= 1.0 - (1.0 - iteration / schedule.warmup_iterations) * (1.0 - schedule.warmup_ratio)
    return factor


def build_optimizer(config: TrainConfig, parameters: list[nn.Parameter], lr: float) -> torch.optim.Optimizer:
    options = config.optimizer
    if options.name == "sgd":
        return torch.optim.SGD(parameters, lr=lr, momentum=options.momentum, weight_decay=options.weight_decay)
    if options.name == "adam":
        return torch.optim.Adam(parameters, lr=lr, weight_decay=options.weight_decay)
    return torch.optim.AdamW(parameters, lr=lr, weight_decay=options.weight_decay)


# --- Work dir files ----------------------------------------------------------------------------------------------


def git_commit(cwd: Path | None = None) -> str | None:
    """The commit of the source tree, or None (no git, not a repository)."""
    try:
        result = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd or Path(__file__).resolve().parent, capture_output=True,
            text=True, timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return result.stdout.strip() or None if result.returncode == 0 else None


def environment_info() -> dict:
    import torchvision

    return {
        "python": sys.version.split()[0],
        "torch": torch.__version__,
        "torchvision": torchvision.__version__,
        "cuda": torch.version.cuda if torch.cuda.is_available() else None,
        "git_commit": git_commit(),
        "torch_threads": torch.get_num_threads(),
        "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS"),
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY"),
        "cpu_count": os.cpu_count(),
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "world_size": int(os.environ.get("WORLD_SIZE", "1")),
    }


def save_checkpoint(path: Path, state: dict) -> None:
    """``torch.save`` to a temporary file next to ``path``, then ``os.replace``: a kill leaves the old file."""
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def _truncate_metrics(path: Path, iteration: int) -> None:
    """Drop the metrics lines a killed run wrote after its last checkpoint (the resumed run writes them again)."""
    if not path.is_file():
        return
    kept = []
    for line in read_bounded_text(path, "metrics log", AmateurDrawingsError).splitlines():
        with contextlib.suppress(json.JSONDecodeError, AttributeError):
            if json.loads(line).get("iteration", 0) <= iteration:
                kept.append(line)
    atomic_write_text(path, "".join(line + "\n" for line in kept))


def _write_metrics(path: Path, enabled: bool, record: dict) -> None:
    """One line of ``metrics.jsonl`` (every ``log_interval`` iterations and every evaluation)."""
    if enabled:
        append_jsonl(path, record)


# --- The loop: named steps, read top to bottom in train() --------------------------------------------------------


def _improved(value: float, best: float | None, min_delta: float) -> bool:
    return best is None or value > best + min_delta


@dataclass
class TrainingRun:
    """Everything one training run holds between its steps (built by :func:`prepare_run`)."""

    task: Task
    config: TrainConfig
    files: RunLayout
    context: distributed.DistContext
    config_sha256: str
    model: nn.Module
    train_model: nn.Module  # the model, wrapped in DistributedDataParallel when distributed
    dataset: Dataset
    parameters: list[nn.Parameter]
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.LambdaLR
    sampler: DistributedSampler
    effective_batch: int
    base_lr: float
    batches_per_epoch: int
    iterations_per_epoch: int
    total_iterations: int
    metric_name: str
    log: TrainLog
    state: dict[str, Any] = field(default_factory=lambda: {
        "iteration": 0, "best_metric": None, "best_iteration": None, "bad_evaluations": 0, "best_metrics": {},
        "last_metrics": {}, "stopped": False})

    @property
    def device(self) -> torch.device:
        return self.context.device

    @property
    def done(self) -> bool:
        return self.state["iteration"] >= self.total_iterations or self.state["stopped"]


def start_work_dir(config: TrainConfig, files: RunLayout, resolved: ResolvedConfig | None, resume: bool | None):
    """Initialise the process group, check ``resume`` against the work dir, write the config and environment."""
    context = distributed.init_distributed(config.device)
    if config.threads is not None:
        torch.set_num_threads(config.threads)
    checkpoint_path = files.checkpoint
    if resume is False and checkpoint_path.exists():
        raise TrainingError(f"{checkpoint_path}: a checkpoint exists; resume, or use another --work-dir")
    if resume is True and not checkpoint_path.exists():
        raise TrainingError(f"{checkpoint_path}: --resume given, but there is no checkpoint to resume from")
    if context.is_main:
        files.root.mkdir(parents=True, exist_ok=True)
        if resolved is not None:
            dump_resolved(resolved, files.root)
        atomic_write_json(files.environment, environment_info(), indent=1)
    distributed.barrier(context)
    return context


def prepare_run(task: Task, config: TrainConfig, files: RunLayout, context, config_sha256: str) -> TrainingRun:
    """Model, data, optimizer and schedule. The seed fixes the initial weights (and DDP broadcasts rank 0's)."""
    device = context.device
    seed_everything(config.seed)
    model = task.build_model().to(device)
    dataset = task.train_dataset()
    if len(dataset) == 0:  # type: ignore[arg-type]
        raise TrainingError(f"task {task.name}: the training set is empty")
    parameters = [p for p in model.parameters() if p.requires_grad]
    if not parameters:
        raise TrainingError(f"task {task.name}: the model has no trainable parameters")
    data = config.data
    effective_batch = data.batch_size * data.accumulation_steps * context.world_size
    base_lr = scaled_lr(config, effective_batch)
    optimizer = build_optimizer(config, parameters, base_lr)
    sampler = DistributedSampler(
        dataset, num_replicas=context.world_size, rank=context.rank, shuffle=True, seed=config.seed, drop_last=False
    )
    batches_per_epoch = math.ceil(len(sampler) / data.batch_size)
    iterations_per_epoch = math.ceil(batches_per_epoch / data.accumulation_steps)
    total_iterations = config.schedule.epochs * iterations_per_epoch
    if config.schedule.max_iterations is not None:
        total_iterations = min(total_iterations, config.schedule.max_iterations)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda i: lr_factor(i, iterations_per_epoch, config))
    train_model: nn.Module = model
    if context.distributed:
        train_model = nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    return TrainingRun(
        task=task, config=config, files=files, context=context, config_sha256=config_sha256, model=model,
        train_model=train_model, dataset=dataset, parameters=parameters, optimizer=optimizer, scheduler=scheduler,
        sampler=sampler, effective_batch=effective_batch, base_lr=base_lr, batches_per_epoch=batches_per_epoch,
        iterations_per_epoch=iterations_per_epoch, total_iterations=total_iterations,
        metric_name=config.early_stopping.metric or task.primary_metric,
        log=TrainLog(files, enabled=context.is_main, tensorboard=config.tensorboard),
    )


def resume_from_checkpoint(run: TrainingRun) -> None:
    """Load ``latest.pth`` when the work dir has one: weights, optimizer, schedule, trainer state, RNG; the logs
    a killed run wrote after it are truncated (the resumed run writes those iterations again)."""
    checkpoint_path, context = run.files.checkpoint, run.context
    if not checkpoint_path.exists():
        return
    checkpoint = load_torch_file(checkpoint_path, what="training checkpoint")
    if checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise TrainingError(f"{checkpoint_path}: not a training checkpoint of this toolkit")
    if run.config_sha256 and checkpoint["config_sha256"] and checkpoint["config_sha256"] != run.config_sha256:
        raise TrainingError(
            f"{checkpoint_path}: written by a run of another config (sha256 {checkpoint['config_sha256'][:12]}, "
            f"this one {run.config_sha256[:12]}); use another --work-dir"
        )
    if checkpoint["world_size"] != context.world_size:
        raise TrainingError(
            f"{checkpoint_path}: written by {checkpoint['world_size']} process(es), resumed with "
            f"{context.world_size}; the data order would differ"
        )
    run.model.load_state_dict(checkpoint["model"])
    run.optimizer.load_state_dict(checkpoint["optimizer"])
    run.scheduler.load_state_dict(checkpoint["scheduler"])
    run.state = checkpoint["trainer"]
    _set_rng_state(checkpoint["rng"][context.rank])
    if context.is_main:
        _truncate_metrics(run.files.metrics, run.state["iteration"])
        run.log.resume(run.state["iteration"])
        logger.info("resumed from %s at iteration %d", checkpoint_path, run.state["iteration"])


def write_checkpoint(run: TrainingRun) -> None:
    """``latest.pth`` (every process's RNG gathered; rank 0 writes), then ``loss_curves.png``."""
    state, context, data = run.state, run.context, run.config.data
    epoch_now, in_epoch_now = divmod(state["iteration"], run.iterations_per_epoch)
    rng_states = distributed.all_gather_object(context, _rng_state())
    if context.is_main:
        save_checkpoint(run.files.checkpoint, {
            "format": CHECKPOINT_FORMAT,
            "task": run.task.name,
            "config_sha256": run.config_sha256,
            "world_size": context.world_size,
            "iterations_per_epoch": run.iterations_per_epoch,
            "model": run.model.state_dict(),
            "optimizer": run.optimizer.state_dict(),
            "scheduler": run.scheduler.state_dict(),
            "trainer": dict(state),
            # Where the data stream stands: the epoch's order is DistributedSampler(seed).set_epoch(epoch).
            "data_position": {"epoch": epoch_now, "batches_done_in_epoch": min(
                run.batches_per_epoch, in_epoch_now * data.accumulation_steps)},
            "rng": rng_states,
        })
        run.log.plot()
    distributed.barrier(context)


def evaluate(run: TrainingRun) -> None:
    """Validation metrics (rank 0, broadcast), ``best.pth`` when the metric improved, the early-stopping state."""
    state, context, task, device = run.state, run.context, run.task, run.device
    results = None
    if context.is_main:
        run.model.eval()
        with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []), torch.no_grad():
            results = {key: float(value) for key, value in task.evaluate(run.model, device).items()}
        run.model.train()
    results = distributed.broadcast_object(context, results)
    if run.metric_name not in results:
        raise TrainingError(
            f"early_stopping.metric {run.metric_name!r} is not a validation metric of task {task.name} "
            f"(it reports {', '.join(sorted(results))})"
        )
    early = run.config.early_stopping
    state["last_metrics"] = results
    value = results[run.metric_name]
    if _improved(value, state["best_metric"], early.min_delta):
        state.update(best_metric=value, best_iteration=state["iteration"], best_metrics=results, bad_evaluations=0)
        if context.is_main:
            task.export(run.files.best, run.model, run.config_sha256)
    else:
        state["bad_evaluations"] += 1
        if early.enabled and state["bad_evaluations"] >= early.patience:
            state["stopped"] = True
    _write_metrics(run.files.metrics, context.is_main, {
        "kind": "val", "iteration": state["iteration"], "epoch": state["iteration"] / run.iterations_per_epoch,
        **results, f"best_{run.metric_name}": state["best_metric"]})
    run.log.validation(state["iteration"], results)


def train_one_iteration(run: TrainingRun, batches: Iterator, epoch: int, in_epoch: int) -> tuple[dict, float, float]:
    """One optimizer step over up to ``data.accumulation_steps`` batches; returns (the mean loss terms, with their
    total as ``loss``; the lr the step used; seconds spent waiting for data)."""
    data, context = run.config.data, run.context
    iteration = run.state["iteration"] + 1  # 1-based: the iteration this step completes
    steps = min(data.accumulation_steps, run.batches_per_epoch - in_epoch * data.accumulation_steps)
    run.optimizer.zero_grad(set_to_none=True)
    sums: dict[str, float] = {}
    data_time = 0.0
    for step in range(steps):
        fetch = time.perf_counter()
        batch = next(batches)
        data_time += time.perf_counter() - fetch
        sync = contextlib.nullcontext()
        if context.distributed and step < steps - 1:
            sync = run.train_model.no_sync()  # type: ignore[operator]
        with sync:
            losses = run.task.loss(run.train_model, batch, run.device)
            total = sum(losses.values())
            bad = not bool(torch.isfinite(total.detach()))
            if distributed.any_rank(context, bad):
                checkpoint_path = run.files.checkpoint
                last = (f"{checkpoint_path} (iteration {run.state['iteration']})"
                        if checkpoint_path.exists() else "none written yet")
                terms = ", ".join(f"{k}={float(v.detach()):.4g}" for k, v in losses.items())
                raise TrainingError(
                    f"iteration {iteration} (epoch {epoch}): non-finite loss ({terms}); stopped. "
                    f"Last good checkpoint: {last}. Lower optimizer.lr or check the data"
                )
            (total / steps).backward()
        for key, value in losses.items():
            sums[key] = sums.get(key, 0.0) + float(value.detach()) / steps
        sums["loss"] = sums.get("loss", 0.0) + float(total.detach()) / steps
    if run.config.optimizer.grad_clip_norm is not None:
        nn.utils.clip_grad_norm_(run.parameters, run.config.optimizer.grad_clip_norm)
    lr = run.optimizer.param_groups[0]["lr"]
    run.optimizer.step()
    run.scheduler.step()
    run.state["iteration"] = iteration
    return sums, lr, data_time


def _epoch_loader(run: TrainingRun, epoch: int, in_epoch: int) -> DataLoader:
    """The rest of epoch ``epoch`` from its iteration ``in_epoch`` on, in the epoch's deterministic order."""
    data, config = run.config.data, run.config
    run.sampler.set_epoch(epoch)
    generator = torch.Generator().manual_seed(_sample_seed(config.seed, epoch, run.context.rank, stream=1))
    return DataLoader(
        SeededSamples(run.dataset, config.seed, epoch), batch_size=data.batch_size,
        sampler=SkipSampler(run.sampler, in_epoch * data.accumulation_steps * data.batch_size),
        collate_fn=run.task.collate, num_workers=data.num_workers, worker_init_fn=_worker_init,
        generator=generator, drop_last=False,
    )


def train_one_epoch(run: TrainingRun, bar, on_iteration: Callable[[int], None] | None = None) -> None:
    """The iterations left in the current epoch, with logging, evaluation and checkpoints on their schedules;
    returns early after the last iteration or when early stopping triggers."""
    config, evaluation = run.config, run.config.evaluation
    epoch, in_epoch = divmod(run.state["iteration"], run.iterations_per_epoch)
    batches = iter(_epoch_loader(run, epoch, in_epoch))
    for in_epoch in range(in_epoch, run.iterations_per_epoch):
        started = time.perf_counter()
        sums, lr, data_time = train_one_iteration(run, batches, epoch, in_epoch)
        iteration = run.state["iteration"]
        bar.update(1)
        run.log.iteration(iteration, epoch, lr, sums)
        if iteration % config.log_interval == 0 or iteration == 1 or iteration == run.total_iterations:
            _write_metrics(run.files.metrics, run.context.is_main, {
                "kind": "train", "iteration": iteration, "epoch": epoch, "lr": lr,
                "effective_batch": run.effective_batch, **sums, "time_s": time.perf_counter() - started,
                "data_time_s": data_time})
            bar.set_postfix(loss=f"{sums['loss']:.4f}", lr=f"{lr:.3g}")
        epoch_end = in_epoch == run.iterations_per_epoch - 1
        last = iteration >= run.total_iterations
        finished_epoch = (iteration // run.iterations_per_epoch) if epoch_end else None
        if (last or (evaluation.interval_iterations and iteration % evaluation.interval_iterations == 0)
                or (epoch_end and evaluation.interval_epochs and finished_epoch % evaluation.interval_epochs == 0)):
            evaluate(run)
        if epoch_end or last or run.state["stopped"] or iteration % config.checkpoint.interval_iterations == 0:
            write_checkpoint(run)
        if on_iteration is not None:
            on_iteration(iteration)
        if last or run.state["stopped"]:
            break


def finish_run(run: TrainingRun) -> TrainResult:
    """The final ``loss_curves.png`` and ``results.json`` (written last: the run is over)."""
    state = run.state
    status = "early_stopped" if state["stopped"] else "finished"
    result = TrainResult(
        work_dir=run.files.root, status=status, iteration=state["iteration"],
        epoch=state["iteration"] // run.iterations_per_epoch, best_metric=state["best_metric"],
        best_iteration=state["best_iteration"], best_metrics=state["best_metrics"],
        last_metrics=state["last_metrics"],
    )
    if run.context.is_main:
        run.log.plot()
        atomic_write_json(run.files.results, {
            "task": run.task.name, "status": status, "iteration": result.iteration, "epoch": result.epoch,
            "metric": run.metric_name, "best_metric": result.best_metric, "best_iteration": result.best_iteration,
            "best_metrics": result.best_metrics, "last_metrics": result.last_metrics,
            "effective_batch": run.effective_batch, "lr": run.base_lr, "config_sha256": run.config_sha256,
        }, indent=1)
        logger.info("%s: %s at iteration %d; %s best %s (iteration %s)", run.files.root, status, result.iteration,
                    run.metric_name, result.best_metric, result.best_iteration)
    distributed.barrier(run.context)
    return result


def train(
    task: Task,
    config: TrainConfig,
    work_dir: str | os.PathLike,
    resolved: ResolvedConfig | None = None,
    resume: bool | None = None,
    progress: bool = True,
    on_iteration: Callable[[int], None] | None = None,
) -> TrainResult:
    """Train ``task`` by ``config`` in ``work_dir``.

    ``resume``: None continues from ``work_dir/latest.pth`` when it exists; True requires it; False starts over
    (an existing checkpoint is an error: choose another work dir or delete it). ``on_iteration(i)`` is called after
    each finished iteration ``i`` (benchmarks, tests).
    """
    files = RunLayout(Path(work_dir))
    context = start_work_dir(config, files, resolved, resume)
    run = prepare_run(task, config, files, context, resolved.sha256 if resolved is not None else "")
    resume_from_checkpoint(run)
    if context.is_main:
        logger.info(
            "train %s: %d samples, %d iterations/epoch, %d iterations; effective batch %d (%d x %d accumulation "
            "x %d process(es)), lr %g; work dir %s", task.name, len(run.dataset), run.iterations_per_epoch,
            run.total_iterations, run.effective_batch, config.data.batch_size, config.data.accumulation_steps,
            context.world_size, run.base_lr, files.root,
        )
    run.model.train()
    bar = progress_bar(total=run.total_iterations, initial=run.state["iteration"], desc=f"train {task.name}",
                       unit="it", disable=not (progress and context.is_main), dynamic_ncols=True)
    try:
        while not run.done:
            train_one_epoch(run, bar, on_iteration)
    finally:
        bar.close()
        run.log.close()
    return finish_run(run)
