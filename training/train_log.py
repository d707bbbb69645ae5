"""The per-iteration training log of a run folder and its loss curves (file names: :class:`training.sweep_layout.RunLayout`).

``train_log.jsonl`` holds one object per iteration, ``{"iteration", "epoch", "lr", "loss", <each named loss term>}``,
and ``train_log.csv`` the same rows (columns fixed by the first row: iteration, epoch, lr, loss, then the terms in
the task's order). Both are appended line by line as the run goes; a run resumed from its checkpoint first drops
the rows past the checkpoint's iteration (a killed run may have logged a few more), so no iteration appears twice.
``loss_curves.png`` (each loss term and the learning rate against the iteration, drawn with OpenCV) is rewritten at
every checkpoint and at the end. TensorBoard (``tensorboard: true`` in the train config; ``pip install
'amateur-drawings[tensorboard]'``) gets the same scalars under ``train/`` and the validation metrics under ``val/``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from pathlib import Path

import cv2
import numpy as np

from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import append_text, atomic_path, atomic_write_text, read_bounded_text
from amateur_drawings.viz.plots import BLACK, FONT, GREY
from training.sweep_layout import RunLayout

BASE_COLUMNS = ("iteration", "epoch", "lr", "loss")


class TensorBoardMissingError(AmateurDrawingsError):
    """``tensorboard: true`` in a train config, but the tensorboard package is not installed."""


def truncate_after(path: Path, iteration: int) -> None:
    """Keep the lines of a JSONL or CSV log whose ``iteration`` is at most ``iteration`` (and a CSV's header);
    a line cut short by a kill is dropped too."""
    if not path.is_file():
        return
    lines = read_bounded_text(path, "training log").splitlines()
    kept: list[str] = []
    if path.suffix == ".csv":
        if not lines:
            return
        kept.append(lines[0])
        width = len(next(csv.reader([lines[0]])))
        for line in lines[1:]:
            cells = next(csv.reader([line]), [])
            with contextlib.suppress(ValueError):
                if len(cells) == width and int(cells[0]) <= iteration:
                    kept.append(line)
    else:
        for line in lines:
            with contextlib.suppress(json.JSONDecodeError, AttributeError, TypeError):
                if json.loads(line).get("iteration", math.inf) <= iteration:
                    kept.append(line)
    atomic_write_text(path, "".join(line + "\n" for line in kept))


def read_train_log(path: Path) -> list[dict]:
    """The rows of a ``train_log.jsonl`` (unparsable lines skipped)."""
    rows = []
    if path.is_file():
        for line in read_bounded_text(path, "training log").splitlines():
            with contextlib.suppress(json.JSONDecodeError):
                rows.append(json.loads(line))
    return rows


class TrainLog:
    """Writes the per-iteration logs of one run (main process only; the others get ``enabled=False``)."""

    def __init__(self, files: RunLayout, enabled: bool = True, tensorboard: bool = False):
        self.files, self.enabled = files, enabled
        self.columns: list[str] | None = None
        self.tensorboard = None
        if enabled and tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:
                raise TensorBoardMissingError(
                    "train config: tensorboard: true, but the tensorboard package is not installed; "
                    "pip install 'amateur-drawings[tensorboard]' (or set tensorboard: false)") from None
            self.tensorboard = SummaryWriter(str(files.tensorboard))

    def resume(self, iteration: int) -> None:
        """Drop rows past ``iteration`` (the checkpoint a run resumes from)."""
        if self.enabled:
            truncate_after(self.files.train_log_jsonl, iteration)
            truncate_after(self.files.train_log_csv, iteration)

    def iteration(self, iteration: int, epoch: int, lr: float, losses: dict[str, float]) -> None:
        """Log one finished iteration: ``losses`` holds ``loss`` (the total) and the named terms."""
        if not self.enabled:
            return
        row = {"iteration": iteration, "epoch": epoch, "lr": lr, "loss": losses["loss"],
               **{k: v for k, v in losses.items() if k != "loss"}}
        append_text(self.files.train_log_jsonl, json.dumps(row) + "\n", sync=False)
        csv_path = self.files.train_log_csv
        if self.columns is None:
            if csv_path.is_file() and csv_path.stat().st_size:
                self.columns = next(csv.reader([csv_path.read_text(encoding="utf-8").splitlines()[0]]))
            else:
                self.columns = list(row)
                atomic_write_text(csv_path, ",".join(self.columns) + "\n")
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerow(["" if row.get(c) is None else row.get(c) for c in self.columns])
        append_text(csv_path, buffer.getvalue(), sync=False)
        if self.tensorboard is not None:
            for key, value in row.items():
                if key not in ("iteration", "epoch"):
                    self.tensorboard.add_scalar(f"train/{key}", value, iteration)

    def validation(self, iteration: int, metrics: dict[str, float]) -> None:
        if self.tensorboard is not None:
            for key, value in metrics.items():
                if isinstance(value, (int, float)) and value is not None:
                    self.tensorboard.add_scalar(f"val/{key}", value, iteration)

    def plot(self) -> Path | None:
        """Rewrite ``loss_curves.png`` from ``train_log.jsonl`` (None when nothing is logged yet)."""
        if not self.enabled:
            return None
        rows = read_train_log(self.files.train_log_jsonl)
        if not rows:
            return None
        return plot_loss_curves(rows, self.files.loss_curves)

    def close(self) -> None:
        if self.tensorboard is not None:
            self.tensorboard.close()


_COLORS = [(0, 0, 0), (200, 80, 0), (0, 140, 0), (0, 0, 220), (150, 0, 150), (0, 140, 200), (90, 90, 90)]  # BGR


def _nice_ticks(x_max: float, most: int = 6) -> list[float]:
    """0, step, 2 step, ... up to ``x_max``, the step 1, 2 or 5 times a power of ten, at most ``most`` ticks."""
    if x_max <= 0:
        return [0.0]
    for exponent in range(0, 12):
        for mantissa in (1, 2, 5):
            step = mantissa * 10.0**exponent
            if x_max / step < most:
                return [i * step for i in range(int(x_max // step) + 1)]
    return [0.0, x_max]


def _smoothed(values: np.ndarray, window: int) -> np.ndarray:
    """The running mean over ``window`` iterations (values as they are for ``window`` 1)."""
    if window <= 1:
        return values
    kernel = np.ones(window) / window
    padded = np.concatenate([np.full(window - 1, values[0]), values])
    return np.convolve(padded, kernel, mode="valid")


def _axes(image: np.ndarray, box: tuple[int, int, int, int], x_max: float, y_low: float, y_high: float,
          log_y: bool, title: str):
    """Grid, ticks and frame of a linear-x plot (``0..x_max``), y linear or log10; returns ``to_px(x, y)``."""
    left, top, right, bottom = box
    transform = (lambda v: math.log10(max(v, 1e-12))) if log_y else (lambda v: v)
    low, high = transform(y_low), transform(y_high)
    if high - low < 1e-12:
        low, high = low - (0.5 if log_y else abs(low) * 0.1 + 1e-6), high + (0.5 if log_y else abs(high) * 0.1 + 1e-6)

    def to_px(x: float, y: float) -> tuple[int, int]:
        px = left + x / max(x_max, 1e-12) * (right - left)
        py = bottom - (min(max(transform(y), low), high) - low) / (high - low) * (bottom - top)
        return int(round(px)), int(round(py))

    ticks = [10.0**e for e in range(math.floor(low), math.ceil(high) + 1)] if log_y else list(np.linspace(low, high, 5))
    for tick in ticks:
        if transform(tick) < low - 1e-9 or transform(tick) > high + 1e-9:
            continue
        _, y = to_px(0, tick)
        cv2.line(image, (left, y), (right, y), GREY, 1)
        cv2.putText(image, f"{tick:.3g}", (left - 58, y + 5), FONT, 0.4, BLACK, 1, cv2.LINE_AA)
    for tick in _nice_ticks(x_max):
        x, _ = to_px(tick, y_low)
        cv2.line(image, (x, top), (x, bottom), GREY, 1)
        cv2.putText(image, f"{tick:.0f}", (x - 12, bottom + 18), FONT, 0.4, BLACK, 1, cv2.LINE_AA)
    cv2.rectangle(image, (left, top), (right, bottom), BLACK, 1)
    cv2.putText(image, title, (left, top - 10), FONT, 0.5, BLACK, 1, cv2.LINE_AA)
    return to_px


def plot_loss_curves(rows: list[dict], path: Path, size_px: tuple[int, int] = (900, 440)) -> Path:
    """Two panels against the iteration: every loss term (log y) and the learning rate."""
    width, height = size_px
    image = np.full((height, width, 3), 255, np.uint8)
    iterations = np.array([row["iteration"] for row in rows], np.float64)
    names = ["loss"] + [k for k in rows[0] if k not in BASE_COLUMNS]
    x_max = float(iterations.max())
    half = int(width * 0.62)
    values = {name: np.array([row.get(name, np.nan) for row in rows], np.float64) for name in names}
    positive = np.concatenate([v[np.isfinite(v) & (v > 0)] for v in values.values()] or [np.ones(1)])
    if positive.size == 0:
        positive = np.ones(1)
    window = max(1, len(rows) // 100)  # long runs: the running mean, so the trend shows through the noise
    title = "training loss per iteration (log scale)" + (f", running mean of {window}" if window > 1 else "")
    bottom = height - 110
    to_px = _axes(image, (70, 35, half - 20, bottom), x_max, float(positive.min()), float(positive.max()), True, title)
    for number, name in enumerate(names):
        color = _COLORS[number % len(_COLORS)]
        keep = np.isfinite(values[name]) & (values[name] > 0)
        series = _smoothed(values[name][keep], window) if keep.any() else values[name][keep]
        points = np.array([to_px(x, y) for x, y in zip(iterations[keep], series)], np.int32)
        if len(points) > 1:
            cv2.polylines(image, [points], False, color, 2 if name == "loss" else 1, cv2.LINE_AA)
        elif len(points) == 1:
            cv2.circle(image, tuple(int(v) for v in points[0]), 3, color, -1)
        legend_x, legend_y = 70 + (number % 3) * 170, bottom + 60 + 18 * (number // 3)
        cv2.line(image, (legend_x, legend_y - 4), (legend_x + 20, legend_y - 4), color, 2)
        cv2.putText(image, name, (legend_x + 25, legend_y), FONT, 0.4, BLACK, 1, cv2.LINE_AA)
    lrs = np.array([row["lr"] for row in rows], np.float64)
    to_px = _axes(image, (half + 60, 35, width - 20, bottom), x_max, 0.0, float(lrs.max()) or 1.0, False,
                  "learning rate")
    points = np.array([to_px(x, y) for x, y in zip(iterations, lrs)], np.int32)
    if len(points) > 1:
        cv2.polylines(image, [points], False, _COLORS[1], 2, cv2.LINE_AA)
    cv2.putText(image, "iteration", (half // 2, bottom + 38), FONT, 0.45, BLACK, 1, cv2.LINE_AA)
    cv2.putText(image, "iteration", (half + (width - half) // 2, bottom + 38), FONT, 0.45, BLACK, 1, cv2.LINE_AA)
    with atomic_path(path, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"{path}: cv2.imwrite failed")
    return path
