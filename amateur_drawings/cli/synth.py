"""``amateur-drawings synth OUT_DIR --num N --seed S [--workers W]``: write a synthetic drawings dataset."""

from __future__ import annotations

import argparse

from amateur_drawings.cli.common import add_config_arguments


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "synth",
        help="generate synthetic photos of children's drawings with exact ground truth",
        description="Writes OUT_DIR/annotations.json (COCO), OUT_DIR/annotations_noisy.json (user-accepted style "
        "label noise, unless --no-noise) and OUT_DIR/images/. Deterministic per seed and index; an interrupted "
        "run resumes where it stopped.",
    )
    parser.add_argument("out_dir")
    parser.add_argument("--num", type=int, required=True, help="number of images")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1, help="processes (output is identical for any count)")
    parser.add_argument("--no-noise", action="store_true", help="do not write the noisy annotation copy")
    add_config_arguments(parser, "photo.image_long_side_px=256 label_noise.bbox_rate=0.5")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from amateur_drawings.synth import SynthConfig, write_dataset

    config = load_config(args.config, SynthConfig, args.overrides).model
    path = write_dataset(args.out_dir, args.num, seed=args.seed, workers=args.workers, config=config,
                         noisy=not args.no_noise)
    print(f"wrote {path}")
    return 0
