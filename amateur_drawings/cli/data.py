"""``amateur-drawings data {validate,stats,split,show,merge,compare,from-characters,review,review-import}``: inspect
and prepare an annotation file, and review the clean pool the splits draw from."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from amateur_drawings.cli.common import add_old_spelling
from amateur_drawings.util.progress import progress_bar


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "data", help="validate, describe, split, merge, compare and show annotation files; the clean-pool review")
    commands = parser.add_subparsers(dest="data_command", metavar="SUBCOMMAND", required=True)

    validate = commands.add_parser(
        "validate",
        help="list every problem in a COCO annotation file (and its images)",
        description="Check ANN.json record by record. Strict (default): exit 1 and list every problem. "
        "--lenient: skip bad records and write a report of what was skipped and why.",
    )
    validate.add_argument("annotations", help="COCO annotation file")
    validate.add_argument("--images", help="image folder: also check each file exists inside it, decodes in full, "
                          "and matches the recorded size (or is a consistent crop/rescale of it)")
    validate.add_argument("--header-only", action="store_true",
                          help="with --images: read headers only (faster; cannot see a truncated or corrupt body)")
    validate.add_argument("--lenient", action="store_true", help="skip bad records instead of failing")
    validate.add_argument("--report", help="where to write the JSON report (default: ANN.validation.json)")
    validate.add_argument("--bbox-tolerance", type=float, default=1.0, help="px a box may extend past the image")
    validate.set_defaults(handler=run_validate)

    stats = commands.add_parser("stats", help="counts and distributions, as JSON and Markdown")
    stats.add_argument("annotations")
    stats.add_argument("--out", help="output folder for stats.json and stats.md (default: print Markdown)")
    stats.add_argument("--lenient", action="store_true", help="skip bad records (reported) instead of failing")
    stats.set_defaults(handler=run_stats)

    split = commands.add_parser(
        "split",
        help="draw the paper's validation set, training pool and nested training sets",
        description="Write one JSON manifest of image ids per split (val, train_pool, train_<n>, clean_pool, "
        "noisy_pool) plus index.json into --out.",
    )
    split.add_argument("annotations")
    split.add_argument("--out", required=True, help="output folder for the split manifests")
    split.add_argument("--val-size", type=int, default=500)
    split.add_argument("--pool-size", type=int, default=2000)
    split.add_argument("--sizes", default="10,100,250,500,1000,1500,2000", help="comma-separated training set sizes")
    split.add_argument("--seed", type=int, default=0)
    split.add_argument("--clean-ids", help="JSON list (or split manifest) of reviewed 'clean' image ids")
    split.set_defaults(handler=run_split)

    review = commands.add_parser(
        "review", help="write clean-pool review pages (accept/reject each image's annotation)",
        description="Self-contained, keyboard-driven pages showing each image with its mask, box and joints: "
        "a accept, 1-4 the paper's rejection reasons, t note, e export. Import the exports with `data review-import`.")
    _review_arguments(review)
    review.set_defaults(handler=run_review)

    review_import = commands.add_parser(
        "review-import", help="import review exports; write clean_pool.json and the rejection summary")
    _review_import_arguments(review_import)
    review_import.set_defaults(handler=run_review_import)
    add_old_spelling(commands, "data clean-review", "data review", _review_arguments, run_review)
    add_old_spelling(commands, "data clean-import", "data review-import", _review_import_arguments, run_review_import)

    merge = commands.add_parser(
        "merge", help="concatenate annotation files (ids renumbered, file names prefixed per input)",
        description="Merge COCO files with the same categories into one; image and annotation ids are renumbered "
        "1..N. --prefix (once per input, e.g. its image folder) keeps file names distinct; the same file name "
        "from two inputs is refused.")
    merge.add_argument("annotations", nargs="+")
    merge.add_argument("--out", required=True, help="merged annotation file")
    merge.add_argument("--prefix", action="append", help="prefix for the file names of each input, in order")
    merge.set_defaults(handler=run_merge)

    show = commands.add_parser("show", help="gallery PNG of images with their ground truth overlaid")
    show.add_argument("annotations")
    show.add_argument("--images", required=True, help="image folder")
    show.add_argument("--out", required=True, help="output PNG")
    show.add_argument("--num", type=int, default=16)
    show.add_argument("--columns", type=int, default=4)
    show.add_argument("--tile-size", type=int, default=256)
    show.add_argument("--seed", type=int, default=0)
    show.add_argument("--ids", help="comma-separated image ids to show instead of a random sample")
    show.set_defaults(handler=run_show)

    from amateur_drawings.cli import data_compare

    data_compare.register(commands)


def run_validate(args: argparse.Namespace) -> int:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.errors import AnnotationError
    from amateur_drawings.util.fileio import atomic_write_json
    from amateur_drawings.images.files import check_image_files, summarize

    report_path = Path(args.report) if args.report else Path(args.annotations).with_suffix(".validation.json")
    try:
        dataset = load_coco(args.annotations, lenient=args.lenient, bbox_tolerance_px=args.bbox_tolerance)
    except AnnotationError as error:
        if not error.problems:
            raise
        print(str(error))
        atomic_write_json(report_path, {"source": args.annotations, "valid": False,
                                        "problems": [p.to_dict() for p in error.problems]}, indent=1)
        print(f"report: {report_path}", file=sys.stderr)
        return 1
    report = {"source": args.annotations, "valid": not dataset.skipped, "num_images": len(dataset),
              "num_annotations": dataset.num_annotations, "skipped": [p.to_dict() for p in dataset.skipped]}
    for problem in dataset.skipped:
        print(f"skipped: {problem}")
    status = 0
    if args.images:
        statuses = check_image_files(dataset, args.images, decode=not args.header_only,
                                     progress=progress_bar(range(len(dataset)), desc="image files", unit="img"))
        report["image_files"] = {"summary": summarize(statuses),
                                 "images": [s.to_dict() for s in statuses if s.status != "ok"]}
        for s in statuses:
            if s.status in ("missing", "unreadable", "inconsistent", "outside"):
                print(f"images[id {s.image_id}] {s.file_name}: {s.status}: {s.reason}")
        summary = report["image_files"]["summary"]
        print("image files: " + ", ".join(f"{k} {v}" for k, v in summary.items()))
        if summary["missing"] or summary["unreadable"] or summary["inconsistent"] or summary["outside"]:
            status = 1
    atomic_write_json(report_path, report, indent=1)
    verdict = "valid" if not dataset.skipped and status == 0 else "problems found"
    print(f"{args.annotations}: {verdict}: {len(dataset)} images, {dataset.num_annotations} annotations kept, "
          f"{len(dataset.skipped)} problem(s) skipped; report: {report_path}")
    return status


def run_stats(args: argparse.Namespace) -> int:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.dataset_tools.stats import dataset_stats, stats_markdown, write_stats

    dataset = load_coco(args.annotations, lenient=args.lenient)
    if args.out:
        json_path, md_path = write_stats(dataset, args.out)
        print(f"wrote {json_path} and {md_path}")
    else:
        print(stats_markdown(dataset_stats(dataset)))
    return 0


def _read_ids(path: str) -> list[int]:
    from amateur_drawings.errors import SplitError

    from amateur_drawings.util.fileio import read_json_file

    record = read_json_file(path, "image ids", SplitError)
    ids = record.get("image_ids") if isinstance(record, dict) else record
    if not isinstance(ids, list) or not all(isinstance(i, int) for i in ids):
        raise SplitError(f"{path}: expected a JSON list of image ids or a split manifest with image_ids")
    return ids


def run_split(args: argparse.Namespace) -> int:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.errors import SplitError
    from amateur_drawings.dataset_tools.splits import SplitConfig, make_splits, write_splits

    try:
        sizes = tuple(int(v) for v in args.sizes.split(",") if v.strip())
    except ValueError:
        raise SplitError(f"--sizes: expected comma-separated integers, got {args.sizes!r}") from None
    config = SplitConfig(val_size=args.val_size, pool_size=args.pool_size, train_sizes=sizes, seed=args.seed)
    dataset = load_coco(args.annotations)
    clean = _read_ids(args.clean_ids) if args.clean_ids else None
    splits = make_splits(dataset.image_ids, config, clean)
    index = write_splits(splits, args.out, source=str(args.annotations))
    print(", ".join(f"{name} {len(split.image_ids)}" for name, split in splits.items()))
    print(f"wrote {index}")
    return 0


def run_show(args: argparse.Namespace) -> int:
    from amateur_drawings.coco import load_coco
    from amateur_drawings.viz.overlays import render_dataset_gallery

    dataset = load_coco(args.annotations, lenient=True)
    ids = [int(v) for v in args.ids.split(",")] if args.ids else None
    out = render_dataset_gallery(dataset, args.images, args.out, num=args.num, seed=args.seed,
                                 columns=args.columns, tile_size=args.tile_size, image_ids=ids)
    print(f"wrote {out}")
    return 0


def _review_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("annotations")
    parser.add_argument("--images", required=True, help="image folder")
    parser.add_argument("--out", required=True, help="review folder (pages, review.json, later the decisions)")
    parser.add_argument("--ids", help="JSON list or split manifest of the image ids to review (default: all)")
    parser.add_argument("--batch-size", type=int, default=100, help="images per page")
    parser.add_argument("--tile-size", type=int, default=320)


def _review_import_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("review_dir", metavar="REVIEW_DIR", help="the folder `data review --out` wrote")
    parser.add_argument("exports", nargs="*", metavar="EXPORT.json",
                        help="exported decisions JSON files (none: just summarise)")


def run_review(args: argparse.Namespace) -> int:
    from amateur_drawings.dataset_tools.clean_pool import write_clean_review
    from amateur_drawings.coco import load_coco

    dataset = load_coco(args.annotations)
    ids = _read_ids(args.ids) if args.ids else None
    record = write_clean_review(dataset, args.images, args.out, ids, batch_size=args.batch_size,
                                tile_size=args.tile_size, progress=True)
    print(f"{record['num_images']} images on {len(record['batches'])} page(s) in {args.out} "
          f"(review {record['review_id']}); open {Path(args.out) / record['batches'][0]['file']}")
    return 0


def run_review_import(args: argparse.Namespace) -> int:
    from amateur_drawings.dataset_tools.clean_pool import CLEAN_POOL_FILE, finalize_clean_pool, import_clean_decisions

    appended = import_clean_decisions(args.review_dir, args.exports)
    summary = finalize_clean_pool(args.review_dir)
    print(f"{appended} decision(s) imported; {summary['accepted']} accepted, {summary['rejected']} rejected, "
          f"{summary['undecided']} undecided -> {Path(args.review_dir) / CLEAN_POOL_FILE} "
          f"(use with `data split --clean-ids`)")
    return 0


def run_merge(args: argparse.Namespace) -> int:
    from amateur_drawings.coco import load_coco, merge, save_coco

    merged = merge([load_coco(path) for path in args.annotations], file_name_prefixes=args.prefix)
    save_coco(merged, args.out)
    print(f"{args.out}: {len(merged)} images, {merged.num_annotations} annotations from "
          f"{len(args.annotations)} files")
    return 0
