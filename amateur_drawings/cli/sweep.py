"""``amateur-drawings sweep CONFIG [--sweep-dir DIR] [--set KEY=VALUE ...]``: the training-set-size experiment.

Runs sizes x seeds x {detector, pose} (and the noisy row) as ordinary training runs, skipping finished ones and
resuming half-done ones, then writes results.csv, results.md (paper, Table 1) and map_vs_size.png.
"""

from __future__ import annotations

import argparse
import logging
import shlex
from pathlib import Path

from amateur_drawings.cli.common import add_overrides_argument

DEFAULT_WORK_ROOT = "work_dirs"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep",
        help="train over nested training set sizes and seeds; gather Table 1 (resumable)",
        description="Each run trains in SWEEP_DIR/<task>/size_<n>/seed_<s>/ (noisy row: SWEEP_DIR/<task>/noisy/"
        "seed_<s>/). Finished runs are skipped and half-done ones resume, so the command can simply be repeated. "
        "--gather-only rewrites the result files from the runs finished so far.",
    )
    parser.add_argument("config", help="sweep config (configs/sweep/*.yaml)")
    parser.add_argument("--sweep-dir", help="output folder (default: work_dirs/sweep_<config stem>)")
    parser.add_argument("--gather-only", action="store_true", help="only gather the results of finished runs")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_overrides_argument(parser, "seeds=[0,1,2] sizes=[10,100]")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from training.sweep import SweepConfig, gather, plan, run_sweep

    logging.getLogger("training").setLevel(logging.DEBUG if args.verbose else logging.INFO)
    resolved = load_config(args.config, SweepConfig, args.overrides)
    sweep_dir = Path(args.sweep_dir) if args.sweep_dir else Path(DEFAULT_WORK_ROOT) / f"sweep_{Path(args.config).stem}"
    if args.gather_only:
        files = gather(sweep_dir, plan(resolved.model, sweep_dir))
    else:
        files = run_sweep(resolved, sweep_dir, progress=not args.no_progress)
    print(files["markdown"].read_text(encoding="utf-8"), end="")
    print(f"wrote {files['markdown']}, {files['csv']}, {files['plot']}")
    print(next_steps(sweep_dir))
    return 0


def next_steps(sweep_dir: Path) -> str:
    """Table 1 is done; Table 2 and the report come from these two commands."""
    folder = shlex.quote(str(sweep_dir))
    return (f"next: amateur-drawings eval success-sweep {folder} --workers 2   (animation success: Table 2)\n"
            f"then: amateur-drawings report {folder} --out {shlex.quote(str(sweep_dir / 'report.html'))}")
