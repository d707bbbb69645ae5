"""``eval success`` over a whole sweep: every (training set, seed) pair of best checkpoints, resumable."""

from __future__ import annotations

import logging
import os
from collections import defaultdict
from pathlib import Path
from typing import Sequence

from amateur_drawings.coco import load_coco
from amateur_drawings.coco.evaluation import EvaluationError
from amateur_drawings.segment.selector import SelectorParams
from amateur_drawings.util.fileio import atomic_write_json, read_json_file
from eval.criteria import SuccessCriteria
from eval.success.names import GT
from eval.success.run import evaluate_run, image_ids_of, run_inputs
from eval.tables import SUCCESS_FILE
from training.sweep_layout import RunLayout

logger = logging.getLogger(__name__)


def _sweep_defaults(sweep_dir: Path) -> tuple[str | None, str | None, str | None]:
    """``(annotations, images_dir, val split)`` recorded by the sweep (``config.resolved.yaml``, ``splits/``)."""
    from training.sweep_layout import SweepLayout

    layout = SweepLayout(sweep_dir)
    annotations = images_dir = None
    config_path = layout.resolved_config
    splits_dir = layout.splits_dir
    if config_path.is_file():
        from amateur_drawings.config.loader import read_yaml_file

        tree = read_yaml_file(config_path) or {}
        if not isinstance(tree, dict):
            raise EvaluationError(f"{config_path}: expected a mapping of config keys")
        annotations, images_dir = tree.get("annotations"), tree.get("images_dir")
        if tree.get("splits_dir"):
            splits_dir = Path(tree["splits_dir"])
    split = splits_dir / layout.val_split.name
    return annotations, images_dir, str(split) if split.is_file() else None


def evaluate_sweep(
    sweep_dir: str | os.PathLike,
    annotations: str | os.PathLike | None = None,
    images_dir: str | os.PathLike | None = None,
    image_ids: Sequence[int] | str | os.PathLike | None = None,
    criteria: SuccessCriteria = SuccessCriteria(),
    workers: int = 1,
    force: bool = False,
    checkpoint: str = RunLayout.BEST,
) -> list[dict]:
    """Evaluate every (training set, seed) of a finished sweep: ``detector/<set>/seed_<s>/best.pth`` with
    ``pose/<set>/seed_<s>/best.pth`` (a missing one: that stage is not judged and ground truth stands in), into
    ``SWEEP_DIR/success/<set>/seed_<s>/`` with its ``success.json``. Resumable: a run whose ``success.json`` was
    written from the same inputs (checkpoint files, annotations, image ids, criteria) is skipped. Defaults come from
    the sweep's ``config.resolved.yaml`` and ``splits/val.json``. Returns one ``{"train_set", "seed", "out_dir",
    "status"}`` per run."""
    from training.sweep_layout import SweepLayout, train_set_sort_key

    sweep_dir = Path(sweep_dir)
    layout = SweepLayout(sweep_dir)
    if not sweep_dir.is_dir():
        raise EvaluationError(f"{sweep_dir}: sweep folder not found")
    default_annotations, default_images, default_split = _sweep_defaults(sweep_dir)
    annotations = annotations or default_annotations
    images_dir = images_dir or default_images
    image_ids = image_ids if image_ids is not None else default_split
    if annotations is None or images_dir is None:
        raise EvaluationError(f"{sweep_dir}: no config.resolved.yaml naming annotations and images_dir; "
                              "give --annotations and --images")
    if not Path(annotations).is_file():
        raise EvaluationError(f"{annotations}: annotations file not found")
    ids = image_ids_of(load_coco(annotations), image_ids)
    pairs: dict[tuple[int | str, int], dict[str, Path]] = defaultdict(dict)
    for run in layout.runs():
        path = run.work_dir / checkpoint
        if path.is_file():
            pairs[(run.size, run.seed)][run.task] = path
    report = []
    for (size, seed), models in sorted(pairs.items(), key=lambda item: (train_set_sort_key(item[0][0]), item[0][1])):
        out = layout.success_dir(size, seed)
        train_set = out.parent.name
        detector = str(models.get("detector", GT))
        pose = str(models["pose"]) if "pose" in models else GT
        wanted = run_inputs(Path(annotations), Path(images_dir), detector, pose, None, ids, criteria, SelectorParams(),
                         True)
        existing = out / SUCCESS_FILE
        if not force and existing.is_file():
            try:
                if read_json_file(existing, "success record", EvaluationError).get("inputs") == wanted:
                    report.append({"train_set": train_set, "seed": seed, "out_dir": str(out), "status": "up to date"})
                    continue
            except (EvaluationError, AttributeError):  # damaged: evaluated again
                pass
        logger.info("success evaluation: %s seed %d (detector %s, pose %s)", train_set, seed, detector, pose)
        evaluation = evaluate_run(out, annotations, images_dir, detector=detector, pose=pose, image_ids=ids,
                                  criteria=criteria, workers=workers)
        if "detector" not in models or "pose" not in models:  # ground truth stood in: keep only the judged stages
            content = read_json_file(evaluation.paths["success"], "success record", EvaluationError)
            judged = set()
            if "detector" in models:
                judged |= {"detection", "segmentation_maskrcnn", "segmentation_image_processing"}
            if "pose" in models:
                judged |= {"pose"}
            content["rates"] = {k: v for k, v in content["rates"].items() if k in judged}
            content["selector_rates"] = {k: v for k, v in content["selector_rates"].items()
                                         if "detector" in models and k.startswith("segmentation")}
            content["ground_truth_stands_in_for"] = [t for t in ("detector", "pose") if t not in models]
            atomic_write_json(evaluation.paths["success"], content, indent=1)
        report.append({"train_set": train_set, "seed": seed, "out_dir": str(out), "status": "evaluated"})
    return report
