"""Score a segmentation method against the ground truth and the paper's image-processing baseline (issue 4, item 4).

A *method* is any callable ``(crop_rgb, bbox_xywh, keypoints_or_None) -> mask``: ``crop_rgb`` is the
``(h, w, 3)`` uint8 crop of the image under the figure's ground-truth box, ``bbox_xywh`` that box
``(x, y, w, h)`` in integer image pixels, ``keypoints_or_None`` the GT keypoints ``(17, 3)`` in crop coordinates
(only with ``pass_keypoints=True``, else None). It returns an ``(h, w)`` bool or uint8 mask (nonzero = figure).
A method that raises, or returns another shape or dtype, is a recorded failure of that figure
(``method_error: ...``), never a crash. Predicted masks can instead come from a folder (``--masks DIR``):
``DIR/<annotation id>.png``, full image size, nonzero = figure.

Every figure is scored in its crop: mask IoU, boundary F-score and the success criteria of
:mod:`eval.criteria`. The built-in image-processing baseline (:func:`amateur_drawings.segment.image_processing.segment`,
reference parameters) is scored the same way beside it; a crop where it finds no figure counts as ``empty_mask``.
Images are scored in parallel (a spawn-context process pool) and merged in dataset order, so the results do not
depend on ``workers``.
"""

from __future__ import annotations

import base64
import dataclasses
from functools import partial
import html
import importlib
import json
import logging
import os
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any, Callable, Iterable

import cv2
import numpy as np

from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.masks import mask_to_rle, rle_to_mask
from amateur_drawings.errors import AmateurDrawingsError, SegmentationError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text
from amateur_drawings.images.load import load_image
from amateur_drawings.segment.image_processing import SegmentationParams, segment
from amateur_drawings.viz.overlays import draw_figures
from amateur_drawings.viz.webpage import csp_meta
from eval.criteria import (
    SegmentationCriteria, SuccessCriteria, boundary_f_score, figure_size_px, mask_iou, segmentation_failures,
)
from eval.parallel import ordered_flat_map

__all__ = [
    "PAPER_REFERENCE_SUCCESS", "BASELINE_NAME", "SegmentationScores", "image_processing_method", "load_method",
    "score_segmentation", "summarize", "write_reports",
]

logger = logging.getLogger(__name__)

SegmentMethod = Callable[[np.ndarray, tuple[int, int, int, int], "np.ndarray | None"], np.ndarray]

BASELINE_NAME = "image_processing"
#: Table 2 of the paper: segmentation success on its 571 real test drawings, judged by eye. Reference numbers,
#: not measurable here: our criteria and synthetic data differ from the paper's reviewers and images.
PAPER_REFERENCE_SUCCESS = {
    "image processing (paper, Sec. 5, Table 2)": 0.424,
    "Mask R-CNN fine-tuned on 2,500 (paper, Table 2)": 0.247,
}


def image_processing_method(crop_rgb: np.ndarray, bbox_xywh, keypoints=None,
                            params: SegmentationParams | None = None) -> np.ndarray:
    """The paper's image-processing segmentation as a method (``params``: default
    :meth:`SegmentationParams.reference_resized`, the evaluation baseline); empty when nothing is found."""
    try:
        return segment(crop_rgb, params or SegmentationParams.reference_resized()).mask
    except SegmentationError:
        return np.zeros(crop_rgb.shape[:2], np.uint8)


def _import_from_here(module_name: str):
    """Import ``module_name``; a module in the working directory is found too (as ``python -m`` would), so
    ``--method my_method:segment`` works from the folder holding ``my_method.py``."""
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        here = os.getcwd()
        if error.name != module_name.split(".")[0] or here in sys.path:
            raise
        sys.path.append(here)  # spawned workers inherit sys.path
        return importlib.import_module(module_name)


def load_method(path: str) -> SegmentMethod:
    """Import ``"package.module:function"``; raises :class:`AmateurDrawingsError` naming what is missing."""
    module_name, _, attribute = path.partition(":")
    if not module_name or not attribute:
        raise AmateurDrawingsError(f"--method {path!r}: expected 'package.module:function'")
    try:
        module = _import_from_here(module_name)
    except ImportError as error:
        raise AmateurDrawingsError(f"--method {path!r}: cannot import {module_name}: {error}") from error
    target: Any = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise AmateurDrawingsError(f"--method {path!r}: {module_name} has no attribute {attribute!r}")
        target = getattr(target, part)
    if not callable(target):
        raise AmateurDrawingsError(f"--method {path!r}: {attribute} is not callable")
    return target


# --- per-figure scoring ---------------------------------------------------------------------------------------------


def _crop_box(bbox_xywh: np.ndarray, width: int, height: int) -> tuple[int, int, int, int]:
    x, y, w, h = (float(v) for v in bbox_xywh)
    x0, y0 = max(0, int(np.floor(x))), max(0, int(np.floor(y)))
    x1, y1 = min(width, int(np.ceil(x + w))), min(height, int(np.ceil(y + h)))
    return x0, y0, max(0, x1 - x0), max(0, y1 - y0)


def _checked_mask(result: Any, shape: tuple[int, int]) -> np.ndarray:
    """The method's output as bool, or ValueError saying what is wrong with it."""
    if not isinstance(result, np.ndarray):
        raise ValueError(f"returned {type(result).__name__}, expected a numpy array")
    if result.shape != shape:
        raise ValueError(f"returned shape {result.shape}, expected {shape}")
    if result.dtype != np.bool_ and result.dtype != np.uint8:
        raise ValueError(f"returned dtype {result.dtype}, expected bool or uint8")
    return result.astype(bool)


def _score_mask(pred: np.ndarray | None, error: str | None, gt: np.ndarray, keypoints: np.ndarray | None,
                criteria: SegmentationCriteria, error_kind: str = "method_error") -> dict:
    if pred is None:
        return {"iou": 0.0, "boundary_f": 0.0, "success": False, "reasons": [f"{error_kind}: {error}"], "rle": None}
    tolerance = max(1.0, criteria.boundary_tolerance_fraction * figure_size_px(gt))
    reasons = segmentation_failures(pred, gt, keypoints, criteria)
    return {"iou": mask_iou(pred, gt), "boundary_f": boundary_f_score(pred, gt, tolerance), "success": not reasons,
            "reasons": reasons, "rle": mask_to_rle(pred)}


def _run_method(method: SegmentMethod, crop: np.ndarray, box: tuple[int, int, int, int],
                keypoints: np.ndarray | None) -> tuple[np.ndarray | None, str | None]:
    try:
        return _checked_mask(method(crop.copy(), box, None if keypoints is None else keypoints.copy()),
                             crop.shape[:2]), None
    except Exception as error:  # noqa: BLE001 - any failure of a user's method is that figure's result
        return None, f"{type(error).__name__}: {error}"[:300]


@dataclasses.dataclass(frozen=True)
class _Job:
    annotations_path: str
    images_dir: str
    method_path: str | None
    masks_dir: str | None
    criteria: SuccessCriteria
    pass_keypoints: bool


_WORKER: dict = {}
_BASELINE_PATH = f"{__name__}:image_processing_method"


def _worker_init(job: _Job, single_threaded: bool = False) -> None:
    if single_threaded:
        cv2.setNumThreads(1)  # one process per core; OpenCV's own threads would only contend
    _WORKER["job"] = job
    _WORKER["dataset"] = load_coco(job.annotations_path)
    _WORKER["method"] = load_method(job.method_path) if job.method_path else None
    if job.method_path == _BASELINE_PATH:
        _WORKER["method"] = partial(image_processing_method, params=job.criteria.image_processing)


def _flat_attributes(attributes: dict, prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key in ("schema", "style", "medium", "paper", "framing"):
        if key in attributes and isinstance(attributes[key], (str, int, bool)):
            flat[prefix + key] = attributes[key]
    for group in ("failure_modes", "nuisances"):
        for key, value in (attributes.get(group) or {}).items():
            if isinstance(value, (str, int, bool)):
                flat[f"{prefix}{group}.{key}"] = value
    return flat


def _score_image(image_row: int) -> list[dict]:
    job: _Job = _WORKER["job"]
    dataset: CocoDataset = _WORKER["dataset"]
    method = _WORKER["method"]
    record = dataset.image_at(image_row)
    rows = [int(r) for r in dataset.annotation_rows(record.id)]
    annotations = [a for a in (dataset.annotation_at(r) for r in rows) if not a.iscrowd and a.has_mask]
    if not annotations:
        return []
    try:
        image = load_image(Path(job.images_dir) / record.file_name)
    except AmateurDrawingsError as error:
        image, image_error = None, str(error)
    results = []
    for annotation in annotations:
        x0, y0, w, h = _crop_box(annotation.bbox_xywh, record.width, record.height)
        gt_full = annotation.mask(record.height, record.width)
        gt = gt_full[y0:y0 + h, x0:x0 + w]
        keypoints = None
        if annotation.keypoints is not None:
            keypoints = annotation.keypoints.copy()
            keypoints[:, 0] -= x0
            keypoints[:, 1] -= y0
        # Per-figure attributes first (synthetic annotations carry them); the image's fill what they lack.
        attributes = _flat_attributes(record.attributes)
        attributes.update(_flat_attributes(annotation.extra.get("attributes") or {}))
        entry = {"image_id": record.id, "annotation_id": annotation.id, "file_name": record.file_name,
                 "crop_xywh": [x0, y0, w, h], "attributes": attributes}
        if w < 3 or h < 3 or not gt.any():
            continue
        if image is None:
            entry["method"] = _score_mask(None, image_error, gt, keypoints, job.criteria.segmentation, "image_error")
            entry[BASELINE_NAME] = entry["method"]
            results.append(entry)
            continue
        crop = image[y0:y0 + h, x0:x0 + w]
        method_keypoints = keypoints if job.pass_keypoints else None
        if job.masks_dir is not None:
            pred, error = _mask_from_dir(Path(job.masks_dir), annotation.id, record.height, record.width)
            pred = None if pred is None else pred[y0:y0 + h, x0:x0 + w]
        else:
            pred, error = _run_method(method, crop, (x0, y0, w, h), method_keypoints)
        entry["method"] = _score_mask(pred, error, gt, keypoints, job.criteria.segmentation)
        if job.method_path == _BASELINE_PATH:  # the baseline scored as the method: do not run it twice
            entry[BASELINE_NAME] = entry["method"]
        else:
            base_pred, base_error = _run_method(partial(image_processing_method, params=job.criteria.image_processing),
                                                crop, (x0, y0, w, h), None)
            entry[BASELINE_NAME] = _score_mask(base_pred, base_error, gt, keypoints, job.criteria.segmentation)
        results.append(entry)
    return results


def _mask_from_dir(folder: Path, annotation_id: int, height: int, width: int) -> tuple[np.ndarray | None, str | None]:
    path = folder / f"{annotation_id}.png"
    if not path.is_file():
        return None, f"missing mask file {path}"
    try:
        mask = load_image(path, mode="L")
    except AmateurDrawingsError as error:
        return None, str(error)
    if mask.shape != (height, width):
        return None, f"{path}: mask is {mask.shape[1]}x{mask.shape[0]}, the image {width}x{height}"
    return mask > 0, None


# --- the run --------------------------------------------------------------------------------------------------------


@dataclasses.dataclass
class SegmentationScores:
    """Per-figure results in dataset order and the summary of both methods."""

    method_name: str
    figures: list[dict]
    summary: dict


def score_segmentation(
    annotations_path: str | os.PathLike,
    images_dir: str | os.PathLike,
    method: str | None = None,
    masks_dir: str | os.PathLike | None = None,
    criteria: SuccessCriteria = SuccessCriteria(),
    workers: int = 1,
    pass_keypoints: bool = False,
) -> SegmentationScores:
    """Score ``method`` (an import path ``"module:function"``) or the masks in ``masks_dir``; with neither, the
    image-processing baseline is scored against itself. Deterministic; ``workers`` > 1 uses spawned processes."""
    if method is not None and masks_dir is not None:
        raise ValueError("score_segmentation: give method or masks_dir, not both")
    if method is not None:
        load_method(method)  # fail fast, in this process, on a bad path
    method_path = method or (None if masks_dir else _BASELINE_PATH)
    job = _Job(str(annotations_path), str(images_dir), method_path, None if masks_dir is None else str(masks_dir),
               criteria, pass_keypoints)
    dataset = load_coco(annotations_path)
    rows = list(range(len(dataset)))
    figures: list[dict] = ordered_flat_map(_score_image, rows, _worker_init, job, workers, chunks_per_worker=8,
                                                  desc="eval segmentation")
    logger.info("scored %d figures of %d images with %s", len(figures), len(rows), method or masks_dir or "baseline")
    name = method or (f"masks:{masks_dir}" if masks_dir else BASELINE_NAME)
    return SegmentationScores(method_name=name, figures=figures,
                              summary={**summarize(figures), "ground_truth": ground_truth_source(dataset)})


#: The COCO ``info.description`` of the synthetic generator's files (amateur_drawings.synth.generate).
_SYNTHETIC_DESCRIPTION = "Synthetic photos of children's drawings"


def ground_truth_source(dataset: CocoDataset) -> dict:
    """Where the masks scored against come from, when the file tells: ``{"description", "circular"}``, circular
    when they were made by the image-processing method itself (AnimatedDrawings character folders, whose
    ``mask.png`` is the reference pipeline's segmentation: ``data from-characters`` records it in
    ``info.ground_truth``), so scoring that baseline on them measures it against its own output."""
    info = dataset.info if isinstance(dataset.info, dict) else {}
    recorded = info.get("ground_truth")
    if isinstance(recorded, dict) and isinstance(recorded.get("description"), str):
        return {"description": recorded["description"],
                "circular": recorded.get("mask_made_by") == "image processing"}
    description = str(info.get("description") or "")
    if description.startswith(_SYNTHETIC_DESCRIPTION):
        noisy = "label noise" in description
        return {"description": "the synthetic generator's exact masks" + (
            ", edited by its label noise (annotations_noisy.json)" if noisy else ""), "circular": False}
    return {"description": "the annotation file's masks (its info does not record where they come from)",
            "circular": False}


CIRCULAR_NOTE = ("these masks were made by the image-processing method, the baseline here, so its scores measure it "
                 "against its own output, not its accuracy: judge a method against it on other data (synthetic "
                 "drawings with exact masks, or masks drawn by hand)")


def _aggregate(entries: Iterable[dict]) -> dict:
    entries = list(entries)
    if not entries:
        return {"figures": 0, "success_rate": None, "mean_iou": None, "mean_boundary_f": None, "reasons": {}}
    # "method_error: <message>" and "image_error: <message>" count under their kind.
    reasons = Counter(r.split(":")[0] for e in entries for r in e["reasons"])
    return {
        "figures": len(entries),
        "success_rate": float(np.mean([e["success"] for e in entries])),
        "mean_iou": float(np.mean([e["iou"] for e in entries])),
        "mean_boundary_f": float(np.mean([e["boundary_f"] for e in entries])),
        "reasons": dict(sorted(reasons.items(), key=lambda item: (-item[1], item[0]))),
    }


def summarize(figures: list[dict]) -> dict:
    """Overall and per-attribute figures of the method and the baseline."""
    summary: dict = {"figures": len(figures), "overall": {}, "by_attribute": {}}
    for key in ("method", BASELINE_NAME):
        summary["overall"][key] = _aggregate(f[key] for f in figures)
    groups: dict[str, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for figure in figures:
        for attribute, value in figure["attributes"].items():
            groups[attribute][str(value)].append(figure)
    for attribute in sorted(groups):
        summary["by_attribute"][attribute] = {
            value: {
                key: _aggregate(f[key] for f in members) for key in ("method", BASELINE_NAME)
            }
            for value, members in sorted(groups[attribute].items())
        }
    return summary


# --- reports --------------------------------------------------------------------------------------------------------


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}%"


def _num(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def _markdown(scores: SegmentationScores, worst: list[dict]) -> str:
    overall = scores.summary["overall"]
    lines = [
        "# Segmentation scoring", "",
        f"Method: `{scores.method_name}`; figures scored: {scores.summary['figures']} (cropped by their GT box).", "",
        *_ground_truth_lines(scores.summary.get("ground_truth")),
        "| method | success rate | mean mask IoU | mean boundary F |", "|---|---|---|---|",
    ]
    for key, label in (("method", scores.method_name), (BASELINE_NAME, "image processing (built-in baseline)")):
        a = overall[key]
        lines.append(f"| {label} | {_pct(a['success_rate'])} | {_num(a['mean_iou'])} | {_num(a['mean_boundary_f'])} |")
    lines += ["", "Reference numbers from the paper (Table 2; 571 real drawings judged by eye, not measured here):", ""]
    lines += [f"- {label}: {_pct(value)}" for label, value in PAPER_REFERENCE_SUCCESS.items()]
    lines += ["", "## Failure reasons (figures failing for each; a figure can fail for several)", "",
              "| reason | method | image processing |", "|---|---|---|"]
    reasons = sorted(set(overall["method"]["reasons"]) | set(overall[BASELINE_NAME]["reasons"]))
    if not reasons:
        lines.append("| (none: every figure passed with both) | 0 | 0 |")
    for reason in reasons:
        lines.append(f"| {reason} | {overall['method']['reasons'].get(reason, 0)} | "
                     f"{overall[BASELINE_NAME]['reasons'].get(reason, 0)} |")
    if scores.summary["by_attribute"]:  # synthetic data: its attributes; real files usually have none
        lines += ["", "## By attribute", "", "| attribute | value | figures | method success | method IoU | "
                  "image processing success | image processing IoU |", "|---|---|---|---|---|---|---|"]
    for attribute, values in scores.summary["by_attribute"].items():
        for value, both in values.items():
            m, b = both["method"], both[BASELINE_NAME]
            lines.append(f"| {attribute} | {value} | {m['figures']} | {_pct(m['success_rate'])} | {_num(m['mean_iou'])}"
                         f" | {_pct(b['success_rate'])} | {_num(b['mean_iou'])} |")
    lines += ["", "## Worst cases (lowest method IoU)", "", "| image | annotation | IoU | reasons |", "|---|---|---|---|"]
    for figure in worst:
        lines.append(f"| {figure['file_name']} | {figure['annotation_id']} | {_num(figure['method']['iou'])} | "
                     f"{', '.join(figure['method']['reasons']) or '-'} |")
    return "\n".join(lines) + "\n"


def _ground_truth_lines(ground_truth: dict | None) -> list[str]:
    if not ground_truth:
        return []
    lines = [f"Ground truth: {ground_truth['description']}.", ""]
    if ground_truth.get("circular"):
        lines += [f"**Circular:** {CIRCULAR_NOTE}.", ""]
    return lines


def _overlay_png(crop: np.ndarray, gt: np.ndarray, pred_rle: dict | None) -> str:
    """Base64 PNG: the crop with the prediction filled and the GT outline (green)."""
    pred = rle_to_mask(pred_rle) if pred_rle else np.zeros(gt.shape, bool)
    scale = max(1, 320 // max(gt.shape))  # small crops are enlarged (nearest) so that defects stay visible
    if scale > 1:
        size = (gt.shape[1] * scale, gt.shape[0] * scale)
        crop = cv2.resize(crop, size, interpolation=cv2.INTER_NEAREST)
        gt = cv2.resize(gt.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
        pred = cv2.resize(pred.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
    canvas = draw_figures(crop, masks=pred[None] if pred.any() else None, show_box=False, show_skeleton=False)
    contours, _ = cv2.findContours(gt.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(canvas, contours, -1, (0, 200, 0), 1)
    ok, png = cv2.imencode(".png", np.ascontiguousarray(canvas[:, :, ::-1]))
    return base64.b64encode(png.tobytes()).decode("ascii") if ok else ""


def _html(scores: SegmentationScores, markdown_text: str, worst: list[dict], dataset: CocoDataset,
          images_dir: Path) -> str:
    cards = []
    for figure in worst:
        record = dataset.image(figure["image_id"])
        x0, y0, w, h = figure["crop_xywh"]
        annotation = next(dataset.annotation_at(int(r)) for r in dataset.annotation_rows(record.id)
                          if dataset.annotation_at(int(r)).id == figure["annotation_id"])
        gt = annotation.mask(record.height, record.width)[y0:y0 + h, x0:x0 + w]
        try:
            crop = load_image(images_dir / record.file_name)[y0:y0 + h, x0:x0 + w]
        except AmateurDrawingsError:
            crop = np.full((h, w, 3), 128, np.uint8)
        panels = []
        for key, label in (("method", "method"), (BASELINE_NAME, "image processing")):
            result = figure[key]
            panels.append(
                f'<figure><img src="data:image/png;base64,{_overlay_png(crop, gt, result["rle"])}" '
                f'alt="{html.escape(label)}"><figcaption>{html.escape(label)}: IoU {result["iou"]:.3f}, '
                f'boundary F {result["boundary_f"]:.3f}<br>{html.escape(", ".join(result["reasons"]) or "success")}'
                "</figcaption></figure>")
        cards.append(f'<section><h3>{html.escape(figure["file_name"])} (annotation {figure["annotation_id"]})</h3>'
                     f'{"".join(panels)}</section>')
    body = html.escape(markdown_text.split("## Worst cases")[0])
    return (
        f"<!doctype html><html><head><meta charset='utf-8'>{csp_meta()}<title>Segmentation scoring</title><style>"
        "body{font-family:sans-serif;margin:2em}pre{background:#f4f4f4;padding:1em;white-space:pre-wrap}"
        "figure{display:inline-block;margin:0 1em 1em 0;vertical-align:top}img{max-width:320px;image-rendering:pixelated}"
        "</style></head><body><h1>Segmentation scoring</h1>"
        "<p>Overlays: prediction filled, ground truth outlined in green.</p>"
        f"<pre>{body}</pre><h2>Worst cases (lowest method IoU)</h2>{''.join(cards)}</body></html>\n"
    )


def write_reports(scores: SegmentationScores, out_dir: str | os.PathLike, annotations_path: str | os.PathLike,
                  images_dir: str | os.PathLike, worst_count: int = 8) -> dict[str, Path]:
    """``report.md``, self-contained ``report.html``, ``summary.json`` and ``figures.jsonl`` in ``out_dir``."""
    out = Path(out_dir)
    worst = sorted(scores.figures, key=lambda f: (f["method"]["iou"], f["image_id"], f["annotation_id"]))[:worst_count]
    markdown_text = _markdown(scores, worst)
    dataset = load_coco(annotations_path)
    paths = {
        "markdown": atomic_write_text(out / "report.md", markdown_text),
        "html": atomic_write_text(out / "report.html", _html(scores, markdown_text, worst, dataset, Path(images_dir))),
        "summary": atomic_write_json(out / "summary.json", {"method": scores.method_name, **scores.summary,
                                                            "paper_reference_success": PAPER_REFERENCE_SUCCESS},
                                     indent=2),
        "figures": atomic_write_text(out / "figures.jsonl", "".join(
            json.dumps(f, sort_keys=True) + "\n" for f in scores.figures)),
    }
    return paths
