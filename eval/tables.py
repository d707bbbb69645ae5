"""The paper's Tables 1 and 2 and a three-panel figure from a sweep directory, beside the paper's own numbers.

Layout read (:class:`training.sweep_layout.SweepLayout`, the one the sweep writes): ``SWEEP_DIR/<task>/size_<n>/seed_<s>/`` and
``SWEEP_DIR/<task>/noisy/seed_<s>/`` with the run's ``results.json`` (``best_metrics``: ``bbox_mAP``, ``segm_mAP``,
``keypoints_mAP``). Table 2 reads ``success.json`` from the same run folders (any first-level folder, e.g.
``detector``, ``pose`` or ``success``), as the animation-success evaluation writes it::

    {"rates": {"detection": 0.93, "segmentation_maskrcnn": 0.25, "segmentation_image_processing": 0.42,
               "pose": 0.90, "all_stages_maskrcnn": 0.23, "all_stages_image_processing": 0.39},
     "num_images": 571}

rates are fractions in [0, 1], any subset of :data:`SUCCESS_KEYS`; the files of one (size, seed) are merged. When
no run has one, Table 2's columns read "not evaluated". Tables are mean ± standard deviation over seeds (ddof 1, 0
for one seed), as ``training.sweep.summarize`` computes them; the paper's numbers (real data, one run each) stand
in their own columns labelled "paper (real data)". The figure puts training set size on a log axis, so the
no-fine-tuning row (size 0) and the noisy row (177,666 user-accepted labels) are in the tables only.
"""

from __future__ import annotations

import csv
import io
import math
import os
from pathlib import Path

import cv2
import numpy as np

from amateur_drawings.util.fileio import atomic_path, atomic_write_text, read_json_file
from amateur_drawings.viz.plots import BLACK, FONT, draw_log_size_axes
from amateur_drawings.coco.evaluation import EvaluationError
from training.sweep import TABLE_COLUMNS, collect, summarize
from training.sweep_layout import NOISY, Run, SweepLayout, train_set_sort_key

SUCCESS_FILE = "success.json"
#: Table 2's columns: (title, key in success.json ``rates``).
SUCCESS_COLUMNS: tuple[tuple[str, str], ...] = (
    ("bbox success %", "detection"),
    ("segm success % (Mask R-CNN)", "segmentation_maskrcnn"),
    ("segm success % (image processing)", "segmentation_image_processing"),
    ("pose success %", "pose"),
    ("all stages % (Mask R-CNN seg.)", "all_stages_maskrcnn"),
    ("all stages % (image-processing seg.)", "all_stages_image_processing"),
)
SUCCESS_KEYS = tuple(key for _, key in SUCCESS_COLUMNS)
NOT_EVALUATED = "not evaluated"
PAPER_LABEL = "paper (real data)"

#: Paper, Table 1: validation mAP (bbox, segm, pose) by fine-tuning training set size; "0" is no fine-tuning
#: (pretrained COCO weights, figures scored as "person"), "noisy" the 177,666 user-accepted annotations.
PAPER_TABLE_1: dict[str, tuple[float, float, float]] = {
    "0": (0.06, 0.04, 0.09), "10": (0.27, 0.30, 0.34), "100": (0.51, 0.51, 0.76), "250": (0.58, 0.57, 0.80),
    "500": (0.69, 0.63, 0.82), "1000": (0.77, 0.68, 0.84), "1500": (0.80, 0.70, 0.85), "2000": (0.81, 0.71, 0.85),
    NOISY: (0.82, 0.49, 0.90),
}
#: Paper, Table 2: % animation-ready predictions on 571 in-the-wild images, in :data:`SUCCESS_COLUMNS` order. The
#: image-processing segmentation does not depend on training; the paper prints its 42.4 once (size 500) and a
#: ditto mark elsewhere, so it is repeated here.
PAPER_TABLE_2: dict[str, tuple[float, ...]] = {
    "0": (0.4, 0.0, 42.4, 0.6, 0.0, 0.0), "10": (27.1, 0.4, 42.4, 2.1, 0.0, 0.9),
    "100": (60.9, 6.4, 42.4, 54.1, 4.9, 19.4), "250": (62.2, 8.2, 42.4, 69.5, 6.4, 24.0),
    "500": (74.4, 14.5, 42.4, 77.4, 12.8, 30.5), "1000": (83.0, 19.4, 42.4, 83.0, 17.7, 34.7),
    "1500": (89.8, 20.3, 42.4, 87.4, 19.1, 37.7), "2000": (91.8, 22.7, 42.4, 89.5, 21.2, 38.9),
    "2500": (92.5, 24.7, 42.4, 90.2, 23.3, 39.4), NOISY: (92.5, 16.1, 42.4, 94.6, 16.1, 40.6),
}
PAPER_NOISY_SIZE = "177,666"


# --- Reading the sweep ---------------------------------------------------------------------------------------------


def discover_runs(sweep_dir: str | os.PathLike) -> list[Run]:
    """The training runs found in ``sweep_dir`` (finished or not), as :class:`training.sweep_layout.Run` records."""
    return SweepLayout(Path(sweep_dir)).runs()


def read_success(sweep_dir: str | os.PathLike) -> list[dict]:
    """One row per (train set, seed) with a ``success.json``: ``{"train_set", "seed", <rate key>: fraction}``."""
    merged: dict[tuple[str, int], dict] = {}
    for _, train_set, seed, path in SweepLayout(Path(sweep_dir)).folders():
        file = path / SUCCESS_FILE
        if not file.is_file():
            continue
        try:
            rates = read_json_file(file, "success record", EvaluationError)["rates"]
        except (KeyError, TypeError) as error:
            raise EvaluationError(f"{file}: expected {{\"rates\": {{...}}}} JSON: {error!r}") from None
        row = merged.setdefault((train_set, seed), {"train_set": train_set, "seed": seed})
        for key, value in rates.items():
            if key not in SUCCESS_KEYS:
                raise EvaluationError(f"{file}: rates.{key}: unknown; expected some of {', '.join(SUCCESS_KEYS)}")
            if not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
                raise EvaluationError(f"{file}: rates.{key}: {value!r} is not a fraction in [0, 1]")
            if key in row and not math.isclose(row[key], float(value)):
                raise EvaluationError(f"{file}: rates.{key}: {value} disagrees with another success.json of "
                                      f"train set {train_set} seed {seed} ({row[key]})")
            row[key] = float(value)
    return [merged[key] for key in sorted(merged, key=lambda k: (train_set_sort_key(k[0]), k[1]))]


def _mean_std(values: list[float]) -> tuple[float, float, int] | None:
    if not values:
        return None
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else 0.0, len(values)


def summarize_success(rows: list[dict]) -> list[dict]:
    """Mean ± std (over seeds, as percentages) of each success rate per train set."""
    summary = []
    for train_set in dict.fromkeys(row["train_set"] for row in rows):
        entry: dict = {"train_set": train_set}
        for key in SUCCESS_KEYS:
            entry[key] = _mean_std([100.0 * r[key] for r in rows if r["train_set"] == train_set and key in r])
        summary.append(entry)
    return summary


# --- Tables --------------------------------------------------------------------------------------------------------


def _label(train_set: str, paper: bool = False) -> str:
    if train_set == NOISY:
        return f"(noisy) {PAPER_NOISY_SIZE}" if paper else "(noisy) all but val"
    return "(no fine-tuning) 0" if train_set == "0" else train_set


def _cell(value, digits: int) -> str:
    return "—" if value is None else f"{value[0]:.{digits}f} ± {value[1]:.{digits}f} (n={value[2]})"


def _table(keys: list[tuple[str, str]], ours: dict[str, dict], paper: dict[str, tuple], evaluated: set[str],
           digits: int) -> tuple[list[dict], list[str]]:
    """CSV rows and markdown lines of one table: our mean/std/n per key, then the paper's value per key."""
    train_sets = sorted(set(ours) | set(paper), key=train_set_sort_key)
    header = ["train_set"]
    for _, key in keys:
        header += [f"{key}_mean", f"{key}_std", f"{key}_n"]
    header += [f"paper_{key}" for _, key in keys]
    rows, lines = [], [
        "| Fine-tuning training set size | " + " | ".join(f"ours: {title}" for title, _ in keys) + " | "
        + " | ".join(f"{PAPER_LABEL}: {title}" for title, _ in keys) + " |",
        "|---:|" + "---:|" * (2 * len(keys)),
    ]
    for train_set in train_sets:
        entry = ours.get(train_set, {})
        paper_values = paper.get(train_set)
        row: dict = {"train_set": train_set}
        cells, paper_cells = [], []
        for index, (_, key) in enumerate(keys):
            value = entry.get(key)
            if key not in evaluated:
                row.update({f"{key}_mean": NOT_EVALUATED, f"{key}_std": "", f"{key}_n": 0})
                cells.append(NOT_EVALUATED)
            else:
                row.update({f"{key}_mean": "" if value is None else value[0],
                            f"{key}_std": "" if value is None else value[1], f"{key}_n": 0 if value is None else value[2]})
                cells.append(_cell(value, digits) if train_set in ours else "not run")
            paper_value = None if paper_values is None else paper_values[index]
            row[f"paper_{key}"] = "" if paper_value is None else paper_value
            paper_cells.append("—" if paper_value is None else f"{paper_value:.{digits}f}")
        rows.append(row)
        lines.append(f"| {_label(train_set)} | " + " | ".join(cells) + " | " + " | ".join(paper_cells) + " |")
        if train_set == NOISY and NOISY in paper:
            lines[-1] = lines[-1].replace(f"| {_label(NOISY)} |", f"| {_label(NOISY)} (paper: {PAPER_NOISY_SIZE}) |")
    return [dict(zip(header, [r.get(h, "") for h in header])) for r in rows], lines


def _csv(rows: list[dict]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]) if rows else ["train_set"], lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def build_tables(sweep_dir: str | os.PathLike) -> dict:
    """Tables 1 and 2 of ``sweep_dir``: ``{"table1": (csv rows, markdown), "table2": ..., "summary": ...}``."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise EvaluationError(f"{sweep_dir}: sweep directory not found")
    runs = discover_runs(sweep_dir)
    map_summary = summarize(collect(runs)) if runs else []
    map_keys = [(title, key) for title, _, key in TABLE_COLUMNS]
    map_ours = {entry["train_set"]: entry for entry in map_summary}
    table1_rows, table1_lines = _table(map_keys, map_ours, PAPER_TABLE_1, {key for _, key in map_keys}, 3)

    success_summary = summarize_success(read_success(sweep_dir))
    success_ours = {entry["train_set"]: entry for entry in success_summary}
    evaluated = {key for entry in success_summary for key in SUCCESS_KEYS if entry[key] is not None}
    table2_rows, table2_lines = _table(list(SUCCESS_COLUMNS), success_ours, PAPER_TABLE_2, evaluated, 1)

    seeds = sorted({run.seed for run in runs})
    note = (f"Ours: mean ± standard deviation over seeds {seeds} (n = runs finished) on the data of `{sweep_dir}`; "
            f"{PAPER_LABEL}: the paper's single runs on the Amateur Drawings Dataset, which these synthetic-data numbers "
            "are not expected to match.")
    table1 = "\n".join(["# mAP [.5:.95] on the validation set by fine-tuning training set size (paper, Table 1)", "",
                        note, "", *table1_lines]) + "\n"
    missing = [title for title, key in SUCCESS_COLUMNS if key not in evaluated]
    success_note = ("" if not missing else
                    f"**Not evaluated**: {', '.join(missing)}: no run folder of this sweep has a `{SUCCESS_FILE}` with "
                    "these rates (run the animation-success evaluation on the sweep's models to fill them in).")
    table2 = "\n".join(["# Animation-ready predictions, % of images, by fine-tuning training set size (paper, Table 2)",
                        "", note, "", *([success_note, ""] if success_note else []), *table2_lines,
                        "", "The paper's image-processing segmentation (42.4%) does not depend on training; it is "
                        "printed once in the paper and repeated here."]) + "\n"
    return {"table1": (table1_rows, table1), "table2": (table2_rows, table2),
            "map_summary": map_summary, "success_summary": success_summary, "not_evaluated": missing}


def write_tables(sweep_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> dict[str, Path]:
    """Write ``table1.csv/.md``, ``table2.csv/.md`` and ``figure.png`` into ``out_dir`` (default SWEEP_DIR/tables)."""
    sweep_dir = Path(sweep_dir)
    out = Path(out_dir) if out_dir is not None else SweepLayout(sweep_dir).tables_dir
    tables = build_tables(sweep_dir)
    files = {}
    for name in ("table1", "table2"):
        rows, markdown = tables[name]
        files[f"{name}_csv"] = atomic_write_text(out / f"{name}.csv", _csv(rows))
        files[f"{name}_md"] = atomic_write_text(out / f"{name}.md", markdown)
    files["figure"] = plot_tables(tables["map_summary"], tables["success_summary"], out / "figure.png")
    return files


# --- Figure (OpenCV: matplotlib is not a dependency) ---------------------------------------------------------------

_FONT, _BLACK = FONT, BLACK
_COLORS = [(200, 80, 0), (0, 140, 0), (0, 0, 220), (150, 0, 150), (0, 140, 200), (90, 90, 90)]  # BGR


def _draw_panel(image: np.ndarray, box: tuple[int, int, int, int], title: str, y_label: str, y_max: float,
                series: list[tuple[str, list[tuple[int, float, float]], list[tuple[int, float]]]],
                sizes: list[int]) -> None:
    """One log-x panel in ``box`` (x0, y0, x1, y1): per series ours (solid, ±std bars), the paper's (thin, hollow)."""
    x0, y0, x1, y1 = box
    left, top, right, bottom = x0 + 55, y0 + 35, x1 - 10, y1 - 150
    to_px = draw_log_size_axes(image, (left, top, right, bottom), sizes, y_max=y_max, font_scale=0.4)
    cv2.putText(image, title, (left, y0 + 20), _FONT, 0.5, _BLACK, 1, cv2.LINE_AA)
    cv2.putText(image, "training set size (log)", (left + 40, bottom + 38), _FONT, 0.45, _BLACK, 1, cv2.LINE_AA)
    cv2.putText(image, y_label, (x0 + 5, top - 8), _FONT, 0.4, _BLACK, 1, cv2.LINE_AA)
    for number, (label, ours, paper) in enumerate(series):
        color = _COLORS[number % len(_COLORS)]
        pixels = [to_px(size, mean) for size, mean, _ in ours]
        for (size, mean, std), pixel in zip(ours, pixels):
            cv2.line(image, to_px(size, mean + std), to_px(size, mean - std), color, 1)
            cv2.circle(image, pixel, 4, color, -1, cv2.LINE_AA)
        if len(pixels) > 1:
            cv2.polylines(image, [np.asarray(pixels, np.int32)], False, color, 2, cv2.LINE_AA)
        paper_pixels = [to_px(size, value) for size, value in paper]
        for pixel in paper_pixels:
            cv2.circle(image, pixel, 4, color, 1, cv2.LINE_AA)
        if len(paper_pixels) > 1:
            cv2.polylines(image, [np.asarray(paper_pixels, np.int32)], False, color, 1, cv2.LINE_AA)
        legend_y = bottom + 62 + 17 * number
        cv2.line(image, (left, legend_y - 4), (left + 22, legend_y - 4), color, 2)
        cv2.circle(image, (left + 32, legend_y - 4), 4, color, 1, cv2.LINE_AA)
        cv2.putText(image, label, (left + 42, legend_y), _FONT, 0.38, _BLACK, 1, cv2.LINE_AA)


def plot_tables(map_summary: list[dict], success_summary: list[dict], path: str | os.PathLike,
                panel_size_px: tuple[int, int] = (440, 480)) -> Path:
    """Three panels against training set size (log x): mAP, per-stage success %, all-stage success %.

    Ours: filled dots, thick lines, ±std bars; the paper's (real data): hollow dots, thin lines, same colours.
    """
    path = Path(path)

    def ours(summary: list[dict], key: str, scale: float = 1.0) -> list[tuple[int, float, float]]:
        return [(int(e["train_set"]), e[key][0] * scale, e[key][1] * scale) for e in summary
                if e["train_set"] not in (NOISY, "0") and e.get(key) is not None]

    def paper(table: dict[str, tuple], index: int) -> list[tuple[int, float]]:
        return [(int(k), v[index]) for k, v in table.items() if k not in (NOISY, "0") and v[index] is not None]

    map_series = [(title, ours(map_summary, key), paper(PAPER_TABLE_1, index))
                  for index, (title, _, key) in enumerate(TABLE_COLUMNS)]
    stage_series = [(title.replace(" %", ""), ours(success_summary, key), paper(PAPER_TABLE_2, index))
                    for index, (title, key) in enumerate(SUCCESS_COLUMNS) if not key.startswith("all_stages")]
    all_series = [(title.replace(" %", ""), ours(success_summary, key), paper(PAPER_TABLE_2, index))
                  for index, (title, key) in enumerate(SUCCESS_COLUMNS) if key.startswith("all_stages")]
    sizes = sorted({s for group in (map_series, stage_series, all_series) for _, a, b in group
                    for s in [*(p[0] for p in a), *(p[0] for p in b)]}) or [10, 1000]

    width, height = panel_size_px
    image = np.full((height + 30, 3 * width, 3), 255, np.uint8)
    _draw_panel(image, (0, 0, width, height), "mAP [.5:.95] (Table 1)", "mAP", 1.0, map_series, sizes)
    _draw_panel(image, (width, 0, 2 * width, height), "per-stage success (Table 2)", "%", 100.0, stage_series, sizes)
    _draw_panel(image, (2 * width, 0, 3 * width, height), "all-stage success (Table 2)", "%", 100.0, all_series, sizes)
    cv2.putText(image, f"filled, thick: ours (mean +- std over seeds)   hollow, thin: {PAPER_LABEL}",
                (20, height + 18), _FONT, 0.45, _BLACK, 1, cv2.LINE_AA)
    with atomic_path(path, suffix=".png") as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"{path}: cv2.imwrite failed")
    return path


__all__ = ["NOT_EVALUATED", "PAPER_LABEL", "PAPER_TABLE_1", "PAPER_TABLE_2", "SUCCESS_COLUMNS", "SUCCESS_FILE",
           "SUCCESS_KEYS", "build_tables", "discover_runs", "plot_tables", "read_success", "summarize_success",
           "write_tables"]
