"""``amateur-drawings eval ...``: the evaluation harnesses of :mod:`eval` (issue 4).

Each subcommand is added by one small ``_add_<name>(eval_subparsers)`` function listed in ``SUBCOMMANDS``; a new
harness adds its function there. The ``eval`` package is imported inside the handlers, so the core CLI starts
without it.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from amateur_drawings.cli.common import add_overrides_argument
from amateur_drawings.cli.eval_map import add_map_subcommand, add_tables_subcommand

DEFAULT_CRITERIA = Path(__file__).resolve().parents[2] / "configs" / "eval" / "success.yaml"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval", help="evaluation harnesses (segmentation scoring, ...)",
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
    from eval.segmentation_scoring import BASELINE_NAME, score_segmentation, write_reports

    resolved = load_criteria(args)
    os.makedirs(args.out, exist_ok=True)
    dump_resolved(resolved, args.out)
    scores = score_segmentation(args.annotations, args.images, method=args.method, masks_dir=args.masks,
                                criteria=resolved.model, workers=args.workers, pass_keypoints=args.with_keypoints)
    paths = write_reports(scores, args.out, args.annotations, args.images, worst_count=args.worst)
    overall = scores.summary["overall"]
    print(json.dumps({
        "figures": scores.summary["figures"],
        "method": scores.method_name,
        "success_rate": overall["method"]["success_rate"],
        "mean_iou": overall["method"]["mean_iou"],
        "baseline_success_rate": overall[BASELINE_NAME]["success_rate"],
        "baseline_mean_iou": overall[BASELINE_NAME]["mean_iou"],
        "report": str(paths["markdown"]),
        "html": str(paths["html"]),
    }))
    return 0


#: One function per ``eval`` subcommand; each adds its parser to the ``eval`` subparsers.
SUBCOMMANDS = (_add_segmentation, add_map_subcommand, add_tables_subcommand)
