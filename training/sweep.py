"""The training-set-size experiment (paper, Section 6, Table 1): sizes x seeds x {detector, pose}, plus a noisy row.

Every run is one ordinary training run (:func:`training.trainer.train`) in its own work dir,
``SWEEP_DIR/<task>/size_<n>/seed_<s>/`` (the noisy row: ``SWEEP_DIR/<task>/noisy/seed_<s>/``; the layout's one
owner is :class:`training.sweep_layout.SweepLayout`), built from the task's
train config plus the sweep's data, size and seed. A run whose ``results.json`` exists is skipped; a half-done one
resumes from its checkpoint, so the whole sweep can be killed and started again at any point.

The nested splits come from ``splits_dir`` or are drawn into ``SWEEP_DIR/splits`` with
:func:`amateur_drawings.dataset_tools.splits.make_splits` (same val set for every run; each smaller training set
inside every larger one). The noisy row trains on ``noisy_annotations`` (the "user-accepted" labels) over ``noisy_pool`` (every
image but val) and is scored on the clean val labels, as in the paper.

:func:`gather` writes ``results.csv`` (one row per size and seed), ``results.md`` (Table 1's columns, mean and
standard deviation over seeds) and ``map_vs_size.png`` (mAP against training set size, log x).
"""

from __future__ import annotations

import csv
import io
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Literal

import cv2
import numpy as np
from pydantic import Field, field_validator

from amateur_drawings.config import ResolvedConfig, StrictModel, dump_resolved, load_config
from amateur_drawings.config.shipped import resolve_config_path
from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import atomic_path, atomic_write_text, read_json_file
from amateur_drawings.viz.plots import BLACK, FONT, draw_log_size_axes
from amateur_drawings.dataset_tools.splits import SplitConfig
from training import TASKS
from training.sweep_layout import NOISY, Run, SweepLayout, train_set_sort_key

logger = logging.getLogger(__name__)

#: Table 1's columns: (column title, task, metric key in the run's results.json best_metrics).
TABLE_COLUMNS = (("bbox mAP", "detector", "bbox_mAP"), ("segm mAP", "detector", "segm_mAP"),
                 ("pose mAP", "pose", "keypoints_mAP"))


class SweepTaskConfig(StrictModel):
    #: A train config (configs/train/*.yaml); the sweep sets its data paths, train size and seed.
    config: str
    overrides: tuple[str, ...] = ()


class SyntheticDataConfig(StrictModel):
    """Write the synthetic dataset first when ``annotations`` does not exist yet (CPU-scale sweeps)."""

    num_images: int = Field(48, ge=2)
    seed: int = 0
    image_long_side_px: int = Field(128, ge=64)
    workers: int = Field(1, ge=1)


class SweepConfig(StrictModel):
    tasks: dict[Literal["detector", "pose"], SweepTaskConfig]
    sizes: tuple[int, ...] = (10, 100, 250, 500, 1000, 1500, 2000)
    seeds: tuple[int, ...] = (0,)
    annotations: str
    images_dir: str
    #: The user-accepted labels of the noisy row (None: no noisy row).
    noisy_annotations: str | None = None
    #: Split manifests to use (None: drawn into SWEEP_DIR/splits by ``splits``).
    splits_dir: str | None = None
    #: How the splits are drawn when ``splits_dir`` is None; ``train_sizes`` is taken from ``sizes``.
    splits: SplitConfig = SplitConfig()
    synthetic: SyntheticDataConfig | None = None
    #: False: once a run has written its results.json, delete its training state (latest.pth: weights, optimizer,
    #: RNG; needed only to resume) and keep best.pth (the best weights, what export reads). Unfinished runs keep
    #: theirs, so a killed sweep still resumes.
    keep_training_state: bool = True

    @field_validator("sizes", "seeds")
    @classmethod
    def _not_empty(cls, values: tuple[int, ...]) -> tuple[int, ...]:
        if not values:
            raise ValueError("give at least one value")
        return tuple(sorted(set(values)))


def _value(value) -> str:
    return json.dumps(value)  # JSON is YAML: paths with any character survive the override parser


def plan(config: SweepConfig, sweep_dir: Path) -> list[Run]:
    layout = SweepLayout(sweep_dir)
    runs = []
    for task in (t for t in TASKS if t in config.tasks):
        sizes: list[int | str] = [*config.sizes] + ([NOISY] if config.noisy_annotations else [])
        for size in sizes:
            for seed in config.seeds:
                runs.append(layout.run(task, size, seed))
    return runs


def run_overrides(config: SweepConfig, run: Run, splits_dir: Path) -> list[str]:
    task = config.tasks[run.task]  # type: ignore[index]
    overrides = [*task.overrides, f"data.images_dir={_value(config.images_dir)}",
                 f"data.splits_dir={_value(str(splits_dir))}", f"seed={run.seed}"]
    if run.size == NOISY:
        overrides += [f"data.annotations={_value(config.noisy_annotations)}",
                      f"data.val_annotations={_value(config.annotations)}",
                      f"data.train_split={_value(str(splits_dir / 'noisy_pool.json'))}"]
    else:
        overrides += [f"data.annotations={_value(config.annotations)}", f"data.train_size={run.size}"]
    return overrides


def ensure_data(config: SweepConfig, sweep_dir: Path) -> Path:
    """Write the synthetic data (when asked and missing) and the splits (when not given); return the splits dir."""
    annotations = Path(config.annotations)
    if not annotations.is_file() and config.synthetic is not None:
        from amateur_drawings.synth import SynthConfig, write_dataset

        synthetic = config.synthetic
        synth_config = SynthConfig.model_validate({"photo": {"image_long_side_px": synthetic.image_long_side_px}})
        written = write_dataset(annotations.parent, synthetic.num_images, seed=synthetic.seed,
                                workers=synthetic.workers, config=synth_config, noisy=True, progress=False)
        if written != annotations:
            raise ConfigError(f"synthetic data is written to {written}; set annotations to that path")
    if config.splits_dir is not None:
        return Path(config.splits_dir)
    splits_dir = SweepLayout(sweep_dir).splits_dir
    if not (splits_dir / "index.json").is_file():
        from amateur_drawings.coco import load_coco
        from amateur_drawings.dataset_tools.splits import make_splits, write_splits

        dataset = load_coco(annotations)
        split_config = config.splits.model_copy(update={"train_sizes": config.sizes})
        write_splits(make_splits(dataset.image_ids, split_config), splits_dir, source=str(annotations))
    return splits_dir


def _train_one(train_config: Path, overrides: list[str], work_dir: Path, progress: bool):
    from training.config import TrainConfig
    from training.tasks import build_task
    from training.trainer import train

    resolved = load_config(train_config, TrainConfig, overrides)
    return train(build_task(resolved.model), resolved.model, work_dir, resolved=resolved, progress=progress)


def run_sweep(
    resolved: ResolvedConfig[SweepConfig],
    sweep_dir: str | os.PathLike,
    progress: bool = True,
    train_one: Callable[[Path, list[str], Path, bool], object] = _train_one,
) -> dict[str, Path]:
    """Run every planned run not finished yet, then :func:`gather`; returns the result files."""
    config, sweep_dir = resolved.model, Path(sweep_dir)
    sweep_dir.mkdir(parents=True, exist_ok=True)
    dump_resolved(resolved, sweep_dir)
    splits_dir = ensure_data(config, sweep_dir)
    runs = plan(config, sweep_dir)
    for number, run in enumerate(runs, 1):
        if run.files.results.is_file():
            logger.info("[%d/%d] %s size %s seed %d: finished, skipped", number, len(runs), run.task, run.size, run.seed)
            continue
        logger.info("[%d/%d] %s size %s seed %d -> %s", number, len(runs), run.task, run.size, run.seed, run.work_dir)
        task = config.tasks[run.task]  # type: ignore[index]
        train_one(resolve_config_path(task.config), run_overrides(config, run, splits_dir), run.work_dir, progress)
        if not config.keep_training_state:
            prune_training_state(run)
    if not config.keep_training_state:
        for run in runs:  # runs finished by an earlier invocation that kept theirs
            prune_training_state(run)
    return gather(sweep_dir, runs)


def run_sweep_file(
    config_path: str | os.PathLike, sweep_dir: str | os.PathLike, overrides: tuple[str, ...] | list[str] = (),
    progress: bool = True,
) -> dict[str, Path]:
    """:func:`run_sweep` of a sweep config file (``configs/sweep/*.yaml``) with ``--set`` style ``overrides``."""
    return run_sweep(load_config(config_path, SweepConfig, list(overrides)), sweep_dir, progress=progress)


def prune_training_state(run: Run) -> bool:
    """Delete ``run``'s ``latest.pth`` when the run is over (``results.json`` and ``best.pth`` written); True if
    one was deleted. A run without results keeps it: it is what the run resumes from."""
    files = run.files
    state = files.checkpoint
    if not files.results.is_file() or not files.best.is_file() or not state.exists():
        return False
    state.unlink()
    logger.info("%s: run finished, training state deleted (keep_training_state: false)", state)
    return True


@dataclass(frozen=True)
class BestRun:
    task: str
    size: int
    seed: int
    checkpoint: Path  # the run's best.pth (model checkpoint format of training.models)
    metric: str
    value: float


def best_checkpoints(sweep_dir: str | os.PathLike, config: SweepConfig | None = None) -> dict[str, BestRun]:
    """Per task, the run to export from a (finished or partial) sweep: the largest training set with a finished
    run, and among its seeds the best validation metric (bbox mAP / keypoints mAP). Noisy runs are not chosen.

    ``config`` defaults to the sweep's own ``config.resolved.yaml``. Export a choice with
    ``training.export.export_checkpoint(best.checkpoint, out_path)``."""
    sweep_dir = Path(sweep_dir)
    if config is None:
        config = load_config(SweepLayout(sweep_dir).resolved_config, SweepConfig).model
    chosen: dict[str, BestRun] = {}
    for run in plan(config, sweep_dir):
        results = _read_results(run)
        checkpoint = run.files.best
        if run.size == NOISY or results is None or results.get("best_metric") is None or not checkpoint.is_file():
            continue
        candidate = BestRun(run.task, int(run.size), run.seed, checkpoint, results["metric"],
                            float(results["best_metric"]))
        current = chosen.get(run.task)
        if current is None or (candidate.size, candidate.value) > (current.size, current.value):
            chosen[run.task] = candidate
    return chosen


# --- Results -----------------------------------------------------------------------------------------------------


def _read_results(run: Run) -> dict | None:
    path = run.files.results
    if not path.is_file():
        return None
    return read_json_file(path, "run results", ConfigError)


def collect(runs: list[Run]) -> list[dict]:
    """One row per (size, seed): Table 1's metrics from the finished runs (None where a run is missing)."""
    rows: dict[tuple, dict] = {}
    for run in runs:
        row = rows.setdefault((run.size, run.seed), {"train_set": str(run.size), "seed": run.seed,
                                                     **{key: None for _, _, key in TABLE_COLUMNS}})
        results = _read_results(run)
        if results is None:
            continue
        for _, task, key in TABLE_COLUMNS:
            if task == run.task:
                row[key] = results["best_metrics"].get(key)
    return [rows[key] for key in sorted(rows, key=lambda k: (train_set_sort_key(k[0]), k[1]))]


def summarize(rows: list[dict]) -> list[dict]:
    """Mean and standard deviation (over seeds, ddof 1; 0 for one seed) of each metric per training set."""
    summary = []
    for train_set in dict.fromkeys(row["train_set"] for row in rows):
        entry: dict = {"train_set": train_set}
        for _, _, key in TABLE_COLUMNS:
            values = [row[key] for row in rows if row["train_set"] == train_set and row[key] is not None]
            entry[key] = (float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else 0.0,
                          len(values)) if values else None
        summary.append(entry)
    return summary


def _markdown(summary: list[dict], seeds: int) -> str:
    lines = [
        "# mAP on the validation set against fine-tuning training set size (paper, Table 1)",
        "",
        f"Mean ± standard deviation over seeds (up to {seeds}); n = runs finished.",
        "",
        "| Fine-tuning training set size | " + " | ".join(title for title, _, _ in TABLE_COLUMNS) + " |",
        "|---:|" + "---:|" * len(TABLE_COLUMNS),
    ]
    for entry in summary:
        cells = []
        for _, _, key in TABLE_COLUMNS:
            value = entry[key]
            cells.append("—" if value is None else f"{value[0]:.3f} ± {value[1]:.3f} (n={value[2]})")
        name = f"({NOISY}) all but val" if entry["train_set"] == NOISY else entry["train_set"]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_map_vs_size(summary: list[dict], path: Path, size_px: tuple[int, int] = (720, 480)) -> Path:
    """mAP (mean, with ±std bars) against training set size on a log x axis, drawn with OpenCV."""
    width, height = size_px
    left, right, top, bottom = 70, 150, 30, 60
    image = np.full((height, width, 3), 255, np.uint8)
    points = [(int(e["train_set"]), e) for e in summary if e["train_set"] != NOISY]
    sizes = [size for size, _ in points] or [1, 10]
    to_px = draw_log_size_axes(image, (left, top, width - right, height - bottom), sizes)
    font, black = FONT, BLACK
    cv2.putText(image, "fine-tuning training set size (log)", (left + 60, height - 15), font, 0.5, black, 1, cv2.LINE_AA)
    cv2.putText(image, "mAP", (left - 45, top - 12), font, 0.5, black, 1, cv2.LINE_AA)
    colors = {"bbox_mAP": (200, 80, 0), "segm_mAP": (0, 140, 0), "keypoints_mAP": (0, 0, 220)}  # BGR
    for number, (title, _, key) in enumerate(TABLE_COLUMNS):
        color = colors[key]
        series = [(size, entry[key]) for size, entry in points if entry[key] is not None]
        pixels = [to_px(size, mean) for size, (mean, _, _) in series]
        for (size, (mean, std, _)), pixel in zip(series, pixels):
            cv2.line(image, to_px(size, min(1.0, mean + std)), to_px(size, max(0.0, mean - std)), color, 1)
            cv2.circle(image, pixel, 4, color, -1, cv2.LINE_AA)
        if len(pixels) > 1:
            cv2.polylines(image, [np.asarray(pixels, np.int32)], False, color, 2, cv2.LINE_AA)
        legend_y = top + 20 + 25 * number
        cv2.line(image, (width - right + 15, legend_y - 4), (width - right + 40, legend_y - 4), color, 2)
        cv2.putText(image, title, (width - right + 45, legend_y), font, 0.45, black, 1, cv2.LINE_AA)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"{path}: cv2.imwrite failed")
    return path


def gather(sweep_dir: str | os.PathLike, runs: list[Run]) -> dict[str, Path]:
    layout = SweepLayout(sweep_dir)
    rows = collect(runs)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["train_set", "seed", *(key for _, _, key in TABLE_COLUMNS)],
                            lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: ("" if v is None else v) for k, v in row.items()} for row in rows)
    summary = summarize(rows)
    seeds = len({row["seed"] for row in rows})
    return {
        "csv": atomic_write_text(layout.results_csv, buffer.getvalue()),
        "markdown": atomic_write_text(layout.results_md, _markdown(summary, seeds)),
        "plot": plot_map_vs_size(summary, layout.map_plot),
    }
