"""Entry point of ``amateur-drawings``. Library errors become one line on stderr and exit status 1."""

from __future__ import annotations

import argparse
import logging
import os
import sys

from amateur_drawings import __version__
from amateur_drawings.cli import (animate, annotate, data, evaluate, export, filter, models, quickstart, report,
                                  segment, sweep, synth, train)
from amateur_drawings.errors import AmateurDrawingsError, AnnotationError, OutputError
from amateur_drawings.safety.names import OneLineFormatter, printable, printable_lines
from amateur_drawings.util.progress import set_progress_mode

LOG_LEVELS = ("debug", "info", "warning", "error")
DESCRIPTION = """\
An open toolkit for amateur (mostly children's) drawings of the human figure, after "A Method for Animating
Children's Drawings of the Human Figure" (Smith et al.): read and validate COCO annotations, generate synthetic
drawings with exact ground truth, segment figures, train, sweep and export the detector and pose models, evaluate
them (the paper's Tables 1 and 2), curate a new drawing collection, correct boxes, masks and joints in a browser
editor (or in Label Studio / CVAT) and animate drawings."""
EPILOG = """\
Start here: `amateur-drawings quickstart` (the whole chain on synthetic data, a few minutes on 2 cores), or
`amateur-drawings animate --character char1 --motion zombie --out zombie.gif` (a shipped real drawing).
`amateur-drawings COMMAND --help` describes each command."""
COMMANDS = (quickstart, synth, data, segment, train, sweep, export, filter, models, animate, annotate, evaluate,
            report)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="amateur-drawings", description=DESCRIPTION, epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages (as --log-level debug)")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress bars or progress lines, errors only in the log")
    parser.add_argument("--log-level", choices=LOG_LEVELS, help="log messages at this level and above "
                        "(default: warning; info adds what each step does)")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.register(subparsers)
    list_commands_when_bare(parser)
    return parser


def list_commands_when_bare(parser: argparse.ArgumentParser) -> None:
    """A command (or command group) given without its subcommand prints its help, the list of its subcommands,
    instead of argparse's one line "the following arguments are required: COMMAND"."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and action.required:
            action.required = False
            parser.set_defaults(handler=lambda args, shown=parser: print_commands(shown))
            for child in action.choices.values():
                list_commands_when_bare(child)


def print_commands(parser: argparse.ArgumentParser) -> int:
    """The help of a command group, on stdout; exit status 2 (nothing was run), as a missing argument."""
    print(parser.format_help(), end="")
    return 2


def configure_output(args: argparse.Namespace) -> None:
    """Log level and progress mode for this run (and the worker processes it spawns)."""
    level = args.log_level or ("debug" if args.verbose else "error" if args.quiet else "warning")
    handler = logging.StreamHandler()
    handler.setFormatter(OneLineFormatter("%(levelname)s %(name)s: %(message)s"))  # a file name cannot forge a line
    logging.basicConfig(level=getattr(logging, level.upper()), handlers=[handler])
    set_progress_mode("quiet" if args.quiet else "auto")


#: The longest line an error prints (the rest is counted, not shown).
MAX_LINE = 2_000


def format_error(error: AmateurDrawingsError) -> str:
    """Every line of the error (all problems of a config, every bad ``--set`` value), and a hint only where it
    applies: ``data validate`` checks annotation files, nothing else."""
    lines = printable_lines(str(error).strip("\n")).split("\n") if str(error).strip("\n") else [type(error).__name__]
    # A line naming every joint of a 3,000-joint file helps no one: each line stops after MAX_LINE characters.
    lines = [line if len(line) <= MAX_LINE else f"{line[:MAX_LINE]} ... ({len(line) - MAX_LINE:,} more characters)"
             for line in lines]
    if isinstance(error, AnnotationError) and error.problems:
        lines.append("hint: " + (error.hint if error.hint is not None else
                                 "`amateur-drawings data validate ANNOTATIONS.json` writes every problem to a JSON "
                                 "report"))
    return "error: " + "\n".join(lines)


#: The options that name what a command writes; every other path argument is something it reads.
OUTPUT_OPTIONS = ("out", "report", "save_results", "out_dir", "save_character")


def _folder_outputs(args: argparse.Namespace) -> dict[str, tuple[str, ...]]:
    """Output folders and the file names a command writes into them (``animate PHOTO --save-character DIR`` over
    ``DIR/texture.png`` would replace the photo with its crop)."""
    if not getattr(args, "save_character", None):
        return {}
    from amateur_drawings.animate.api import CANDIDATES_FILE
    from amateur_drawings.animate.character import CONFIG_FILE, MASK_FILE, TEXTURE_FILE

    return {"save_character": (TEXTURE_FILE, MASK_FILE, CONFIG_FILE, CANDIDATES_FILE)}


def refuse_writing_over_inputs(args: argparse.Namespace) -> None:
    """No command writes over its own input: an output option naming the same file as any input argument (the
    same path, a link to it or a hard link: ``os.path.samefile``), or an output folder holding an input under a name
    the command writes there, is refused before the command runs."""
    def values(value) -> list[str]:
        items = value if isinstance(value, (list, tuple)) else [value]
        return [str(item) for item in items if isinstance(item, (str, os.PathLike))]

    outputs = [(dest, path) for dest in OUTPUT_OPTIONS for path in values(getattr(args, dest, None))]
    outputs += [(dest, os.path.join(folder, name)) for dest, names in _folder_outputs(args).items()
                for folder in values(getattr(args, dest, None)) for name in names]
    inputs = [path for dest, value in vars(args).items() if dest not in OUTPUT_OPTIONS for path in values(value)]
    for dest, output in outputs:
        if not os.path.isfile(output):
            continue
        for source in inputs:
            if os.path.isfile(source) and os.path.samefile(output, source):
                raise OutputError(f"--{dest.replace('_', '-')} {printable(output)}: is the input "
                                  f"{printable(source)}; write to another file (a command never writes over its "
                                  f"input)")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_output(args)
    try:
        refuse_writing_over_inputs(args)
        return int(args.handler(args) or 0)
    except AmateurDrawingsError as error:
        print(format_error(error), file=sys.stderr)
        return 1
    except RecursionError:  # a reader without its own check met input nested thousands deep (JSON, a tree)
        print("error: an input is nested too deeply to read (RecursionError)", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
