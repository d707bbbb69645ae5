"""``amateur-drawings export CHECKPOINT --out MODEL.onnx [--quantize-int8] [--fixed-size HxW] [--opset N]``: a
checkpoint to a parity-checked ONNX;
``amateur-drawings export --from-sweep SWEEP_DIR --out-dir DIR``: the best detector and pose model of a sweep."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "export",
        help="export a detector or pose checkpoint to ONNX (with an onnxruntime parity check)",
        description=(
            "Export CHECKPOINT (written by `amateur-drawings train`) to ONNX, check it with onnx.checker and against "
            "torch with onnxruntime on synthetic drawings, and write MODEL.onnx.parity.json beside it. Fails, "
            "writing no model, when onnxruntime disagrees with torch."
        ),
    )
    parser.add_argument("checkpoint", nargs="?",
                        help="model checkpoint (.pth) with model_state, task, model_config, config_sha256")
    parser.add_argument("--out", help="output ONNX file (with CHECKPOINT)")
    parser.add_argument("--from-sweep", metavar="SWEEP_DIR",
                        help="instead of CHECKPOINT: export the sweep's best detector and pose runs (largest training "
                             "set, best validation mAP among its seeds) as DIR/detector.onnx and DIR/pose.onnx")
    parser.add_argument("--out-dir", help="output folder with --from-sweep")
    parser.add_argument("--quantize-int8", action="store_true",
                        help="also write MODEL.int8.onnx: static int8 quantisation (QDQ, per-channel weights) "
                             "calibrated on synthetic drawings, written only when no accuracy metric on synthetic "
                             "validation photos (detector: box and mask mAP; pose: keypoint mAP, PCK@0.1) drops by "
                             "more than --int8-max-loss points; otherwise the command fails after the float export")
    parser.add_argument("--int8-max-loss", type=float, default=1.0, metavar="POINTS",
                        help="largest accuracy drop (points of 100) an INT8 copy may have (default 1.0)")
    parser.add_argument("--int8-validation-images", type=int, default=12, metavar="N",
                        help="synthetic validation photos the INT8 copy is judged on (default 12)")
    parser.add_argument("--parity-samples", type=int, default=2, metavar="N",
                        help="synthetic images (detector) or crops (pose) for the parity check (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic parity inputs")
    parser.add_argument("--fixed-size", metavar="HxW",
                        help="detector: a fixed-size export (input H x W, multiples of 32; the photo's detection copy "
                             "is fitted into it, padded with the ImageNet mean) instead of any height and width")
    parser.add_argument("--opset", type=int, default=17,
                        help="ONNX opset (default 17, the contract's; 12-21 export with parity, docs/models.md)")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.errors import AmateurDrawingsError
    from amateur_drawings.util.progress import progress_bar

    if args.from_sweep:
        if args.checkpoint or args.out or not args.out_dir:
            raise AmateurDrawingsError("export --from-sweep SWEEP_DIR takes --out-dir DIR (and no CHECKPOINT/--out)")
        from training.sweep import best_checkpoints

        best = best_checkpoints(args.from_sweep)
        if not best:
            raise AmateurDrawingsError(f"{args.from_sweep}: no finished detector or pose run to export")
        with progress_bar(total=len(best), desc="export", unit="model") as bar:
            for task, chosen in sorted(best.items()):
                bar.set_postfix_str(task)
                out = str(Path(args.out_dir) / f"{task}.onnx")
                _export(args, str(chosen.checkpoint), out,
                        {"from": f"{task} size {chosen.size} seed {chosen.seed} ({chosen.metric} {chosen.value:.3f})"})
                bar.update(1)
        return 0
    if not args.checkpoint or not args.out:
        raise AmateurDrawingsError("export: give CHECKPOINT --out MODEL.onnx, or --from-sweep SWEEP_DIR --out-dir DIR")
    with progress_bar(total=1, desc="export", unit="model") as bar:
        _export(args, args.checkpoint, args.out, {})
        bar.update(1)
    return 0


def _export(args: argparse.Namespace, checkpoint: str, out: str, extra: dict) -> None:
    from training.export import OPSETS, export_checkpoint

    from amateur_drawings.errors import AmateurDrawingsError

    fixed_hw = None
    if args.fixed_size:
        from amateur_drawings.inference.detector import check_fixed_hw

        height, _, width = args.fixed_size.lower().partition("x")
        if not (height.strip().isdigit() and width.strip().isdigit()):
            raise AmateurDrawingsError(f"export --fixed-size: expected HxW (e.g. 800x1312), got {args.fixed_size!r}")
        fixed_hw = check_fixed_hw((height, width), "export --fixed-size")
    if args.opset not in OPSETS:
        raise AmateurDrawingsError(f"export --opset {args.opset}: the export is checked at opsets {OPSETS[0]}-"
                                   f"{OPSETS[-1]}")
    report = export_checkpoint(checkpoint, out, quantize=args.quantize_int8, num_samples=args.parity_samples,
                               seed=args.seed, int8_max_loss_points=args.int8_max_loss,
                               int8_validation_images=args.int8_validation_images, fixed_hw=fixed_hw,
                               opset=args.opset)
    summary = {"model": out, "task": report["task"], **extra, "parity": "passed" if report["passed"] else "failed",
               "parity_report": f"{out}.parity.json"}
    if "int8" in report:
        summary["int8"] = report["int8"]["path"] if report["int8"]["ok"] else f"failed: {report['int8']['error']}"
        if "accuracy" in report["int8"]:
            summary["int8_loss_points"] = report["int8"]["accuracy"]["loss_points"]
    print(json.dumps(summary))
    if "int8" in report and not report["int8"]["ok"]:
        raise AmateurDrawingsError(f"export --quantize-int8: {report['int8']['error']} (details in {out}.parity.json)")
