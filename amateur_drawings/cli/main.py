"""Entry point of ``amateur-drawings``. Library errors become one line on stderr and exit status 1."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys
from typing import Iterator

from amateur_drawings import __version__
from amateur_drawings.cli import (animate, annotate, data, evaluate, export, filter, models, quickstart, report,
                                  segment, sweep, synth, train)
from amateur_drawings.errors import AmateurDrawingsError, AnnotationError
from amateur_drawings.safety.names import OneLineFormatter, printable_lines
from amateur_drawings.util.fileio import check_not_input, guard_inputs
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
OUTPUT_OPTIONS = ("out", "report", "save_results", "out_dir", "save_character", "polygon_out")
#: Folders a command both reads and writes (its state, logs, decisions): not inputs, not refused.
WORK_FOLDERS = ("work_dir", "sweep_dir", "review_dir", "eval_dir")


def _folder_outputs(args: argparse.Namespace) -> dict[str, tuple[str, ...]]:
    """Output folders and the file names a command writes into them, refused before the command runs
    (``animate PHOTO --save-character DIR`` over ``DIR/texture.png`` would replace the photo with its crop); any
    other name a command writes is refused when it comes to write it (:func:`~amateur_drawings.util.fileio.check_not_input`)."""
    job = (getattr(args, "command", None), getattr(args, "data_command", None), getattr(args, "eval_command", None))
    if job[:2] == ("data", "stats"):
        from amateur_drawings.dataset_tools.stats import STATS_FILES

        return {"out": STATS_FILES}
    if job[:2] == ("data", "compare"):
        from amateur_drawings.dataset_tools.proportions import COMPARE_FILES

        return {"out": COMPARE_FILES}
    if job[:2] == ("data", "split"):
        from amateur_drawings.dataset_tools.splits import INDEX_FILE

        return {"out": (INDEX_FILE,)}
    if job == ("eval", None, "success"):
        from eval.success.run import EVALUATION_FILE, RECORDS_FILE, REPORT_FILE, SUMMARY_FILE
        from eval.tables import SUCCESS_FILE

        return {"out": (RECORDS_FILE, SUMMARY_FILE, REPORT_FILE, EVALUATION_FILE, SUCCESS_FILE)}
    if not getattr(args, "save_character", None):
        return {}
    from amateur_drawings.animate.api import CANDIDATES_FILE
    from amateur_drawings.animate.character import CONFIG_FILE, MASK_FILE, TEXTURE_FILE

    return {"save_character": (TEXTURE_FILE, MASK_FILE, CONFIG_FILE, CANDIDATES_FILE)}


def _values(value) -> list[str]:
    items = value if isinstance(value, (list, tuple)) else [value]
    return [str(item) for item in items if isinstance(item, (str, os.PathLike))]


def _option_label(dest: str, argv: list[str]) -> str:
    """How ``dest`` was written: ``--out-dir`` when given as that option, else ``OUT_DIR`` (a positional)."""
    option = f"--{dest.replace('_', '-')}"
    if any(token == option or token.startswith(option + "=") for token in argv) or dest not in (
            "out_dir", "sweep_dir", "review_dir", "eval_dir"):
        return option
    return dest.upper()


@contextlib.contextmanager
def guarded_command(args: argparse.Namespace, argv: list[str]) -> Iterator[None]:
    """No command writes over its own input. The command runs inside
    :func:`~amateur_drawings.util.fileio.guard_inputs`: every file named on its command line (other than its
    outputs and work folders), and every file it reads from under a folder named there, is an input, and the write
    helpers refuse to replace one (the same path, a link to it or a hard link), in one line naming the file and the
    output option. Output files, and the names :func:`_folder_outputs` declares, are checked before it runs."""
    outputs = [(_option_label(dest, argv), path) for dest in OUTPUT_OPTIONS + WORK_FOLDERS
               for path in _values(getattr(args, dest, None))]
    inputs = [path for dest, value in vars(args).items() if dest not in OUTPUT_OPTIONS + WORK_FOLDERS
              for path in _values(value)]
    with guard_inputs(inputs, outputs):
        for dest, path in outputs:
            check_not_input(path)
        for dest, names in _folder_outputs(args).items():
            for folder in _values(getattr(args, dest, None)):
                for name in names:
                    check_not_input(os.path.join(folder, name))
        yield


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    configure_output(args)
    try:
        with guarded_command(args, argv):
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
