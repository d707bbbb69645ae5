"""``amateur-drawings eval map`` (COCO mAP) and ``amateur-drawings eval tables`` (the paper's Tables 1 and 2).

Both are subcommands of the ``eval`` group: :func:`add_map_subcommand` and :func:`add_tables_subcommand` take the
group's subparsers.
"""

from __future__ import annotations

import argparse
import json


def _sigmas(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--oks-sigmas: expected comma-separated numbers, got {text!r}") from None


def _iou_types(text: str) -> tuple[str, ...]:
    return tuple(t.strip() for t in text.split(",") if t.strip())


def add_map_subcommand(subparsers) -> None:
    parser = subparsers.add_parser(
        "map",
        help="COCO mAP [.5:.95], AP50, AP75 and AR of a results file, a checkpoint or an ONNX model",
        description=(
            "Score predictions against ANN.json with pycocotools' COCOeval. Predictions come from a COCO results "
            "file, a torch checkpoint (`amateur-drawings train`) or an exported ONNX model: a detector gives bbox "
            "and segm, a pose model keypoints, computed on the ground-truth boxes (the paper's top-down setting)."
        ),
    )
    parser.add_argument("annotations", metavar="ANN.json", help="ground-truth COCO annotations")
    parser.add_argument("--images", metavar="DIR", help="image folder (needed with --checkpoint or --onnx)")
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--results", metavar="R.json", help="COCO results file")
    source.add_argument("--checkpoint", metavar="C.pth", help="detector or pose model checkpoint")
    source.add_argument("--onnx", metavar="M.onnx", help="detector or pose model exported with `amateur-drawings export`")
    parser.add_argument("--iou-types", type=_iou_types, default=None, metavar="bbox,segm,keypoints",
                        help="iou types to score (default: all three for a results file, the model's own otherwise)")
    parser.add_argument("--oks-sigmas", type=_sigmas, default=None, metavar="0.026,...",
                        help="17 per-keypoint OKS sigmas (default: COCO's)")
    parser.add_argument("--no-flip-test", action="store_true", help="pose: no flip test (default: flip test on)")
    parser.add_argument("--save-results", metavar="R.json", help="also write the predictions as a COCO results file")
    parser.add_argument("--out", metavar="metrics.json", help="write the metrics as JSON")
    parser.set_defaults(handler=run_map)


def run_map(args: argparse.Namespace) -> int:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.util.fileio import atomic_write_json
    from amateur_drawings.coco.evaluation import EvaluationError, check_sigmas, evaluate_results, format_metrics

    check_sigmas(args.oks_sigmas)  # fail before a long prediction run
    ground_truth = load_coco(args.annotations)
    iou_types = args.iou_types
    if args.results is not None:
        from amateur_drawings.coco.results import load_result_records

        # Every record checked first (types, finite scores): a string bbox or a NaN score is an error naming it.
        results, source = load_result_records(args.results, ground_truth), args.results
        iou_types = iou_types or ("bbox", "segm", "keypoints")
    else:
        if args.images is None:
            raise EvaluationError("--images DIR is needed to run a model (--checkpoint or --onnx)")
        from eval.predict import predict_file

        source = args.checkpoint if args.checkpoint is not None else args.onnx
        task, results = predict_file(source, ground_truth, args.images, flip_test=not args.no_flip_test)
        iou_types = iou_types or (("bbox", "segm") if task == "detector" else ("keypoints",))
        if args.save_results:
            atomic_write_json(args.save_results, results)
    metrics = evaluate_results(ground_truth, results, iou_types, oks_sigmas=args.oks_sigmas)
    print(f"{source} on {args.annotations} ({len(ground_truth)} images)")
    print(format_metrics(metrics))
    if args.out:
        atomic_write_json(args.out, {"annotations": str(args.annotations), "predictions": str(source),
                                     "metrics": metrics}, indent=2)
    return 0


def add_tables_subcommand(subparsers) -> None:
    parser = subparsers.add_parser(
        "tables",
        help="the paper's Tables 1 and 2 and the three-panel figure from a sweep directory",
        description=(
            "Read SWEEP_DIR (written by `amateur-drawings sweep`: <task>/size_<n>/seed_<s>/results.json, and "
            "success.json where the success evaluation wrote one) and write table1.csv/.md, table2.csv/.md and "
            "figure.png beside the paper's own numbers (labelled 'paper (real data)')."
        ),
    )
    parser.add_argument("sweep_dir", metavar="SWEEP_DIR")
    parser.add_argument("--out", metavar="DIR", help="output folder (default: SWEEP_DIR/tables)")
    parser.set_defaults(handler=run_tables)


def run_tables(args: argparse.Namespace) -> int:
    from eval.tables import write_tables

    files = write_tables(args.sweep_dir, args.out)
    print(json.dumps({key: str(path) for key, path in files.items()}))
    return 0


__all__ = ["add_map_subcommand", "add_tables_subcommand"]
