"""Argument helpers shared by the subcommands."""

from __future__ import annotations

import argparse
import sys
from typing import Callable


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


#: One spelling for "review pages, then import the decisions" in every command group: ``GROUP review ...`` writes the
#: pages, ``GROUP review-import WHERE EXPORT.json ...`` imports the exports and writes what they decide.
OLD_SPELLING_NOTE = ("note: `amateur-drawings {old}` is now `amateur-drawings {new}`; the old spelling goes in a later "
                     "release")


def note_old_spelling(old: str, new: str) -> None:
    print(OLD_SPELLING_NOTE.format(old=old, new=new), file=sys.stderr)


def add_old_spelling(commands, old: str, new: str, add_arguments: Callable[[argparse.ArgumentParser], None],
                     handler: Callable[[argparse.Namespace], int]) -> None:
    """``old`` kept as a command that takes ``new``'s arguments, says the new spelling and runs ``new``'s handler
    (``old`` and ``new`` are spelt without the leading ``amateur-drawings``)."""
    parser = commands.add_parser(old.split()[-1], help=f"old spelling of `{new}` (says so, then runs it)")
    add_arguments(parser)

    def run_old_spelling(args: argparse.Namespace) -> int:
        note_old_spelling(old, new)
        return handler(args)

    parser.set_defaults(handler=run_old_spelling)
