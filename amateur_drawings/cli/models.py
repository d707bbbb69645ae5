"""``amateur-drawings models build OUT_DIR``: train and export the default detector and pose models, and where
``animate PHOTO`` finds them.

The default location is ``$AMATEUR_DRAWINGS_MODELS`` when set, else ``~/.cache/amateur-drawings/models``; a build
into that folder (``amateur-drawings models build ~/.cache/amateur-drawings/models``, or with no OUT_DIR) makes
``animate PHOTO`` work without ``--detector``/``--pose``.
"""

from __future__ import annotations

import argparse
import logging
import os
import shlex
from pathlib import Path

from amateur_drawings.cli.common import add_overrides_argument

MODELS_ENV = "AMATEUR_DRAWINGS_MODELS"
DETECTOR_FILE, POSE_FILE = "detector.onnx", "pose.onnx"
BUILD_COMMAND = "amateur-drawings models build"
#: The measured duration of a build (configs/models_build/default.yaml says the same, with the data).
BUILD_DURATION = ("How long: the default recipe's build took 115 min 53 s on the shared 2-core machine at a load "
                  "average of 12-24 and 1,301 CPU seconds, projected from them at 12.2 minutes on 2 idle cores "
                  "(`python bench/bench_models_build.py` measures it); --config configs/models_build/long.yaml "
                  "(1,200 photos, 1,800 + 1,600 iterations) about 26. A second run with nothing changed only checks "
                  "what is done.")


def default_models_dir() -> Path:
    """``$AMATEUR_DRAWINGS_MODELS``, else ``~/.cache/amateur-drawings/models``."""
    value = os.environ.get(MODELS_ENV)
    return Path(value).expanduser() if value else Path.home() / ".cache" / "amateur-drawings" / "models"


def default_models() -> tuple[Path, Path] | None:
    """The built detector and pose models in :func:`default_models_dir`, or None when either is missing."""
    folder = default_models_dir()
    detector, pose = folder / DETECTOR_FILE, folder / POSE_FILE
    return (detector, pose) if detector.is_file() and pose.is_file() else None


def resolve_models(detector: str | None, pose: str | None, command: str, error=None) -> tuple[str, str]:
    """``detector``/``pose`` as given, each missing one taken from :func:`default_models`; ``error`` (an
    :class:`~amateur_drawings.errors.AmateurDrawingsError` class, default ``ConfigError``) names ``command`` and how
    to build them when they are not there."""
    from amateur_drawings.errors import ConfigError

    if detector is not None and pose is not None:
        return str(detector), str(pose)
    found = default_models()
    if found is None:
        raise (error or ConfigError)(f"{command} needs --detector DET.onnx and --pose POSE.onnx, or the default "
                                     f"models in {default_models_dir()} (${MODELS_ENV}): build them with "
                                     f"`{BUILD_COMMAND}`")
    return str(detector or found[0]), str(pose or found[1])


def register(subparsers) -> None:
    parser = subparsers.add_parser("models", help="the default detector and pose models (build)",
                                   description="Build the default models that `animate PHOTO` uses.")
    models_subparsers = parser.add_subparsers(dest="models_command", metavar="MODELS_COMMAND", required=True)
    build = models_subparsers.add_parser(
        "build", help="generate synthetic drawings, train and export detector.onnx and pose.onnx (resumable)",
        description="Generate the calibrated synthetic drawings, train the detector and the pose model with the "
                    "transfer recipe of configs/models_build/default.yaml, export OUT_DIR/detector.onnx and "
                    "OUT_DIR/pose.onnx with parity files and score them on the shipped real characters "
                    "(OUT_DIR/eval_real). Each step skips finished work, so the command can simply be repeated. "
                    f"{BUILD_DURATION}",
    )
    build.add_argument("out_dir", nargs="?",
                       help=f"output folder (default: ${MODELS_ENV}, else ~/.cache/amateur-drawings/models)")
    build.add_argument("--config", metavar="YAML", help="build config (default: configs/models_build/default.yaml)")
    build.add_argument("--device", choices=["auto", "cpu", "cuda"], help="training device (default: the config's)")
    build.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_overrides_argument(build, "data.num_images=200 detector.overrides=[...]")
    build.set_defaults(handler=run_build)


def run_build(args: argparse.Namespace) -> int:
    from eval.real import evaluate_real
    from training.models_build import build_models_file

    logging.getLogger("training").setLevel(logging.DEBUG if args.verbose else logging.INFO)
    out_dir = Path(args.out_dir) if args.out_dir else default_models_dir()
    overrides = list(args.overrides) + ([f"device={args.device}"] if args.device else [])
    result = build_models_file(args.config, out_dir, overrides, progress=not args.no_progress, evaluate=evaluate_real)
    print(f"wrote {result['models']['detector']} and {result['models']['pose']}")
    timings = ", ".join(f"{name} {value:.0f} s" for name, value in result["timings_s"].items())
    print(f"took {result['total_s']:.0f} s (steps: {timings}; the two trainings overlap)")
    evaluation = result.get("eval_real")
    if evaluation:
        for view, means in evaluation["means"].items():
            print(f"eval real ({view}, {means['characters']} characters): mask IoU {means['mask_iou']:.3f}, "
                  f"PCK@0.1 {means['pck_0.1']:.3f}, box IoU {means['box_iou']:.3f}")
        print(f"  table: {out_dir / 'eval_real' / 'summary.md'}")
    print(next_step(out_dir))
    return 0


def next_step(out_dir: Path) -> str:
    """``animate PHOTO`` finds the models by itself when they went to the default folder."""
    if out_dir.resolve() == default_models_dir().resolve():
        return "next: amateur-drawings animate PHOTO.jpg --motion zombie --out zombie.gif"
    return (f"next: amateur-drawings animate PHOTO.jpg --detector {shlex.quote(str(out_dir / DETECTOR_FILE))} "
            f"--pose {shlex.quote(str(out_dir / POSE_FILE))} --motion zombie --out zombie.gif   (or set "
            f"{MODELS_ENV}={shlex.quote(str(out_dir))} and leave both out)")
