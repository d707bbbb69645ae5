"""``amateur-drawings eval ...``: the evaluation harnesses of :mod:`eval` (issue 4).

Each subcommand is added by one small ``_add_<name>(eval_subparsers)`` function listed in ``SUBCOMMANDS``; a new
harness adds its function there. The ``eval`` package is imported inside the handlers, so the core CLI starts
without it.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

from amateur_drawings.cli.common import add_overrides_argument
from amateur_drawings.cli.eval_map import add_map_subcommand, add_tables_subcommand

from amateur_drawings.config.shipped import shipped_config

#: The shipped success criteria (found through the installed package, not the checkout).
DEFAULT_CRITERIA = shipped_config("eval/success.yaml")


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval", help="score models and methods: animation success (Table 2), mAP, segmentation methods, real "
                     "drawings, review by hand",
        description="Evaluate predictions against ground truth with the paper's animation-success criteria.",
    )
    eval_subparsers = parser.add_subparsers(dest="eval_command", metavar="EVAL_COMMAND", required=True)
    for add in SUBCOMMANDS:
        add(eval_subparsers)


def add_criteria_arguments(parser: argparse.ArgumentParser) -> None:
    """``--criteria YAML`` and ``--set`` overrides of :class:`eval.criteria.SuccessCriteria`."""
    parser.add_argument("--criteria", metavar="YAML",
                        help="success-criteria config (default: configs/eval/success.yaml when present)")
    add_overrides_argument(parser, "segmentation.min_iou=0.8 pose.max_distance_fraction=0.12")


def load_criteria(args: argparse.Namespace):
    from amateur_drawings.config import load_config
    from eval.criteria import SuccessCriteria

    path = args.criteria or (str(DEFAULT_CRITERIA) if DEFAULT_CRITERIA.is_file() else None)
    return load_config(path, SuccessCriteria, args.overrides)


# --- eval segmentation ----------------------------------------------------------------------------------------------


def _add_segmentation(eval_subparsers) -> None:
    parser = eval_subparsers.add_parser(
        "segmentation", help="score a segmentation method beside the image-processing baseline",
        description="Crop every GT figure box, segment it with --method (or read --masks), and report mask IoU, "
                    "boundary F-score, success by the criteria, failure reasons and per-attribute breakdowns, "
                    "with the built-in image-processing baseline side by side.",
    )
    parser.add_argument("annotations", help="COCO annotations with GT masks (e.g. a synthetic annotations.json)")
    parser.add_argument("--images", required=True, help="folder the annotations' file_name values are relative to")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--method", metavar="MODULE:FUNCTION",
                        help="callable (crop_rgb, bbox_xywh, keypoints_or_None) -> (h, w) bool/uint8 mask "
                             "(default: the image-processing baseline itself)")
    source.add_argument("--masks", metavar="DIR", help="predicted masks DIR/<annotation id>.png, full image size")
    parser.add_argument("--with-keypoints", action="store_true",
                        help="pass the GT keypoints (crop coordinates) to --method instead of None")
    parser.add_argument("--out", default="eval_segmentation", help="output folder (default: eval_segmentation)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--worst", type=int, default=8, help="worst cases shown in the reports (default 8)")
    add_criteria_arguments(parser)
    parser.set_defaults(handler=_run_segmentation)


def _run_segmentation(args: argparse.Namespace) -> int:
    from amateur_drawings.config import dump_resolved
    from eval.segmentation_scoring import BASELINE_NAME, CIRCULAR_NOTE, score_segmentation, write_reports

    resolved = load_criteria(args)
    os.makedirs(args.out, exist_ok=True)
    dump_resolved(resolved, args.out)
    scores = score_segmentation(args.annotations, args.images, method=args.method, masks_dir=args.masks,
                                criteria=resolved.model, workers=args.workers, pass_keypoints=args.with_keypoints)
    paths = write_reports(scores, args.out, args.annotations, args.images, worst_count=args.worst)
    overall = scores.summary["overall"]
    ground_truth = scores.summary["ground_truth"]
    if ground_truth["circular"]:
        print(f"warning: {args.annotations}: {CIRCULAR_NOTE}", file=sys.stderr)
    print(json.dumps({
        "figures": scores.summary["figures"],
        "ground_truth": ground_truth["description"],
        "method": scores.method_name,
        "success_rate": overall["method"]["success_rate"],
        "mean_iou": overall["method"]["mean_iou"],
        "baseline_success_rate": overall[BASELINE_NAME]["success_rate"],
        "baseline_mean_iou": overall[BASELINE_NAME]["mean_iou"],
        "report": str(paths["markdown"]),
        "html": str(paths["html"]),
    }))
    return 0


# --- eval success / success-sweep / review / review-import ---------------------------------------------------------


def _add_success(eval_subparsers) -> None:
    parser = eval_subparsers.add_parser(
        "success", help="animation-success rates (paper, Table 2): detection -> crop -> segmentation -> pose",
        description="Run the detector and the pose model (or read a COCO results file) over the images, segment "
                    "each detected crop three ways (Mask R-CNN mask, image-processing mask, the per-image selector) "
                    "and judge every figure by the success criteria; writes records.jsonl (every reason, the "
                    "synthetic attributes), summary.json, report.md and the run's success.json.",
    )
    parser.add_argument("annotations", metavar="ANN.json", help="ground-truth COCO annotations (masks, keypoints)")
    parser.add_argument("--images", required=True, metavar="DIR", help="folder of the annotations' file_name values")
    parser.add_argument("--split", metavar="SPLIT.json",
                        help="evaluate only this split's image ids (e.g. SWEEP_DIR/splits/val.json)")
    parser.add_argument("--detector", metavar="C.pth|M.onnx|gt|gt-mask28",
                        help="detector checkpoint or ONNX model; 'gt' = ground-truth boxes and masks; 'gt-mask28' "
                             "= ground-truth boxes with masks through a 28x28 Mask R-CNN-like grid "
                             "(default: the detections of --results)")
    parser.add_argument("--pose", metavar="C.pth|M.onnx|gt",
                        help="pose checkpoint or ONNX model, or 'gt' (default: the keypoints of --results)")
    parser.add_argument("--results", metavar="R.json", help="COCO results file (bbox + segmentation, keypoints)")
    parser.add_argument("--no-flip-test", action="store_true", help="pose: no flip test")
    parser.add_argument("--out", default="eval_success", help="output folder (default: eval_success)")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    add_criteria_arguments(parser)
    parser.set_defaults(handler=_run_success)


def _run_success(args: argparse.Namespace) -> int:
    from amateur_drawings.config import dump_resolved
    from eval.success.run import evaluate_run

    resolved = load_criteria(args)
    evaluation = evaluate_run(args.out, args.annotations, args.images, detector=args.detector, pose=args.pose,
                              results=args.results, image_ids=args.split, criteria=resolved.model,
                              workers=args.workers, flip_test=not args.no_flip_test)
    dump_resolved(resolved, args.out)
    print(json.dumps({"figures": evaluation.summary["num_figures"], "images": evaluation.summary["num_images"],
                      "rates": evaluation.summary["rates"], "seconds": evaluation.evaluation["seconds"],
                      "report": str(evaluation.paths["report"]), "success": str(evaluation.paths["success"])}))
    return 0


def _add_success_sweep(eval_subparsers) -> None:
    parser = eval_subparsers.add_parser(
        "success-sweep", help="eval success for every run of a finished sweep (writes each run's success.json)",
        description="For every detector/<set>/seed_<s>/best.pth (with the pose run of the same set and seed) of "
                    "SWEEP_DIR, evaluate into SWEEP_DIR/success/<set>/seed_<s>/; runs whose success.json was written "
                    "from the same inputs are skipped. Then `amateur-drawings eval tables SWEEP_DIR` fills Table 2.",
    )
    parser.add_argument("sweep_dir", metavar="SWEEP_DIR")
    parser.add_argument("--annotations", metavar="ANN.json", help="default: the sweep's config.resolved.yaml")
    parser.add_argument("--images", metavar="DIR", help="default: the sweep's config.resolved.yaml")
    parser.add_argument("--split", metavar="SPLIT.json", help="default: SWEEP_DIR/splits/val.json")
    parser.add_argument("--workers", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--force", action="store_true", help="evaluate runs that are up to date too")
    add_criteria_arguments(parser)
    parser.set_defaults(handler=_run_success_sweep)


def _run_success_sweep(args: argparse.Namespace) -> int:
    from eval.success.sweep import evaluate_sweep

    report = evaluate_sweep(args.sweep_dir, args.annotations, args.images, args.split, load_criteria(args).model,
                            workers=args.workers, force=args.force)
    print(json.dumps(report))  # stdout stays JSON; the next step on stderr
    folder = shlex.quote(args.sweep_dir)
    print(f"wrote {Path(args.sweep_dir) / 'success'}/<set>/seed_<s>/success.json\n"
          f"next: amateur-drawings report {folder} --out {shlex.quote(str(Path(args.sweep_dir) / 'report.html'))}",
          file=sys.stderr)
    return 0


def _add_review(eval_subparsers) -> None:
    parser = eval_subparsers.add_parser(
        "review", help="a self-contained HTML page to review an eval success folder by hand",
        description="One card per figure (box, mask and joints overlaid); keys 1 detection, 2 segmentation, "
                    "3 pose toggle fail/pass, a = the rest pass, t note, e export JSON. Import the export with "
                    "`amateur-drawings eval review-import EVAL_DIR export.json`.",
    )
    parser.add_argument("eval_dir", metavar="EVAL_DIR", help="an `eval success` output folder")
    parser.add_argument("--out", metavar="PAGE.html", help="default: EVAL_DIR/review.html")
    parser.add_argument("--segmentation", default="selector", choices=("selector", "image_processing", "maskrcnn"),
                        help="which mask the page shows and the agreement is computed for (default: selector)")
    parser.add_argument("--limit", type=int, help="only the first N figures")
    parser.set_defaults(handler=_run_review)


def _run_review(args: argparse.Namespace) -> int:
    from eval.review import write_review_page

    print(write_review_page(args.eval_dir, args.out, args.segmentation, args.limit))
    return 0


def _add_review_import(eval_subparsers) -> None:
    parser = eval_subparsers.add_parser(
        "review-import", help="import review decisions; human success rates and agreement (accuracy, kappa)",
        description="Append each EXPORT.json (downloaded from the `eval review` page) to EVAL_DIR's decision log "
                    "(another evaluation's file is refused; importing twice appends nothing) and write "
                    "review_agreement_<segmentation>.json and review_decisions_<segmentation>.csv.",
    )
    parser.add_argument("eval_dir", metavar="EVAL_DIR")
    parser.add_argument("exports", nargs="+", metavar="EXPORT.json")
    parser.add_argument("--segmentation", default="selector", choices=("selector", "image_processing", "maskrcnn"))
    parser.set_defaults(handler=_run_review_import)


def _run_review_import(args: argparse.Namespace) -> int:
    from eval.review import import_review

    results = [import_review(args.eval_dir, export, args.segmentation) for export in args.exports]
    result = results[-1]  # the agreement after the last import covers every decision imported
    print(json.dumps({"appended": sum(r["appended"] for r in results), **result["agreement"],
                      "files": {k: str(v) for k, v in result["files"].items()}}))
    return 0


def _add_real(eval_subparsers) -> None:
    parser = eval_subparsers.add_parser(
        "real", help="sim-to-real benchmark: exported models on real drawings (AnimatedDrawings character folders)",
        description="Run the animation path (detect, box, segment, pose) on each character folder's drawing, on a "
                    "synthetic phone photo of it and on its image.png (with bounding_box.yaml) when present; report "
                    "box IoU, mask IoU, PCK@0.05/0.1 and the mean joint error per character (summary.md, "
                    "summary.json) and an overlay per character (overlays/).",
    )
    parser.add_argument("characters", nargs="+", metavar="CHAR_DIR",
                        help="character folders (char_cfg.yaml, mask.png, texture.png[, image.png, bounding_box.yaml])")
    parser.add_argument("--detector", metavar="ONNX",
                        help="exported detector model (default: the one `models build` wrote, as `animate` finds it)")
    parser.add_argument("--pose", metavar="ONNX", help="exported pose model (default: as --detector)")
    parser.add_argument("--segmentation", choices=["image", "maskrcnn", "auto"], default="image",
                        help="the mask that is scored, as `animate --segmentation` (default: image)")
    parser.add_argument("--views", nargs="+", choices=["drawing", "synthetic-photo", "photo"],
                        default=["drawing", "synthetic-photo", "photo"], help="inputs to run (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic photos (default 0)")
    parser.add_argument("--no-flip-test", action="store_true",
                        help="pose: no flip test (default: as the pose model's metadata says, as `animate` does)")
    parser.add_argument("--out", default="eval_real", help="output folder (default: eval_real)")
    parser.set_defaults(handler=_run_real)


def _run_real(args: argparse.Namespace) -> int:
    from amateur_drawings.cli.models import resolve_models
    from eval.real import evaluate_real, summary_markdown

    detector, pose = resolve_models(args.detector, args.pose, "eval real")
    summary = evaluate_real(args.characters, detector, pose, args.out, segmentation=args.segmentation,
                            views=[view.replace("-", " ") for view in args.views], seed=args.seed,
                            flip_test=False if args.no_flip_test else None)
    print(summary_markdown(summary), end="")
    print(f"wrote {Path(args.out) / 'summary.md'}, summary.json and overlays/")
    return 0


#: One function per ``eval`` subcommand; each adds its parser to the ``eval`` subparsers.
SUBCOMMANDS = (_add_segmentation, add_map_subcommand, add_tables_subcommand, _add_success, _add_success_sweep,
               _add_review, _add_review_import, _add_real)
