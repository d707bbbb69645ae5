"""``amateur-drawings train CONFIG [--work-dir DIR] [--resume] [--set KEY=VALUE ...]``: fine-tune one model.

The same command runs on N processes under ``torchrun --nproc_per_node=N -m amateur_drawings.cli.main train ...``.
The training code lives in the ``training`` package, imported only when the command runs (the core never imports
it at module level).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from pathlib import Path

from amateur_drawings.cli.common import add_overrides_argument

DEFAULT_WORK_ROOT = "work_dirs"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "train",
        help="fine-tune the detector or the pose model (resumes automatically)",
        description="Trains the model of CONFIG (configs/train/*.yaml) in the work dir (default work_dirs/<config "
        "stem>): config.resolved.yaml, environment.json, metrics.jsonl, latest.pth (resumable state), best.pth "
        "(best weights) and results.json. A work dir that holds latest.pth is resumed; a killed run started again "
        "ends with the same weights as an uninterrupted one.",
    )
    parser.add_argument("config", help="training config (YAML, `_base_` inheritance)")
    parser.add_argument("--work-dir", help="output folder (default: work_dirs/<config stem>)")
    parser.add_argument("--resume", action="store_true",
                        help="require a checkpoint to resume from (without it, one is used when present)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_overrides_argument(parser, "data.train_size=100 schedule.epochs=24 seed=1")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from training.config import TrainConfig
    from training.tasks import build_task
    from training.trainer import BEST_FILE, CHECKPOINT_FILE, METRICS_FILE, RESULTS_FILE, train

    logging.getLogger("training").setLevel(logging.DEBUG if args.verbose else logging.INFO)
    resolved = load_config(args.config, TrainConfig, args.overrides)
    work_dir = Path(args.work_dir) if args.work_dir else Path(DEFAULT_WORK_ROOT) / Path(args.config).stem
    main_process = int(os.environ.get("RANK", "0")) == 0
    task = build_task(resolved.model)
    if main_process:
        print(f"work dir {work_dir}: metrics {work_dir / METRICS_FILE}, checkpoints {work_dir / CHECKPOINT_FILE} "
              f"and {work_dir / BEST_FILE}", file=sys.stderr)
    result = train(task, resolved.model, work_dir, resolved=resolved, resume=True if args.resume else None,
                   progress=not args.no_progress)
    if main_process:
        metric = resolved.model.early_stopping.metric or task.primary_metric
        best = "none" if result.best_metric is None else f"{result.best_metric:.4f}"
        print(f"{result.status} at iteration {result.iteration}: best {metric} {best} (iteration "
              f"{result.best_iteration}); {work_dir / RESULTS_FILE}")
    return 0
