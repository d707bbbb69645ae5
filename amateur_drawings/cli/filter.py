"""``amateur-drawings filter``: the dataset-curation funnel (implemented in the ``filtering`` package).

``filter run CONFIG`` runs every stage; ``filter embed|cluster|apply|dedup|review|report CONFIG`` one stage;
``filter review-import CONFIG EXPORT.json ...`` takes the review pages' exports; ``filter stream OUT`` writes a
synthetic upload stream with ground truth to try it on; ``filter calibrate CONFIG`` calibrates the near-duplicate
rule (or the kept copy's weights) on such a stream.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from amateur_drawings.cli.common import add_overrides_argument, note_old_spelling
from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import read_json_file

#: ``filter review ACTION CONFIG``, the old spelling of the manual review's three steps, and the new command of each.
OLD_REVIEW_ACTIONS = {"export": "review", "import": "review-import", "finalize": "review-import"}


#: ``filter run --help``: what the config's input keys mean and which shipped config fits which machine.
RUN_DESCRIPTION = """\
The whole funnel: embed -> image signals -> cluster -> apply cluster decisions -> image page -> near-duplicates ->
review pages -> report (WORK_DIR/report.md). Each stage reuses finished work, so the command can be repeated.

Input keys (in the config, or --set KEY=VALUE):
  input.images_dir   the uploads: every image file below this folder (or the root of input.coco_file's file_name)
  input.coco_file    optional COCO file with one box per figure: the box crops are embedded, as the paper does
  input.truth_file   optional truth.json of a synthetic upload stream (`filter stream`): scores the funnel
  work_dir           where every stage writes (nothing outside it is written; images are only read)

Shipped configs:
{configs}

Example (your own uploads, on a CPU):
  amateur-drawings filter run configs/filter/uploads_cpu.yaml --set input.images_dir=UPLOADS work_dir=runs/curate"""
#: What each shipped filter config is for; a config not named here is listed with the first line of its comment.
CONFIG_NOTES = {
    "stream_cpu.yaml": "CPU-sized: a tiny trunk at 64 px trained 300 steps on the stream and a simulated cluster reviewer, for the "
                       "synthetic stream of `amateur-drawings filter stream runs/stream3k --num 3000`",
    "paper.yaml": "the paper's: a self-supervised ResNet-50 (20,000 MoCo steps at 224 px: a GPU job; on a CPU it "
                  "is refused before it starts, with the time a measured step says it would take), clusters "
                  "reviewed by hand: the run stops after clustering for you to mark them in "
                  "WORK_DIR/cluster/gallery.html, then goes on when run again",
    "uploads_cpu.yaml": "your own uploads on a CPU: stream_cpu.yaml's stages (300 CPU training steps) on a folder of "
                        "images, no truth file, clusters reviewed by hand as with paper.yaml",
}


def run_description() -> str:
    """:data:`RUN_DESCRIPTION` with every config in the shipped ``configs/filter/``."""
    import textwrap

    from amateur_drawings.config.shipped import shipped_config

    lines = []
    for path in sorted(shipped_config("filter").glob("*.yaml")):
        note = CONFIG_NOTES.get(path.name)
        if note is None:
            first = next((line.lstrip("# ").strip() for line in path.read_text(encoding="utf-8").splitlines()
                          if line.startswith("#")), "")
            note = first or "(no description)"
        name = f"  configs/filter/{path.name}"
        wrapped = textwrap.wrap(note, 116 - 34)
        lines.append(f"{name:<34}{wrapped[0]}")
        lines += [" " * 34 + more for more in wrapped[1:]]
    return RUN_DESCRIPTION.format(configs="\n".join(lines))


def _add_config(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="filter config YAML (see configs/filter/)")
    add_overrides_argument(parser, "work_dir=runs/x dedup.threshold=0.4")


def register(subparsers) -> None:
    parser = subparsers.add_parser("filter", help="curate a drawing dataset: embed, cluster, dedup, review",
                                   description="The paper's curation funnel. Nothing is deleted or moved: every "
                                   "stage writes manifests under the config's work_dir.")
    commands = parser.add_subparsers(dest="filter_command", metavar="STAGE", required=True)
    run = commands.add_parser("run", description=run_description(),
                              help="every stage: embed, cluster, apply decisions, dedup, review pages, report",
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_config(run)
    run.set_defaults(handler=_run, stage="run")
    for name, help_text in (("embed", "train the self-supervised embedding and extract features"),
                            ("cluster", "k-means and the keep/discard cluster gallery"),
                            ("dedup", "near-duplicate pairs, groups, histogram"),
                            ("report", "funnel counts (and precision/recall against a truth file)")):
        sub = commands.add_parser(name, help=help_text)
        _add_config(sub)
        sub.set_defaults(handler=_run, stage=name)
    apply = commands.add_parser("apply", help="import cluster decisions and write the retained manifest")
    _add_config(apply)
    apply.add_argument("--decisions", nargs="+", default=[], help="exported cluster_decisions JSON file(s)")
    apply.set_defaults(handler=_run, stage="apply")
    review = commands.add_parser("review", help="write the manual review pages (import them with review-import)")
    _add_config(review)
    # the old spelling `filter review export|import|finalize CONFIG [--decisions F ...]`, said and run as the new one
    review.add_argument("old_config", nargs="?", help=argparse.SUPPRESS)
    review.add_argument("--decisions", nargs="+", default=[], help=argparse.SUPPRESS)
    review.set_defaults(handler=_run, stage="review")
    review_import = commands.add_parser(
        "review-import", help="import review exports; write review/final.json and the exclusion reasons",
        description="Append each EXPORT.json (downloaded from a review page) to WORK_DIR/review/decisions.jsonl "
                    "(another review's file is refused; importing twice appends nothing), then write "
                    "review/final.json (the accepted uploads) and review/exclusions.json (the paper's reasons).")
    review_import.add_argument("config", help="filter config YAML (see configs/filter/)")
    review_import.add_argument("exports", nargs="*", metavar="EXPORT.json",
                               help="exported review decisions (none: just summarise); before --set")
    add_overrides_argument(review_import, "work_dir=runs/x")
    review_import.set_defaults(handler=_run, stage="review-import")
    calibrate = commands.add_parser(
        "calibrate", help="calibrate the near-duplicate rule on a stream with truth (or --copy-weights)",
        description="On a `filter run` of an upload stream with a truth file: the stream's drawings and their "
                    "re-uploads, their candidate pairs and pair features, and the greedy rule at the target "
                    "precision (for dedup.rule or filtering.config.CALIBRATED_RULE), printed as JSON with its "
                    "precision and recall on this split. Score it on another stream before trusting it.")
    _add_config(calibrate)
    calibrate.add_argument("--target-precision", type=float, default=0.98)
    calibrate.add_argument("--out", metavar="RECORD.json", help="also write the calibration record here")
    calibrate.add_argument("--copy-weights", action="store_true",
                           help="calibrate the kept-copy weights instead of the near-duplicate rule")
    calibrate.set_defaults(handler=_calibrate)
    stream = commands.add_parser("stream", help="write a synthetic upload stream with ground truth")
    stream.add_argument("out_dir")
    stream.add_argument("--num", type=int, required=True)
    stream.add_argument("--seed", type=int, default=0)
    stream.add_argument("--long-side-px", type=int, default=192)
    stream.add_argument("--profile", default="default",
                        help="the stream's mix: default, or held_out (more printed cartoons, UI screenshots, "
                        "photos, exact copies, rotations and screen photos)")
    stream.add_argument("--characters", default=None, metavar="DIR",
                        help="a folder of character folders (*/texture.png) added as real drawings with their "
                        "re-uploads, e.g. amateur_drawings/sample_data/characters")
    stream.add_argument("--out-of-domain-fraction", type=float, default=None,
                        help="share of out-of-domain uploads (default: the profile's; 0.25 for default)")
    stream.add_argument("--near-duplicate-fraction", type=float, default=None,
                        help="share of re-uploads (default: the profile's; 0.15 for default)")
    stream.set_defaults(handler=_stream)


def _stream(args: argparse.Namespace) -> int:
    from amateur_drawings.synth import SynthConfig
    from amateur_drawings.synth.uploads import ANNOTATIONS_FILE, stream_mix, write_upload_stream

    synth_config = SynthConfig.model_validate({"photo": {"image_long_side_px": args.long_side_px}})
    mix = stream_mix(args.profile, characters_dir=args.characters,
                     out_of_domain_fraction=args.out_of_domain_fraction,
                     near_duplicate_fraction=args.near_duplicate_fraction)
    path = write_upload_stream(args.out_dir, args.num, args.seed, synth_config, mix=mix)
    print(f"wrote {path} and {path.parent / ANNOTATIONS_FILE} (the uploaders' boxes)")
    print("next: " + stream_run_command(path.parent))
    return 0


def stream_run_command(stream_dir: Path) -> str:
    """``filter run`` of the CPU-sized config on this stream (its own paths unless they are the config's)."""
    from amateur_drawings.synth.uploads import ANNOTATIONS_FILE, TRUTH_FILE

    command = "amateur-drawings filter run configs/filter/stream_cpu.yaml"
    if stream_dir.resolve() == Path("runs/stream3k").resolve():
        return command
    return command + " --set " + shlex.join([
        f"input.images_dir={stream_dir}", f"input.coco_file={stream_dir / ANNOTATIONS_FILE}",
        f"input.truth_file={stream_dir / TRUTH_FILE}", f"work_dir={stream_dir.parent / ('filter_' + stream_dir.name)}"])


def _command(args: argparse.Namespace, stage: str, extra: str = "") -> str:
    """The command line of ``filter STAGE`` on this run's config and overrides (``extra`` appended unquoted, so a
    ``*`` in it stays a pattern for the shell)."""
    command = shlex.join(["amateur-drawings", "filter", *stage.split(), args.config]) + (f" {extra}" if extra else "")
    return command + (" " + shlex.join(["--set", *args.overrides]) if args.overrides else "")


def _next_steps(args: argparse.Namespace, work: Path, after: str) -> list[str]:
    """What to open or run after ``after`` (a stage name, or ``stopped`` when the run waits for cluster decisions):
    the pages a person works through, each with the command that takes their exports."""
    gallery = f"  open {work / 'cluster' / 'gallery.html'} (k keep, d discard, m mixed, e export the decisions)"
    if after in ("stopped", "cluster"):
        return ["next:", gallery,
                "  then " + _command(args, "apply", "--decisions cluster_decisions_*.json"),
                "  then " + _command(args, "run") + "   (goes on: image page, dedup, review pages)"]
    if after == "apply":
        return ["next: " + _command(args, "run") + "   (image page, dedup, review pages, report)"]
    if after == "dedup":
        return [f"groups: {work / 'dedup' / 'groups.png'} (each group's KEEP and its copies)",
                "next: " + _command(args, "review")]
    lines = []
    image_page = work / "image_review" / "images.html"
    image_retained = work / "image_review" / "retained.json"
    if after == "run" and image_page.is_file() and image_retained.is_file():
        pending = read_json_file(image_retained, "image page record", ConfigError).get("pending", 0)
        if pending:
            lines += [f"image page: {image_page} ({pending} images undecided: k keep, d discard, e export), then "
                      + _command(args, "run", "--set image_review.decisions_file=EXPORT.json")]
    if after in ("run", "review"):
        batches = sorted((work / "review").glob("batch_*.html"))
        if batches:
            lines += [f"review pages: {batches[0]}" + (f" .. {batches[-1].name}" if len(batches) > 1 else "")
                      + " (a accept, 1-7 reasons, t note, e export)",
                      "  then " + _command(args, "review-import", "review_decisions_*.json")
                      + "   (review/final.json + exclusions.json)"]
    return lines


def _calibrate(args: argparse.Namespace) -> int:
    from amateur_drawings.config import load_config
    from amateur_drawings.util.fileio import atomic_write_json
    from filtering.calibrate import calibrate, calibrate_copy_weights
    from filtering.config import FilterRunConfig

    config = load_config(args.config, FilterRunConfig, args.overrides).model
    result = calibrate_copy_weights(config) if args.copy_weights else calibrate(config, args.target_precision)
    print(json.dumps(result, indent=1))
    if args.out:
        print(f"wrote {atomic_write_json(args.out, result, indent=1)}", file=sys.stderr)
    return 0


def _run(args: argparse.Namespace) -> int:
    from amateur_drawings.config import dump_resolved, load_config
    from filtering import pipeline, report as curation_report
    from filtering.config import FilterRunConfig

    if args.stage == "review" and args.config in OLD_REVIEW_ACTIONS and args.old_config:
        action, args.config = args.config, args.old_config
        args.stage, args.exports = OLD_REVIEW_ACTIONS[action], args.decisions
        note_old_spelling(f"filter review {action}", f"filter {args.stage}")
    resolved = load_config(args.config, FilterRunConfig, args.overrides)
    config = resolved.model
    work = Path(config.work_dir)
    work.mkdir(parents=True, exist_ok=True)
    dump_resolved(resolved, config.work_dir)
    stage = args.stage
    if stage == "run":
        report = pipeline.run_all(config)
        print(curation_report.format_report(report), end="")
        print(f"wrote {work / 'report.md'}")
        if "stopped" in report:
            print(f"stopped before dedup: {report['stopped']}")
            print("\n".join(_next_steps(args, work, "stopped")))
            return 2
    elif stage == "embed":
        print(f"wrote {pipeline.stage_embed(config)}")
    elif stage == "cluster":
        record = pipeline.stage_cluster(config)
        print(f"clustering {record['clustering_id']}: {record['num_clusters']} clusters of {record['num_points']} "
              f"points in {work / 'cluster'}")
    elif stage == "apply":
        retained = pipeline.stage_apply_clusters(config, args.decisions)
        print(f"kept {retained['num_rows']} rows; discarded clusters {retained['discarded_clusters']}; wrote "
              f"{work / 'cluster' / 'retained.json'}")
    elif stage == "dedup":
        retained = pipeline.stage_dedup(config)
        print(f"{retained['num_groups']} duplicate groups, {len(retained['removed_rows'])} removed, "
              f"{retained['num_rows']} kept; wrote {work / 'dedup' / 'retained.json'}")
    elif stage == "review":
        record = pipeline.stage_review_export(config)
        print(f"review {record['review_id']}: {len(record['batches'])} pages in {work / 'review'}")
    elif stage == "review-import":
        appended = pipeline.review_import(config, args.exports)
        summary = pipeline.review_finalize(config)
        print(json.dumps({"appended": appended, **summary}, indent=1))  # stdout stays JSON; where it went, on stderr
        print(f"imported {appended} decision(s) into {work / 'review' / 'decisions.jsonl'}; wrote "
              f"{work / 'review' / 'final.json'} and exclusions.json", file=sys.stderr)
    elif stage == "report":
        print(curation_report.format_report(curation_report.write_report(config)), end="")
        print(f"wrote {work / 'report.md'}")
    lines = _next_steps(args, work, stage)
    if lines:
        print("\n".join(lines))
    return 0
