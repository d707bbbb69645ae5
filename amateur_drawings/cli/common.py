"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse


def add_overrides_argument(parser: argparse.ArgumentParser, example: str) -> None:
    """``--set KEY=VALUE ...``: dotted-key config overrides (see amateur_drawings.config)."""
    parser.add_argument(
        "--set", dest="overrides", metavar="KEY=VALUE", nargs="+", action="extend", default=[],
        help=f"override config values, e.g. --set {example}",
    )


def add_config_arguments(parser: argparse.ArgumentParser, example: str = "seed=1") -> None:
    parser.add_argument("--config", metavar="YAML", help="config file (mmdetection style, `_base_` inheritance)")
    add_overrides_argument(parser, example)


def parse_bbox(text: str) -> tuple[float, float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--bbox: expected x,y,w,h numbers, got {text!r}") from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"--bbox: expected 4 numbers x,y,w,h, got {len(values)}")
    return values  # type: ignore[return-value]
