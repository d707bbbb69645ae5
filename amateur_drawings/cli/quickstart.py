"""``amateur-drawings quickstart``: the main job on the embedded default (synthetic) dataset."""

from __future__ import annotations

import argparse

from amateur_drawings.cli.common import add_config_arguments


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "quickstart",
        help="generate the synthetic default dataset, validate it, and write statistics, splits and a gallery",
        description="Runs the main job on the embedded default dataset. A second run reuses finished steps.",
    )
    parser.add_argument("--out", default="quickstart_out", help="output folder (default: ./quickstart_out)")
    parser.add_argument("--num", type=int, help="number of synthetic images (default from the config: 200)")
    parser.add_argument("--workers", type=int, help="processes for generation (default 2)")
    add_config_arguments(parser, "synth.photo.image_long_side_px=256 splits.val_size=50")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from amateur_drawings.quickstart import QuickstartConfig, run_quickstart

    overrides = list(args.overrides)
    if args.num is not None:
        overrides.append(f"num_images={args.num}")
    if args.workers is not None:
        overrides.append(f"workers={args.workers}")
    resolved = load_config(args.config, QuickstartConfig, overrides)
    result = run_quickstart(args.out, resolved)
    if result.reused:
        print("reused finished steps: " + ", ".join(result.reused))
    print(f"dataset:  {result.annotations}")
    print(f"gallery:  {result.gallery}")
    print(f"stats:    {result.stats_markdown}")
    print(f"splits:   {result.splits_index}")
    print(f"report:   {result.report}")
    return 0
