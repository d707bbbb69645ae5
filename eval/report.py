"""The reproduction report of a finished sweep: ``amateur-drawings report SWEEP_DIR --out REPORT.html``.

One markdown document, rendered also as static HTML, with its images in ``<REPORT>_files/`` beside it (viewable
from disk, no server):

- the paper's Table 1 (mAP by training-set size) and Table 2 (animation-ready %) with ours beside the paper's own
  numbers, labelled as the paper's (its real data, one run each) — :func:`eval.tables.build_tables`;
- the three-panel figure (mAP, per-stage success, all-stage success against training-set size);
- every training run's loss curves (the trainer's ``loss_curves.png``);
- success broken down by failure reason (per stage, per training set) and by synthetic attribute (the largest
  training set), from the ``eval success-sweep`` folders ``SWEEP_DIR/success/<set>/seed_<s>/``;
- a gallery of failures per stage (the largest training set, first seed), each figure drawn with its detected box,
  mask and joints and captioned with its reasons.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from amateur_drawings.util.fileio import atomic_write_text, copy_file, read_json_file
from amateur_drawings.viz.overlays import make_gallery, save_png
from amateur_drawings.viz.webpage import markdown_to_html, page_head
from amateur_drawings.coco.evaluation import EvaluationError
from eval.tables import PAPER_LABEL, build_tables, plot_tables
from training.sweep_layout import NOISY, SweepLayout, train_set_name

#: Stages shown in the breakdowns: (rate key in summary.json, label, segmentation choice drawn in the gallery).
STAGES: tuple[tuple[str, str, str], ...] = (
    ("detection", "detection", "selector"),
    ("segmentation_image_processing", "segmentation (image processing)", "image_processing"),
    ("segmentation_maskrcnn", "segmentation (Mask R-CNN)", "maskrcnn"),
    ("pose", "pose", "selector"),
)
ALL_STAGES = (("all_stages_image_processing", "all stages (image-processing seg.)"),
              ("all_stages_maskrcnn", "all stages (Mask R-CNN seg.)"))
MAX_ATTRIBUTE_VALUES = 12


def _success_runs(sweep_dir: Path) -> dict[str, list[Path]]:
    """``{train set: [run folders with a summary.json, by seed]}`` under ``SWEEP_DIR/success``."""
    runs: dict[str, list[Path]] = defaultdict(list)
    for train_set, _, seed_dir in SweepLayout(sweep_dir).success_folders():  # in table order
        if (seed_dir / "summary.json").is_file():
            runs[train_set].append(seed_dir)
    return dict(runs)


def _read_json(path: Path) -> dict:
    return read_json_file(path, "JSON file", EvaluationError)


def _pct(value: float | None) -> str:
    return "—" if value is None else f"{100 * value:.1f}"


def _set_label(train_set: str) -> str:
    return train_set if train_set != NOISY else "noisy (user-accepted labels)"


def _reason_table(runs: dict[str, list[Path]]) -> list[str]:
    """% of figures failing with each reason, per stage, one column per training set (mean over seeds)."""
    shares: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for train_set, folders in runs.items():
        for folder in folders:
            summary = _read_json(folder / "summary.json")
            figures = max(1, int(summary.get("num_figures", 0)))
            for stage, _, _ in STAGES:
                for reason, count in summary.get("reasons", {}).get(stage, {}).items():
                    shares[(stage, reason)][train_set].append(count / figures)
    if not shares:
        return ["No failure was recorded."]
    sets = list(runs)
    lines = ["| stage | reason | " + " | ".join(f"train {_set_label(s)}" for s in sets) + " |",
             "|---|---|" + "---:|" * len(sets)]
    order = {stage: i for i, (stage, _, _) in enumerate(STAGES)}
    labels = {stage: label for stage, label, _ in STAGES}
    for (stage, reason), values in sorted(shares.items(), key=lambda item: (order[item[0][0]], item[0][1])):
        cells = [_pct(float(np.mean(values[s]))) if values.get(s) else "0.0" for s in sets]
        lines.append(f"| {labels[stage]} | `{reason}` | " + " | ".join(cells) + " |")
    return lines


def _attribute_tables(folder: Path) -> list[str]:
    summary = _read_json(folder / "summary.json")
    keys = [(key, label) for key, label, _ in STAGES] + list(ALL_STAGES)
    lines: list[str] = []
    for attribute, values in summary.get("by_attribute", {}).items():
        if not 1 < len(values) <= MAX_ATTRIBUTE_VALUES:
            continue
        present = [(key, label) for key, label in keys if any(key in v["rates"] for v in values.values())]
        lines += [f"**{attribute}**", "", f"| {attribute} | figures | " + " | ".join(l for _, l in present) + " |",
                  "|---|---:|" + "---:|" * len(present)]
        for value, entry in values.items():
            lines.append(f"| {value} | {entry['figures']} | "
                         + " | ".join(_pct(entry["rates"].get(key)) for key, _ in present) + " |")
        lines.append("")
    return lines or ["The evaluated images carry no attributes with several values."]


def _failure_gallery(folder: Path, files_dir: Path, per_stage: int, tile_px: int) -> list[str]:
    from eval.review import record_overlay
    from eval.success.run import load_records

    evaluation, records = load_records(folder)
    images_dir = evaluation["images_dir"]
    lines: list[str] = []
    for stage, label, choice in STAGES:
        failed = []
        for record in records:
            judged = record.get("pose") if stage == "pose" else record["detection"] if stage == "detection" else \
                record["segmentation"].get(stage.removeprefix("segmentation_"))
            if judged is not None and not judged["success"]:
                failed.append((record, judged["reasons"]))
        if not failed:
            lines += [f"**{label}**: no failures.", ""]
            continue
        tiles, captions = [], []
        for record, reasons in failed[:per_stage]:
            overlay, crop = record_overlay(record, images_dir, choice, tile_px)
            tiles.append(crop if crop is not None and stage != "detection" else overlay)
            captions.append(f"figure {record['annotation_id']}\n" + ", ".join(r.split(":")[0] for r in reasons))
        name = f"failures_{stage}.png"
        save_png(files_dir / name, make_gallery(tiles, captions, columns=min(4, len(tiles)), tile_size=tile_px))
        lines += [f"**{label}**: {len(failed)} of {len(records)} figures fail; the first {len(tiles)}:", "",
                  f"![{label} failures]({files_dir.name}/{name})", ""]
    return lines


def build_report(sweep_dir: str | os.PathLike, out: str | os.PathLike, per_stage: int = 8,
                 tile_px: int = 220, preamble_markdown: str = "") -> dict[str, Path]:
    """Write ``out`` (``.html``) and the same report as markdown (``out`` with ``.md``), images in
    ``<out stem>_files/``. ``preamble_markdown`` (paths relative to ``out``'s folder) goes before the tables.
    Returns the paths written."""
    sweep_dir, out = Path(sweep_dir), Path(out)
    if out.suffix.lower() not in (".html", ".htm"):
        raise EvaluationError(f"{out}: the report is an .html file (the markdown is written beside it)")
    tables = build_tables(sweep_dir)
    files_dir = out.parent / f"{out.stem}_files"
    files_dir.mkdir(parents=True, exist_ok=True)
    figure = plot_tables(tables["map_summary"], tables["success_summary"], files_dir / "figure.png")
    runs = _success_runs(sweep_dir)
    stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
    lines = [f"# Reproduction report: `{sweep_dir}`", "",
             f"Written {stamp} by `amateur-drawings report`. Columns labelled *{PAPER_LABEL}* are the paper's own "
             "numbers, measured on the Amateur Drawings Dataset with one run per size; ours come from the data this "
             "sweep was trained on and are not expected to match them.", "",
             *([preamble_markdown, ""] if preamble_markdown else []),
             "## Table 1: mAP by training-set size", "", *_body(tables["table1"][1]), "",
             "## Table 2: animation-ready predictions by training-set size", "", *_body(tables["table2"][1]), "",
             "## Figure", "", f"![mAP and success against training-set size]({files_dir.name}/{figure.name})", ""]
    lines += _loss_curve_gallery(sweep_dir, files_dir)
    if runs:
        sizes = [train_set for train_set in runs if train_set != NOISY]
        largest = sizes[-1] if sizes else NOISY
        lines += ["## Success by failure reason", "",
                  "Share of evaluated figures failing with each reason (a figure can fail for several), mean over "
                  "seeds.", "", *_reason_table(runs), "",
                  f"## Success by synthetic attribute (training set {_set_label(largest)}, seed "
                  f"{runs[largest][0].name.removeprefix('seed_')})", "", "Success %, per attribute value.", "",
                  *_attribute_tables(runs[largest][0]),
                  f"## Failures per stage (training set {_set_label(largest)})", "",
                  *_failure_gallery(runs[largest][0], files_dir, per_stage, tile_px)]
    else:
        lines += ["## Success breakdowns", "",
                  f"No animation-success evaluation in `{sweep_dir / 'success'}`: run "
                  f"`amateur-drawings eval success-sweep {sweep_dir}` for Table 2, the breakdowns and the galleries.",
                  ""]
    text = "\n".join(lines) + "\n"
    markdown_path = atomic_write_text(out.with_suffix(".md"), text)
    # The text holds data (attribute values, reasons, paths): raw HTML in it is rendered as text, and the CSP
    # forbids every script (amateur_drawings.viz.webpage).
    body = markdown_to_html(text)
    page = (f"<!DOCTYPE html>\n<html lang=\"en\">{page_head(f'Reproduction report: {sweep_dir}', _STYLE)}"
            f"<body>{body}</body></html>\n")
    return {"html": atomic_write_text(out, page), "markdown": markdown_path, "figure": figure, "files": files_dir}


def _loss_curve_gallery(sweep_dir: Path, files_dir: Path) -> list[str]:
    """Every run's ``loss_curves.png`` (written by the trainer), copied beside the report, in table order."""
    lines = ["## Training loss curves", ""]
    runs = [run for run in SweepLayout(sweep_dir).runs() if run.files.loss_curves.is_file()]
    if not runs:
        return lines + ["No run of this sweep wrote `loss_curves.png` (runs trained before training logs existed, "
                        "or none finished an iteration yet).", ""]
    lines += ["Each run's loss terms and learning rate against the iteration, drawn from its `train_log.jsonl`.", ""]
    for run in runs:
        name = f"loss_curves_{run.task}_{train_set_name(run.size)}_seed_{run.seed}.png"
        copy_file(run.files.loss_curves, files_dir / name)
        lines += [f"**{run.task}, training set {_set_label(run.train_set)}, seed {run.seed}**", "",
                  f"![{run.task} loss curves]({files_dir.name}/{name})", ""]
    return lines


def _body(markdown_text: str) -> list[str]:
    """A table document of :func:`eval.tables.build_tables` without its own top heading."""
    lines = markdown_text.rstrip("\n").splitlines()
    return lines[1:] if lines and lines[0].startswith("# ") else lines


_STYLE = """
body{font-family:system-ui,sans-serif;max-width:1200px;margin:20px auto;padding:0 16px;color:#222}
table{border-collapse:collapse;margin:8px 0 16px;font-size:13px}
th,td{border:1px solid #ccc;padding:3px 8px}th{background:#f2f2f2}td{text-align:right}
td:first-child,td:nth-child(2){text-align:left}img{max-width:100%;border:1px solid #ddd}
code{background:#f4f4f4;padding:0 3px}h2{border-bottom:1px solid #ddd;padding-bottom:3px;margin-top:28px}
"""
