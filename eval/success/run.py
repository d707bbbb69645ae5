"""One ``eval success`` run (paper, Section 5 and Table 2): detection -> crop ->
segmentation -> pose, every figure judged by :mod:`eval.criteria`.

Sources. The detector is a torch checkpoint (``.pth``), an ONNX model (``.onnx``), ``"gt"`` (ground-truth boxes
and masks: the criteria's own baseline), ``"gt-mask28"`` (ground-truth boxes, masks passed through a 28 x 28
grid as a Mask R-CNN mask head would give them: a stand-in when no detector is trained) or the detections of a
COCO results file (``results``). The pose model is a checkpoint, an ONNX model, ``"gt"`` or the keypoint records of
the results file. Detections scoring below ``criteria.detection.min_score`` are dropped. Models run top-down on the
detected box, as the paper's pipeline does.

Per figure (a non-crowd ground-truth annotation with a mask and keypoints):

- detection: the kept detections are assigned to the image's figures (each to the figure whose box holds most of
  it; one that overlaps no figure counts against every figure as a false detection) and judged with
  :func:`eval.criteria.detection_failures`; the figure's crop is its highest-scoring on-figure detection;
- segmentation, three choices, each judged with :func:`eval.criteria.segmentation_failures` in the image frame:
  ``maskrcnn`` (the detection's own mask, inside the crop), ``image_processing``
  (:func:`amateur_drawings.segment.image_processing.segment` on the crop) and ``selector``
  (:func:`amateur_drawings.segment.selector.select_mask` picks one of them per figure from the box, the joints
  and the masks);
- pose: the keypoints predicted on the crop, judged with :func:`eval.criteria.pose_failures`;
- all stages: the three together, per segmentation choice.

Without a detection every later stage fails with ``no_detection``. Outputs of a run (``out_dir``):
``records.jsonl`` (one line per figure: attributes, every reason, masks as RLE, keypoints), ``summary.json`` (rates,
reason counts, per-attribute rates), ``report.md``, ``evaluation.json`` (what was evaluated, its
``evaluation_id``) and ``success.json`` (the rates :func:`eval.tables.read_success` reads for Table 2, plus the
selector's beside them). Images are evaluated in parallel (spawned processes) and merged in dataset order, so the
results do not depend on ``workers``.
"""


from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import time
from pathlib import Path
from typing import Sequence

from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.evaluation import EvaluationError, _check_results, load_results
from amateur_drawings.segment.selector import SelectorParams
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text, read_bounded_text, read_json_file
from eval.criteria import SuccessCriteria
from eval.parallel import ordered_flat_map
from eval.success.judging import evaluate_image
from eval.success.names import GT, GT_MASK28, RESULTS
from eval.success.pool import Job, Source, parse_source, predictor, worker_init
from eval.success.summary import PAPER_RATES, markdown_report, success_rates, summarize_records
from eval.tables import SUCCESS_FILE

logger = logging.getLogger(__name__)

#: The files of a run's folder (this module writes them and :func:`load_records` reads them back).
RECORDS_FILE, SUMMARY_FILE, REPORT_FILE, EVALUATION_FILE = "records.jsonl", "summary.json", "report.md", \
    "evaluation.json"


@dataclasses.dataclass
class SuccessEvaluation:
    records: list[dict]
    summary: dict
    evaluation: dict
    paths: dict[str, Path]


def _file_stamp(path: str | None) -> dict | None:
    if path is None or not Path(path).is_file():
        return None
    stat = Path(path).stat()
    return {"path": str(Path(path).resolve()), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def run_inputs(annotations, images_dir, detector, pose, results, ids, criteria, selector, flip_test) -> dict:
    return {
        "annotations": _file_stamp(str(annotations)), "images_dir": str(Path(images_dir).resolve()),
        "detector": detector if detector in (GT, GT_MASK28, None) else _file_stamp(str(detector)),
        "pose": pose if pose in (GT, None) else _file_stamp(str(pose)),
        "results": _file_stamp(None if results is None else str(results)),
        "image_ids_sha256": hashlib.sha256(json.dumps(sorted(ids)).encode()).hexdigest(),
        "criteria": criteria.model_dump(mode="json"), "selector": selector.model_dump(mode="json"),
        "flip_test": flip_test,
    }


def image_ids_of(dataset: CocoDataset, image_ids: Sequence[int] | str | os.PathLike | None) -> list[int]:
    if image_ids is None:
        return dataset.image_ids
    if isinstance(image_ids, (str, os.PathLike)):
        from amateur_drawings.dataset_tools.splits import load_split

        return list(load_split(image_ids, dataset.image_ids).image_ids)
    ids = [int(i) for i in image_ids]
    missing = [i for i in ids if not dataset.has_image(i)]
    if missing:
        raise EvaluationError(f"image_ids: {len(missing)} id(s) not in {dataset.source}, e.g. {missing[:5]}")
    return ids


def evaluate_run(
    out_dir: str | os.PathLike,
    annotations: str | os.PathLike,
    images_dir: str | os.PathLike,
    detector: str | os.PathLike | None = None,
    pose: str | os.PathLike | None = None,
    results: str | os.PathLike | None = None,
    image_ids: Sequence[int] | str | os.PathLike | None = None,
    criteria: SuccessCriteria = SuccessCriteria(),
    workers: int = 1,
    selector: SelectorParams = SelectorParams(),
    flip_test: bool = True,
) -> SuccessEvaluation:
    """Evaluate one run (see the module docstring) and write its files into ``out_dir``.

    ``detector``: a ``.pth``/``.onnx`` path, ``"gt"`` or ``"gt-mask28"``; None takes the detections of
    ``results``. ``pose``: a path or ``"gt"``; None takes ``results``' keypoint records (no pose stage when there
    are none). ``image_ids``: ids, a split manifest path (e.g. ``splits/val.json``) or None for every image.
    """
    annotations, images_dir = Path(annotations), Path(images_dir)
    if not annotations.is_file():
        raise EvaluationError(f"{annotations}: annotations file not found")
    if not images_dir.is_dir():
        raise EvaluationError(f"{images_dir}: images folder not found")
    if detector is None and results is None:
        raise EvaluationError("eval success: give a detector (checkpoint, ONNX, 'gt') or a results file")
    detector_source = parse_source(detector, "detector", (GT, GT_MASK28)) if detector is not None else Source(RESULTS)
    pose_source = parse_source(pose, "pose", (GT,)) if pose is not None else None
    if results is not None:
        result_records = load_results(results)  # a clear error now, not in a worker
        if pose_source is None and any("keypoints" in r for r in result_records):
            pose_source = Source(RESULTS)
    dataset = load_coco(annotations)
    if results is not None:
        _check_results(result_records, dataset, str(results))
        for index, record in enumerate(result_records):
            if "bbox" in record and (not isinstance(record["bbox"], list) or len(record["bbox"]) != 4):
                raise EvaluationError(f"{results}: result {index}: bbox must be [x, y, w, h], got {record['bbox']!r}")
    ids = image_ids_of(dataset, image_ids)
    job = Job(str(annotations), str(images_dir), detector_source, pose_source,
               None if results is None else str(results), criteria, selector, flip_test)
    started = time.perf_counter()
    if workers > 1 and len(ids) > 1:
        predictor(detector_source, "detector")  # a wrong model type fails here, once, not in every worker
        if pose_source is not None:
            predictor(pose_source, "pose")
    records: list[dict] = ordered_flat_map(evaluate_image, ids, worker_init, job, workers, chunks_per_worker=16,
                                                  desc="eval success")
    seconds = time.perf_counter() - started
    summary = summarize_records(records)
    inputs = run_inputs(annotations, images_dir, detector, pose, results, ids, criteria, selector, flip_test)
    evaluation_id = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:16]
    evaluation = {"evaluation_id": evaluation_id, "annotations": str(annotations), "images_dir": str(images_dir),
                  "detector": str(detector) if detector is not None else f"results:{results}",
                  "pose": str(pose) if pose is not None else (f"results:{results}" if pose_source else "none"),
                  "num_images": len(ids), "seconds": round(seconds, 3), "workers": workers}
    out = Path(out_dir)
    paths = {
        "records": atomic_write_text(out / RECORDS_FILE, "".join(json.dumps(r, sort_keys=True) + "\n"
                                                                  for r in records)),
        "summary": atomic_write_json(out / SUMMARY_FILE, {**summary, "paper_rates": PAPER_RATES}, indent=1),
        "report": atomic_write_text(out / REPORT_FILE, markdown_report(summary, evaluation)),
        "evaluation": atomic_write_json(out / EVALUATION_FILE, evaluation, indent=1),
    }
    paths["success"] = atomic_write_json(out / SUCCESS_FILE, {**success_rates(summary), "evaluation_id": evaluation_id,
                                                              "inputs": inputs}, indent=1)  # last: marks it complete
    logger.info("success evaluation of %d figures in %.1f s -> %s", len(records), seconds, out)
    return SuccessEvaluation(records, summary, evaluation, paths)


def load_records(eval_dir: str | os.PathLike) -> tuple[dict, list[dict]]:
    """``(evaluation.json, records)`` of an evaluation folder written by :func:`evaluate_run`."""
    folder = Path(eval_dir)
    evaluation_path, records_path = folder / EVALUATION_FILE, folder / RECORDS_FILE
    for path in (evaluation_path, records_path):
        if not path.is_file():
            raise EvaluationError(f"{path}: not found; is {folder} an `eval success` output folder?")
    evaluation = read_json_file(evaluation_path, "evaluation file", EvaluationError)
    try:
        records = [json.loads(line) for line in read_bounded_text(records_path, "records", EvaluationError)
                   .splitlines() if line.strip()]
    except (json.JSONDecodeError, RecursionError) as error:
        raise EvaluationError(f"{records_path}: unreadable evaluation records: {error}") from None
    if not isinstance(evaluation, dict):
        raise EvaluationError(f"{evaluation_path}: expected a JSON object")
    if "evaluation_id" not in evaluation:
        raise EvaluationError(f"{evaluation_path}: field 'evaluation_id' is missing")
    return evaluation, records
