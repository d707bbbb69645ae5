"""``amateur-drawings segment IMAGE [--bbox x,y,w,h] --out MASK.png``: the paper's image-processing segmentation."""

from __future__ import annotations

import argparse
import json

from amateur_drawings.cli.common import add_config_arguments, parse_bbox
from amateur_drawings.errors import SegmentationError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "segment",
        help="segment a drawn figure with the image-processing method",
        description="Segment the figure in IMAGE (optionally inside --bbox) and write its mask as a 0/255 PNG.",
    )
    parser.add_argument("image", help="photo or crop of a drawing")
    parser.add_argument("--bbox", type=parse_bbox, help="figure box x,y,w,h in image pixels (default: whole image)")
    parser.add_argument("--out", required=True, help="output mask PNG (full image size)")
    parser.add_argument("--preset", choices=["reference", "paper"], default="reference",
                        help="reference implementation's parameters (default) or the paper text's")
    parser.add_argument("--polygon-out", help="also write the outline polygon as JSON [[x, y], ...]")
    add_config_arguments(parser, "threshold_offset_c=10 resize_width_px=400")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from amateur_drawings.util.fileio import atomic_write_json
    from amateur_drawings.images.load import load_image
    from amateur_drawings.segment.image_processing import SegmentationParams, save_mask_png, segment

    preset = SegmentationParams.reference() if args.preset == "reference" else SegmentationParams.paper()
    params = load_config(args.config, SegmentationParams, args.overrides, defaults=preset.model_dump()).model
    image = load_image(args.image)
    try:
        result = segment(image, params, bbox_xywh=args.bbox)
    except (ValueError, TypeError) as error:
        raise SegmentationError(f"{args.image}: {error}") from error
    save_mask_png(args.out, result.mask)
    if args.polygon_out:
        atomic_write_json(args.polygon_out, result.polygon.tolist())
    print(json.dumps({"mask": args.out, "area_px": result.area_px, "polygon_points": len(result.polygon)}))
    return 0
