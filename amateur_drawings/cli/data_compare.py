"""``amateur-drawings data compare REAL OTHER [--out DIR]`` and ``data from-characters CHAR_DIR... --out FILE``:
two annotation files' figure proportions side by side, and real AnimatedDrawings characters as a COCO file."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(commands) -> None:
    compare = commands.add_parser(
        "compare",
        help="figure proportions, joint angles, box, mask and visibility statistics of two files side by side",
        description="Medians of REAL and OTHER and their ratio OTHER/REAL for torso-relative proportions (torso = "
        "mid-shoulder to mid-hip: upper arm, forearm, thigh, shin, shoulder and hip width, nose to mid-shoulder, "
        "head width), joint angles, box aspect and size relative to the image, mask fill, keypoint visibility and "
        "image sizes. Each of REAL and OTHER is a COCO keypoint file or AnimatedDrawings character folders "
        "(a folder with char_cfg.yaml, or a folder of such folders). Prints the proportions table; --out also "
        "writes compare.md, compare.json, compare.html and histogram PNGs.",
    )
    compare.add_argument("real", help="reference: COCO file, character folder(s) (e.g. the real drawings), or a "
                         "YAML table of medians (amateur_drawings/sample_data/real_dataset_medians.yaml: the real "
                         "dataset's)")
    compare.add_argument("other", help="COCO file or character folder(s) to compare (e.g. a synthetic set)")
    compare.add_argument("--out", help="output folder for compare.md/.json/.html and hist_*.png")
    compare.add_argument("--real-name", help="column name for REAL (default: its file or folder name)")
    compare.add_argument("--other-name", help="column name for OTHER (default: its file or folder name)")
    compare.add_argument("--all", action="store_true", help="print every statistic (also keypoint visibility and image sizes)")
    compare.set_defaults(handler=run_compare)

    convert = commands.add_parser(
        "from-characters",
        help="write AnimatedDrawings character folders (char_cfg.yaml, mask.png, texture.png) as a COCO file",
        description="One image (texture.png, or image.png with --image photo) and one annotation per folder: the "
        "mask's box and RLE and the 17 COCO "
        "keypoints from the rig's joints (neck = nose, hands = wrists, feet = ankles). Eyes and ears are not "
        "labelled (v=0); the rig's root, hip and torso (mid-points) are skipped.",
    )
    convert.add_argument("characters", nargs="+", help="character folders or folders of them")
    convert.add_argument("--out", required=True, help="COCO file to write")
    convert.add_argument("--image", choices=["texture", "photo"], default="texture",
                         help="texture (default): texture.png, the drawing cropped to the figure; photo: image.png, "
                              "the whole photo, the mask and joints placed by bounding_box.yaml (both written by the "
                              "reference tool; the shipped characters have only texture.png)")
    convert.set_defaults(handler=run_from_characters)


def _load(path: str):
    """A COCO dataset from a file, or from character folders; and a display name."""
    from amateur_drawings.dataset_tools.character_coco import characters_to_coco
    from amateur_drawings.coco import CocoDataset, load_coco
    from amateur_drawings.errors import AnnotationError

    p = Path(path)
    if p.is_dir():
        return CocoDataset.from_dict(characters_to_coco([p]), source=str(p)), p.name
    if not p.is_file():
        raise AnnotationError(f"{p}: no such annotation file or character folder")
    dataset = load_coco(p, lenient=True)
    if dataset.skipped:
        print(f"{p}: {len(dataset.skipped)} bad record(s) left out (list them with `amateur-drawings data validate "
              f"{p}`)", file=sys.stderr)
    return dataset, p.stem if p.stem != "annotations" else f"{p.parent.name}/{p.name}"


def run_compare(args: argparse.Namespace) -> int:
    from amateur_drawings.dataset_tools.proportions import (
        compare, compare_markdown, load_medians, measure, summary_line, write_comparison,
    )

    real_count = None
    if Path(args.real).suffix.lower() in (".yaml", ".yml"):
        real_values, real_name, real_count = load_medians(args.real)
    else:
        real, real_name = _load(args.real)
        real_values = measure(real, args.real)
    other, other_name = _load(args.other)
    real_name, other_name = args.real_name or real_name, args.other_name or other_name
    if real_name == other_name:
        real_name, other_name = f"{real_name} (real)", f"{other_name} (other)"
    other_values = measure(other, args.other)
    rows = compare(real_values, other_values)
    if real_count is not None:  # a table of medians: its rows count the annotations the medians came from
        for row in rows:
            if row["real_count"]:
                row["real_count"] = real_count
    groups = None if args.all else ("proportion", "angle", "box", "mask")
    print(compare_markdown(rows, real_name, other_name, groups=groups), end="")
    print(summary_line(rows))
    if args.out:
        paths = write_comparison(real_values, other_values, args.out, real_name, other_name,
                                 sources={"real": str(args.real), "other": str(args.other)})
        print(f"wrote {paths['markdown']}, {paths['json']} and {paths['html']}")
    return 0


def run_from_characters(args: argparse.Namespace) -> int:
    from amateur_drawings.dataset_tools.character_coco import characters_to_coco
    from amateur_drawings.coco.io import save_coco_dict

    coco = characters_to_coco(args.characters, setting=args.image)
    path = save_coco_dict(coco, args.out)
    skipped, missing = coco["info"]["skipped_joints"], coco["info"]["missing_joints"]
    print(f"{path}: {len(coco['images'])} characters; skipped joints: rig only {', '.join(skipped['rig_only'])}; "
          f"COCO only (not labelled) {', '.join(skipped['coco_only'])}")
    for name, joints in missing.items():
        print(f"{name}: no {', '.join(joints)} joint(s): those keypoints are not labelled")
    print(f"ground truth: {coco['info']['ground_truth']['description']}")
    return 0
