"""``amateur-drawings quickstart``: the main job on the embedded default (synthetic) dataset."""

from __future__ import annotations

import argparse

from amateur_drawings.cli.common import add_config_arguments


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "quickstart",
        help="the main job on the synthetic default dataset: data, a small sweep, evaluation, export, animation",
        description="Runs the whole chain on the embedded default dataset: synthetic dataset (validated, with "
                    "statistics, splits and a gallery) -> small training-set-size sweep -> animation-success "
                    "evaluation and the paper's tables -> ONNX export of the best models -> animated GIFs of a "
                    "synthetic drawing (through the exported models) and of the sample character char1 -> "
                    "report.html. A second run reuses finished work.",
    )
    parser.add_argument("--out", default="quickstart_out", help="output folder (default: ./quickstart_out)")
    parser.add_argument("--num", type=int, help="number of synthetic images (default from the config: 200)")
    parser.add_argument("--workers", type=int, help="processes for generation and evaluation (default 2)")
    parser.add_argument("--data-only", action="store_true",
                        help="stop after the data steps (no training, evaluation, export or animation)")
    add_config_arguments(parser, "synth.photo.image_long_side_px=256 splits.val_size=50")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from amateur_drawings.dataset_tools.quickstart import QuickstartConfig, run_quickstart

    overrides = list(args.overrides)
    if args.num is not None:
        overrides.append(f"num_images={args.num}")
    if args.workers is not None:
        overrides.append(f"workers={args.workers}")
    if args.data_only:
        overrides.append("chain.enabled=false")
    resolved = load_config(args.config, QuickstartConfig, overrides)
    result = run_quickstart(args.out, resolved)
    if result.reused:
        print("reused finished steps: " + ", ".join(result.reused))
    print(f"dataset:  {result.annotations}")
    print(f"gallery:  {result.gallery}")
    print(f"stats:    {result.stats_markdown}")
    print(f"splits:   {result.splits_index}")
    if not resolved.model.chain.enabled:
        print(f"report:   {result.report}")
        return 0
    from amateur_drawings.cli.quickstart_chain import run_chain

    chain = run_chain(result, resolved.model.chain, resolved.model.workers, progress=True)  # a bar on a terminal, lines in a log, none with -q
    from training.sweep_layout import SweepLayout

    print(f"sweep:    {chain.sweep_dir} (tables: {SweepLayout(chain.sweep_dir).tables_dir})")
    for task, path in chain.models.items():
        print(f"{task + ':':9s} {path}")
    for animation in chain.animations:
        if "error" in animation:
            print(f"GIF:      {animation['name']}: not made: {animation['error']}")
        else:
            print(f"GIF:      {animation['gif']} ({animation['source']})")
    print(f"report:   {chain.report_html} (and {chain.report_markdown.name})")
    return 0
