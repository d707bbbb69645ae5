"""``amateur-drawings export CHECKPOINT --out MODEL.onnx [--quantize-int8]``: a checkpoint to a parity-checked ONNX."""

from __future__ import annotations

import argparse
import json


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
    parser.add_argument("checkpoint", help="model checkpoint (.pt) with model_state, task, model_config, config_sha256")
    parser.add_argument("--out", required=True, help="output ONNX file")
    parser.add_argument("--quantize-int8", action="store_true",
                        help="also write MODEL.int8.onnx (dynamic int8 quantisation) and report its accuracy change")
    parser.add_argument("--parity-samples", type=int, default=2, metavar="N",
                        help="synthetic images (detector) or crops (pose) for the parity check (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic parity inputs")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from training.export import export_checkpoint

    report = export_checkpoint(args.checkpoint, args.out, quantize=args.quantize_int8,
                               num_samples=args.parity_samples, seed=args.seed)
    summary = {"model": args.out, "task": report["task"], "parity": "passed" if report["passed"] else "failed",
               "parity_report": f"{args.out}.parity.json"}
    if "int8" in report:
        summary["int8"] = report["int8"]["path"] if report["int8"]["ok"] else f"failed: {report['int8']['error']}"
    print(json.dumps(summary))
    return 0
