"""``amateur-drawings animate``: a character folder (or a photo and the exported ONNX models) + a motion -> GIF/MP4.

    amateur-drawings animate --character char1 --motion zombie --out zombie.gif --out zombie.mp4
    amateur-drawings animate PHOTO.jpg --detector detector.onnx --pose pose.onnx --motion zombie --out out.gif
"""

from __future__ import annotations

import argparse
import gc
import json
import os
from pathlib import Path


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "animate",
        help="animate a drawn figure with a motion clip (GIF / MP4)",
        description="Rig a character (a character folder or a shipped real drawing with --character; PHOTO "
                    "through the detector and pose ONNX models, by default the ones `amateur-drawings models build` "
                    "writes; or every character of an AnimatedDrawings scene config with --scene), retarget a BVH "
                    "motion with twisted perspective and write a transparent GIF and/or an MP4. Example: "
                    "amateur-drawings animate --character char1 --motion zombie --out zombie.gif",
    )
    parser.add_argument("photo", nargs="?", help="photo of a drawing (with --detector and --pose, or the built default models)")
    parser.add_argument("--scene", metavar="MVC_YAML",
                        help="render an AnimatedDrawings MVC scene config (its characters, motion and retarget "
                             "configs, camera, background, output video; --out overrides the output)")
    parser.add_argument("--character", metavar="DIR",
                        help="character folder (texture.png, mask.png, char_cfg.yaml), or the name of a shipped "
                             "real sample character (char1, char2, char3)")
    parser.add_argument("--detector", metavar="ONNX",
                        help="exported detector model (photo path; default: the models `models build` made in "
                             "$AMATEUR_DRAWINGS_MODELS or ~/.cache/amateur-drawings/models)")
    parser.add_argument("--pose", metavar="ONNX", help="exported pose model (photo path; default: as --detector)")
    parser.add_argument("--segmentation", choices=["image", "maskrcnn", "auto"], default="image",
                        help="photo path: the paper's image-processing mask (default), the detector's mask, or "
                             "auto: the detector's when the image-processing mask fails or lost much of the figure")
    parser.add_argument("--save-character", metavar="DIR",
                        help="photo path: also write the character folder (with candidates.json: every detection)")
    parser.add_argument("--figure", type=int, metavar="RANK",
                        help="photo path: animate the detected candidate of this rank (0 = the one the figure rule "
                             "chose; the summary lists them)")
    parser.add_argument("--detect-long-side", type=int, default=1000, metavar="PX",
                        help="photo path: the detector sees a copy this long on its long side (default 1000, as the "
                             "reference; 0: the photo as it is); segmentation and pose use the full photo")
    parser.add_argument("--motion", default="zombie",
                        help="built-in motion name (zombie, dab, jumping, wave_hello, jumping_jacks), a BVH file or "
                             "an AnimatedDrawings motion config (.yaml)")
    parser.add_argument("--retarget", metavar="YAML",
                        help="retarget config, ours or AnimatedDrawings' (default: shipped or derived from names)")
    parser.add_argument("--out", action="append", metavar="FILE",
                        help="output .gif, .mp4 or .glb (the rigged, textured model with the motion, glTF 2.0); repeat "
                             "for several (default: MOTION.gif)")
    parser.add_argument("--projection", choices=["twisted", "single", "compare"], default="twisted",
                        help="twisted perspective (default), one PCA plane, or both side by side")
    parser.add_argument("--facing", choices=["auto", "left", "right"], default="auto",
                        help="direction the character moves (auto: the way the drawing faces, frontal -> right; with "
                             "--rig-rules reference always right, as the reference)")
    parser.add_argument("--stand-ins", action="store_true",
                        help="where a reference config names an example file this project does not ship (char5, "
                             "char6, jesse_dance.bvh) and it is not found, use the project's stand-in (with a "
                             "warning) instead of stopping")
    parser.add_argument("--rig-rules", choices=["reference", "drawn"],
                        help="how the motion poses the rig: reference (AnimatedDrawings' poses and root motion, step "
                             "for step) or drawn (ours: shared limbs keep the drawing's fan, no inherited turns; "
                             "profiles move the way they face). Default: reference for --scene and for the "
                             "reference's retarget configs, drawn for ours")
    parser.add_argument("--fps", type=float, default=25.0, help="output frame rate (GIFs: 100/n, at most 50)")
    parser.add_argument("--max-frames", type=int, help="stop after this many output frames")
    parser.add_argument("--max-size", type=int, default=512, help="longest output side in pixels (default 512)")
    parser.add_argument("--camera", choices=["auto", "fixed", "follow"], default="auto",
                        help="fixed view of the whole path, a view that pans with the figure, or auto (default: "
                             "follow when the path is over twice the figure's width)")
    parser.add_argument("--background", metavar="IMAGE", help="draw over this image instead of transparency/white")
    parser.add_argument("--json", action="store_true", help="print the machine-readable summary (JSON) instead")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    # An animation's matrices are small: OpenBLAS's worker threads would only spin beside the encoding thread (read
    # when NumPy loads, which in this command happens below).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    # One bounded job whose imports and frames make no garbage cycles worth collecting: the collector's passes over
    # the imported modules' objects were 7% of the command's CPU samples (perf; docs/results/animation.md).
    collecting = gc.isenabled()
    gc.disable()
    try:
        return _run(args)
    finally:
        if collecting:
            gc.enable()


def _run(args: argparse.Namespace) -> int:
    from amateur_drawings.animate import AnimationError, animate_character_folder, animate_photo
    from amateur_drawings.animate.animation import load_motion
    from amateur_drawings.images.load import load_image

    from amateur_drawings.animate.animation import check_options

    check_options(args.fps, args.max_frames, args.max_size)  # before any photo is read or model run
    if args.scene is not None:
        return run_scene(args)
    if (args.photo is None) == (args.character is None):
        raise AnimationError(nothing_to_animate() if args.photo is None else
                             "animate: give PHOTO or --character DIR, not both")
    if args.photo is not None and not (args.detector and args.pose):
        args.detector, args.pose = default_photo_models(args.detector, args.pose)
    outputs = args.out or [f"{Path(args.motion).stem}.gif"]
    motion = load_motion(args.motion, stand_ins=args.stand_ins)
    options = dict(fps=args.fps, projection=args.projection, facing=args.facing, retarget_config=args.retarget,
                   rig_rules=args.rig_rules,
                   max_frames=args.max_frames, max_size_px=args.max_size, camera=args.camera,
                   background=load_image(args.background, mode="RGB") if args.background else None)
    if args.photo is not None:
        result = animate_photo(args.photo, args.detector, args.pose, motion, outputs,
                               segmentation=args.segmentation, save_character_dir=args.save_character,
                               figure=args.figure,
                               detection_long_side_px=args.detect_long_side or None, **options)
    else:
        result = animate_character_folder(character_folder(args.character), motion, outputs, **options)
    summary = result.summary()
    print(json.dumps(summary) if args.json else human_summary(summary))
    return 0


def nothing_to_animate() -> str:
    """The message of a bare ``animate``: the three inputs, with an example, and whether the default models of
    ``animate PHOTO`` are built."""
    from amateur_drawings.cli.models import BUILD_COMMAND, default_models, default_models_dir

    built = default_models()
    models = (f"the default models in {default_models_dir()} (built)" if built else
              f"the default models, not built yet: `{BUILD_COMMAND}` writes them to {default_models_dir()}")
    return ("animate: nothing to animate; give one of\n"
            "  --character DIR: a character folder, or a shipped real drawing (char1, char2, char3), e.g.\n"
            "      amateur-drawings animate --character char1 --motion zombie --out zombie.gif\n"
            f"  PHOTO: a photo of a drawing, with --detector DET.onnx --pose POSE.onnx or {models}\n"
            "  --scene MVC_YAML: an AnimatedDrawings scene config (its characters, motions, camera and output)")


def run_scene(args: argparse.Namespace) -> int:
    from amateur_drawings.animate import AnimationError
    from amateur_drawings.animate.scene import animate_scene

    if args.photo is not None or args.character is not None:
        raise AnimationError("animate --scene takes its characters from the scene config; drop PHOTO/--character")
    result = animate_scene(args.scene, args.out, max_frames=args.max_frames, facing=args.facing,
                           rig_rules=args.rig_rules, stand_ins=args.stand_ins)
    summary = result.summary()
    print(json.dumps(summary) if args.json else human_summary(summary))
    return 0


def default_photo_models(detector: str | None, pose: str | None) -> tuple[str, str]:
    """``--detector``/``--pose``, each missing one taken from the built default models (``models build``)."""
    from amateur_drawings.animate import AnimationError
    from amateur_drawings.cli.models import resolve_models

    return resolve_models(detector, pose, "animate PHOTO", AnimationError)


def character_folder(text: str) -> Path:
    """``--character``: an existing folder, else a shipped sample character's name (a folder wins over a name)."""
    from amateur_drawings.sample_data import sample_characters

    path = Path(text)
    if path.is_dir():
        return path
    return sample_characters().get(text, path)  # a missing folder gets load_character's error naming it


def human_summary(summary: dict) -> str:
    """A few lines for a person: what was written, how long the clip is, where the time went."""
    width, height = summary["size_wh"]
    seconds = summary["frames"] / summary["fps"] if summary["fps"] else 0.0
    lines = [f"wrote {', '.join(summary['outputs'])}",
             f"  {summary['frames']} frames at {summary['fps']:g} fps ({seconds:.1f} s), {width}x{height} px, "
             f"{summary['vertices']} mesh vertices, facing {summary['facing']}, camera {summary['camera']}"
             + (f", rig rules {summary['rig_rules']}" if "rig_rules" in summary else "")]
    if "bbox_xywh" in summary:
        box = ", ".join(f"{v:.0f}" for v in summary["bbox_xywh"])
        lines.append(f"  figure box [{box}] (x, y, w, h in the photo; from the figure's {summary.get('box_source')}) "
                     f"from {summary['detections']} detection(s)")
        others = [c for c in summary.get("candidates", []) if not c["chosen"]]
        if others:
            lines.append(f"  {len(others)} other candidate(s): "
                         + "; ".join(f"--figure {c['rank']}: box [{', '.join(f'{v:.0f}' for v in c['box_xywh'])}]"
                                     f" score {c['score']:.2f}" for c in others[:4]))
    timings = ", ".join(f"{name} {value:.2f} s" for name, value in summary["timings_s"].items())
    lines.append(f"  took {summary['seconds']:.2f} s ({timings}); --json for the full summary")
    return "\n".join(lines)
