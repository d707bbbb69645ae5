"""The training config: one root model, :class:`TrainConfig`, for the detector and the pose model.

``task`` is a discriminated union on ``task.name`` (``detector`` | ``pose``) holding part A's model configs, so a
typo in either section fails at load time with a suggestion. Everything else (data, optimizer, schedule, early
stopping, checkpoints) is shared by both tasks and read by the one trainer, :mod:`training.trainer`.

Learning rates are given for ``optimizer.lr_reference_batch`` (the paper's batch: 8 images for the detector, 512
crops for the pose model) and scaled linearly to the run's effective batch (Goyal et al.'s linear scaling rule,
mmengine's ``auto_scale_lr``): ``lr_used = lr * effective_batch / lr_reference_batch``.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import Field, model_validator

from amateur_drawings.config.base import StrictModel
from training.models.detector import DetectorConfig
from training.models.pose import PoseConfig


class DataConfig(StrictModel):
    """Where the images and labels are, which images to train on, and how they are batched.

    The training images are ``train_split`` (a split manifest written by ``amateur-drawings data split``), or,
    when it is not given, ``splits_dir/train_<train_size>.json``. Validation uses ``val_split`` (default
    ``splits_dir/val.json``) evaluated against ``val_annotations`` (default ``annotations``): the noisy run
    trains on user-accepted labels but is scored on the clean ones.
    """

    annotations: str
    images_dir: str
    val_annotations: str | None = None
    splits_dir: str | None = None
    train_size: int | None = Field(None, ge=1)
    train_split: str | None = None
    val_split: str | None = None
    #: Images (detector) or crops (pose) per process per forward pass.
    batch_size: int = Field(2, ge=1)
    #: Forward passes whose gradients are summed into one optimizer step (one iteration).
    accumulation_steps: int = Field(1, ge=1)
    num_workers: int = Field(0, ge=0)
    #: Images per process per forward pass at validation.
    val_batch_size: int = Field(2, ge=1)

    @model_validator(mode="after")
    def _train_images_named(self) -> "DataConfig":
        if self.train_split is None and (self.splits_dir is None or self.train_size is None):
            raise ValueError("give data.train_split, or data.splits_dir and data.train_size")
        if self.val_split is None and self.splits_dir is None:
            raise ValueError("give data.val_split or data.splits_dir")
        return self


class OptimizerConfig(StrictModel):
    name: Literal["sgd", "adam", "adamw"] = "sgd"
    #: Learning rate at an effective batch of ``lr_reference_batch``.
    lr: float = Field(0.02, gt=0)
    lr_reference_batch: int = Field(8, ge=1)
    #: False uses ``lr`` as is, whatever the batch.
    scale_lr: bool = True
    momentum: float = Field(0.9, ge=0)
    weight_decay: float = Field(1e-4, ge=0)
    #: Clip the gradients' global L2 norm (None: no clipping; mmdet's Mask R-CNN 1x has none).
    grad_clip_norm: float | None = Field(None, gt=0)


class ScheduleConfig(StrictModel):
    """mmcv's ``StepLrUpdaterHook`` with linear warm-up, stepped per iteration.

    ``lr(i) = lr * warmup(i) * gamma ** (number of step_epochs already reached)``, where warm-up rises linearly
    from ``warmup_ratio`` to 1 over ``warmup_iterations`` (mmcv: ``1 - (1 - i / n) * (1 - ratio)``).
    """

    epochs: int = Field(12, ge=1)
    #: Stop after this many iterations even if epochs remain (None: no cap). Small runs and tests.
    max_iterations: int | None = Field(None, ge=1)
    warmup_iterations: int = Field(500, ge=0)
    warmup_ratio: float = Field(0.001, gt=0, le=1)
    step_epochs: tuple[int, ...] = (8, 11)
    #: Further lr steps at these (0-based) iterations: a schedule that does not depend on the training set size,
    #: for fixed-iteration-budget runs (training-set-size sweeps at CPU scale).
    step_iterations: tuple[int, ...] = ()
    gamma: float = Field(0.1, gt=0)


class EvaluationConfig(StrictModel):
    #: Evaluate every N epochs (0: only by iterations) ...
    interval_epochs: int = Field(1, ge=0)
    #: ... and/or every N iterations (0: only by epochs). The last iteration is always evaluated.
    interval_iterations: int = Field(0, ge=0)


class EarlyStoppingConfig(StrictModel):
    """"Trained until convergence" (paper): stop when ``metric`` has not improved by ``min_delta`` for
    ``patience`` evaluations in a row; the best weights are kept in ``best.pth``."""

    enabled: bool = True
    #: A key of the task's validation metrics (default: its primary metric: bbox_mAP / keypoints_mAP).
    metric: str | None = None
    patience: int = Field(5, ge=1)
    min_delta: float = Field(0.0, ge=0)


class CheckpointConfig(StrictModel):
    #: Write ``latest.pth`` every N iterations (and at every epoch end).
    interval_iterations: int = Field(500, ge=1)


class DetectorTaskConfig(StrictModel):
    name: Literal["detector"] = "detector"
    #: The data pipeline resizes each image once to the model's own ``min_size`` / ``max_size`` (saves moving
    #: full-size masks to Mask R-CNN's resize), so the input size is set in one place, the model.
    model: DetectorConfig
    flip_prob: float = Field(0.5, ge=0, le=1)
    #: Train on the images without any figure too (the generator's blank and scenery pages, issue 20): they are
    #: the only examples that a sheet, a house or a sun is not a figure. Off, such images are left out
    #: (mmdetection's ``filter_empty_gt``).
    train_on_empty_images: bool = False


class PoseTaskConfig(StrictModel):
    name: Literal["pose"] = "pose"
    #: Crop size and heatmap stride are the model's (``model.input_size_wh``, ``model.heatmap_stride``).
    model: PoseConfig
    #: Gaussian sigma of the heatmap targets, in heatmap pixels (mmpose: 2).
    sigma: float = Field(2.0, gt=0)
    flip_prob: float = Field(0.5, ge=0, le=1)
    #: Fresh photo conditions on this share of the training crops (colour cast, low contrast, grey, blur, noise,
    #: JPEG: :func:`amateur_drawings.datasets.pose.photo_augment`; issue 20).
    photo_prob: float = Field(0.0, ge=0, le=1)
    #: Average the heatmaps of the crop and its mirror at validation (mmpose's flip test).
    flip_test: bool = True


TaskConfig = Annotated[Union[DetectorTaskConfig, PoseTaskConfig], Field(discriminator="name")]


class TrainConfig(StrictModel):
    task: TaskConfig
    data: DataConfig
    optimizer: OptimizerConfig = OptimizerConfig()
    schedule: ScheduleConfig = ScheduleConfig()
    evaluation: EvaluationConfig = EvaluationConfig()
    early_stopping: EarlyStoppingConfig = EarlyStoppingConfig()
    checkpoint: CheckpointConfig = CheckpointConfig()
    seed: int = 0
    #: "auto": cuda when available, else cpu. Under torchrun each process takes cuda:<LOCAL_RANK>.
    device: str = "auto"
    #: Log a metrics line every N iterations.
    log_interval: int = Field(10, ge=1)
    #: Cap torch's intra-op threads (None: torch's default). Shared machines.
    threads: int | None = Field(None, ge=1)
    #: Also write the training log to TensorBoard (RUN_DIR/tensorboard; needs ``pip install
    #: 'amateur-drawings[tensorboard]'``). train_log.jsonl/.csv and loss_curves.png are written either way.
    tensorboard: bool = False
