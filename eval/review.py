"""Human review of an animation-success evaluation in the browser, and the agreement of the automatic criteria
with it (issue 4, item 3).

:func:`write_review_page` turns an ``eval success`` folder into one self-contained page (the shared builder of
:mod:`amateur_drawings.review`): a card per figure showing the image with the detected box, the mask of one
segmentation choice (``--segmentation``: the selector's by default) and the predicted joints, and the crop
enlarged beside it. The reviewer marks each stage pass or fail with ``1`` detection, ``2`` segmentation, ``3``
pose (toggle) and ``a`` (the unmarked stages pass, next card), adds a note with ``t`` and exports with ``e``. The
automatic verdicts are not shown (reviewers are not primed).

:func:`import_review` appends an export to ``EVAL_DIR/review_decisions_<choice>.jsonl`` (refusing another
evaluation's or another choice's file; re-importing appends nothing) and writes ``review_agreement_<choice>.json``
and ``review_decisions_<choice>.csv``: the human success rate per stage and all stages, the automatic rate on the
same figures, and per stage the accuracy (fraction of figures where both agree) and Cohen's kappa.
"""

from __future__ import annotations

import csv
import html
import io
import os
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from amateur_drawings.coco.masks import rle_to_mask
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text
from amateur_drawings.images.load import image_path, load_image
from amateur_drawings.review import (Card, Choice, PageSpec, choice_checker, import_decisions, read_decision_log,
                                     thumbnail_data_uri, write_review_page as write_page)
from amateur_drawings.viz.overlays import draw_figures
from amateur_drawings.coco.evaluation import EvaluationError
from eval.success.names import CHOICE_LABELS, CHOICES, SELECTOR
from eval.success.run import load_records

__all__ = ["STAGES", "agreement", "cohen_kappa", "import_review", "record_overlay", "review_spec",
           "write_review_page"]

STAGES = (Choice("1", "detection"), Choice("2", "segmentation"), Choice("3", "pose"))
STAGE_NAMES = tuple(stage.name for stage in STAGES)
KIND, KEY_NAME, ID_FIELD = "success", "annotation_id", "evaluation_id"


def _check_choice(segmentation: str) -> str:
    if segmentation not in CHOICES:
        raise EvaluationError(f"--segmentation {segmentation!r}: expected one of {', '.join(CHOICES)}")
    return segmentation


def review_spec(evaluation_id: str, segmentation: str = SELECTOR) -> PageSpec:
    """The page's spec; its ``run_id`` names the evaluation and the segmentation choice shown."""
    return PageSpec(kind=KIND, run_id=f"{evaluation_id}:{_check_choice(segmentation)}", key_name=KEY_NAME,
                    stages=STAGES, note=True)


def _shown_mask(record: dict, segmentation: str) -> np.ndarray | None:
    judged = record["segmentation"].get(segmentation)
    if judged is None:
        return None
    if segmentation == SELECTOR and "choice" in judged:
        judged = record["segmentation"][judged["choice"]]
    return None if judged.get("rle") is None else rle_to_mask(judged["rle"])


def _auto(record: dict, segmentation: str) -> dict[str, bool] | None:
    """The automatic verdict per stage for the shown choice (None when that choice was not evaluated)."""
    judged = record["segmentation"].get(segmentation)
    if judged is None or record.get("pose") is None:
        return None
    return {"detection": bool(record["detection"]["success"]), "segmentation": bool(judged["success"]),
            "pose": bool(record["pose"]["success"])}


def record_overlay(record: dict, images_dir: str | os.PathLike, segmentation: str = SELECTOR,
                   size_px: int = 256) -> tuple[np.ndarray, np.ndarray | None]:
    """One evaluated figure drawn for people: the image with the detected box, the mask of ``segmentation`` and
    the predicted joints; and the crop under the box enlarged to ``size_px`` (None without a detection)."""
    try:
        image = load_image(image_path(images_dir, record["file_name"]))  # never outside images_dir
    except AmateurDrawingsError:
        image = np.full((record.get("height", 64), record.get("width", 64), 3), 128, np.uint8)
    box = record["detection"].get("box")
    mask = _shown_mask(record, segmentation)
    keypoints = None if record.get("pose") is None or record["pose"].get("keypoints") is None else \
        np.asarray(record["pose"]["keypoints"], np.float64).reshape(1, 17, 3)
    overlay = draw_figures(image, boxes_xyxy=None if box is None else np.asarray([box]),
                           masks=None if mask is None or mask.shape != image.shape[:2] else mask[None],
                           keypoints=keypoints)
    if box is None:
        return overlay, None
    height, width = image.shape[:2]
    x0, y0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
    x1, y1 = min(width, int(np.ceil(box[2]))), min(height, int(np.ceil(box[3])))
    if x1 - x0 < 2 or y1 - y0 < 2:
        return overlay, None
    crop = overlay[y0:y1, x0:x1]
    scale = size_px / max(crop.shape[:2])
    crop = cv2.resize(crop, (max(1, round(crop.shape[1] * scale)), max(1, round(crop.shape[0] * scale))),
                      interpolation=cv2.INTER_NEAREST)
    return overlay, crop


def _card(record: dict, images_dir: Path, segmentation: str, size_px: int) -> Card:
    overlay, crop = record_overlay(record, images_dir, segmentation, size_px)
    body = f'<img src="{thumbnail_data_uri(overlay, size_px)}" alt="figure {record["annotation_id"]}">'
    if crop is not None:
        body += f'<img src="{thumbnail_data_uri(crop, size_px)}" alt="crop {record["annotation_id"]}">'
    else:
        body += "<p><b>no detection</b></p>"
    info = {"image": record["file_name"], "mask": CHOICE_LABELS[segmentation]}
    if segmentation == SELECTOR and "choice" in record["segmentation"].get(SELECTOR, {}):
        info["mask"] += f" ({CHOICE_LABELS[record['segmentation'][SELECTOR]['choice']]})"
    for key in ("schema", "style"):
        if key in record["attributes"]:
            info[key] = record["attributes"][key]
    return Card(int(record["annotation_id"]), f"figure {record['annotation_id']} (image {record['image_id']})", body,
                info)


def write_review_page(eval_dir: str | os.PathLike, out: str | os.PathLike | None = None,
                      segmentation: str = SELECTOR, limit: int | None = None, size_px: int = 256) -> Path:
    """One self-contained review page for the evaluation in ``eval_dir`` (default ``EVAL_DIR/review.html``)."""
    evaluation, records = load_records(eval_dir)
    _check_choice(segmentation)
    if records and segmentation not in records[0]["segmentation"]:
        raise EvaluationError(f"{eval_dir}: the {segmentation!r} segmentation was not evaluated "
                              f"(evaluated: {', '.join(records[0]['segmentation'])})")
    chosen = records if limit is None else records[:limit]
    images_dir = Path(evaluation["images_dir"])
    cards = [_card(record, images_dir, segmentation, size_px) for record in chosen]
    spec = review_spec(evaluation["evaluation_id"], segmentation)
    intro = (f"<p style='margin:8px 12px'>Evaluation <code>{html.escape(evaluation['evaluation_id'])}</code>: "
             f"{len(cards)} figures. Box, {html.escape(CHOICE_LABELS[segmentation])} and joints overlaid; the "
             "crop enlarged beside. Mark each stage: does the box hold the whole figure and nothing else; does the "
             "mask follow the figure tightly, in one piece, without holes or fused limbs; is every joint on its "
             "body part?</p>")
    return write_page(out or Path(eval_dir) / "review.html", f"Animation-success review ({segmentation})", spec,
                      cards, intro)


# --- agreement ------------------------------------------------------------------------------------------------------


def cohen_kappa(first: Sequence, second: Sequence) -> float | None:
    """Cohen's kappa of two raters' labels: ``(p_o - p_e) / (1 - p_e)``; None when undefined (``p_e == 1``:
    both raters gave one and the same label to everything) or when there are no labels."""
    a, b = np.asarray(first), np.asarray(second)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError("cohen_kappa: two 1-D label sequences of the same length are needed")
    if a.size == 0:
        return None
    labels = np.union1d(a, b)
    observed = float(np.mean(a == b))
    expected = float(sum(np.mean(a == label) * np.mean(b == label) for label in labels))
    if np.isclose(expected, 1.0):
        return None
    return (observed - expected) / (1.0 - expected)


def agreement(human: dict[int, dict[str, bool]], auto: dict[int, dict[str, bool]]) -> dict:
    """Per stage and for all stages: figures, human and automatic success rates, accuracy and Cohen's kappa."""
    keys = [key for key in human if key in auto]
    out: dict = {"figures": len(keys), "stages": {}}
    for stage in (*STAGE_NAMES, "all"):
        if stage == "all":
            h = [all(human[k].values()) for k in keys]
            a = [all(auto[k].values()) for k in keys]
        else:
            h = [human[k][stage] for k in keys]
            a = [auto[k][stage] for k in keys]
        out["stages"][stage] = {
            "figures": len(keys),
            "human_success_rate": float(np.mean(h)) if keys else None,
            "auto_success_rate": float(np.mean(a)) if keys else None,
            "accuracy": float(np.mean(np.asarray(h) == np.asarray(a))) if keys else None,
            "kappa": cohen_kappa(h, a),
            "human_pass_auto_fail": int(sum(x and not y for x, y in zip(h, a))),
            "human_fail_auto_pass": int(sum(y and not x for x, y in zip(h, a))),
        }
    return out


def import_review(eval_dir: str | os.PathLike, export_path: str | os.PathLike, segmentation: str = SELECTOR) -> dict:
    """Import an export of this evaluation's page; returns ``{"appended", "agreement", "files"}``."""
    folder = Path(eval_dir)
    evaluation, records = load_records(folder)
    spec = review_spec(evaluation["evaluation_id"], segmentation)
    by_key = {int(r["annotation_id"]): r for r in records}
    check = choice_checker(KEY_NAME, by_key, ("pass", "fail"), "a figure of this evaluation", stages=STAGE_NAMES)
    log = folder / f"review_decisions_{segmentation}.jsonl"
    appended = import_decisions(export_path, kind=KIND, run_id=spec.run_id, what="evaluation", id_field=ID_FIELD,
                                key_name=KEY_NAME, check=check, log_path=log)
    latest = read_decision_log(log, ID_FIELD, spec.run_id, KEY_NAME)
    human = {key: {stage: entry["stages"][stage] == "pass" for stage in STAGE_NAMES} for key, entry in latest.items()}
    auto = {key: verdict for key in human if (verdict := _auto(by_key[key], segmentation)) is not None}
    result = {"evaluation_id": evaluation["evaluation_id"], "segmentation": segmentation,
              **agreement(human, auto)}
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow([KEY_NAME, "image_id", *(f"human_{s}" for s in STAGE_NAMES), *(f"auto_{s}" for s in STAGE_NAMES),
                     "reviewer", "note"])
    for key in sorted(latest):
        marks, verdict = latest[key]["stages"], auto.get(key, {})
        writer.writerow([key, by_key[key]["image_id"], *(marks[s] for s in STAGE_NAMES),
                         *(("pass" if verdict[s] else "fail") if verdict else "" for s in STAGE_NAMES),
                         latest[key].get("reviewer") or "", latest[key].get("note", "")])
    files = {"log": log,
             "agreement": atomic_write_json(folder / f"review_agreement_{segmentation}.json", result, indent=1),
             "csv": atomic_write_text(folder / f"review_decisions_{segmentation}.csv", buffer.getvalue())}
    return {"appended": appended, "agreement": result, "files": files}

