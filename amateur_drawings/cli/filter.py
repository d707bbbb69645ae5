"""``amateur-drawings filter``: the dataset-curation funnel (implemented in the ``filtering`` package).

``filter run CONFIG`` runs every stage; ``filter embed|cluster|apply|dedup|review|report CONFIG`` one stage;
``filter stream OUT`` writes a synthetic upload stream with ground truth to try it on.
"""

from __future__ import annotations

import argparse
import json

from amateur_drawings.cli.common import add_overrides_argument


def _add_config(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="filter config YAML (see configs/filter/)")
    add_overrides_argument(parser, "work_dir=runs/x dedup.threshold=0.4")


def register(subparsers) -> None:
    parser = subparsers.add_parser("filter", help="curate a drawing dataset: embed, cluster, dedup, review",
                                   description="The paper's curation funnel. Nothing is deleted or moved: every "
                                   "stage writes manifests under the config's work_dir.")
    commands = parser.add_subparsers(dest="filter_command", metavar="STAGE", required=True)
    for name, help_text in (("run", "every stage: embed, cluster, apply decisions, dedup, review export, report"),
                            ("embed", "train the self-supervised embedding and extract features"),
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
    review = commands.add_parser("review", help="manual review: export pages, import decisions, finalize")
    review.add_argument("action", choices=("export", "import", "finalize"))
    _add_config(review)
    review.add_argument("--decisions", nargs="+", default=[], help="exported review_decisions JSON file(s)")
    review.set_defaults(handler=_run, stage="review")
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
    from amateur_drawings.synth.uploads import stream_mix, write_upload_stream

    synth_config = SynthConfig.model_validate({"photo": {"image_long_side_px": args.long_side_px}})
    mix = stream_mix(args.profile, characters_dir=args.characters,
                     out_of_domain_fraction=args.out_of_domain_fraction,
                     near_duplicate_fraction=args.near_duplicate_fraction)
    path = write_upload_stream(args.out_dir, args.num, args.seed, synth_config, mix=mix)
    print(f"wrote {path}")
    return 0


def _run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from amateur_drawings.config import dump_resolved, load_config
    from filtering import pipeline, report as curation_report
    from filtering.config import FilterRunConfig

    resolved = load_config(args.config, FilterRunConfig, args.overrides)
    config = resolved.model
    Path(config.work_dir).mkdir(parents=True, exist_ok=True)
    dump_resolved(resolved, config.work_dir)
    stage = args.stage
    if stage == "run":
        report = pipeline.run_all(config)
        print(curation_report.format_report(report), end="")
        if "stopped" in report:
            print(f"stopped before dedup: {report['stopped']}")
            return 2
    elif stage == "embed":
        print(f"wrote {pipeline.stage_embed(config)}")
    elif stage == "cluster":
        record = pipeline.stage_cluster(config)
        print(f"clustering {record['clustering_id']}: {record['num_clusters']} clusters of {record['num_points']} "
              f"points; review {Path(config.work_dir) / 'cluster' / 'gallery.html'}")
    elif stage == "apply":
        retained = pipeline.stage_apply_clusters(config, args.decisions)
        print(f"kept {retained['num_rows']} rows; discarded clusters {retained['discarded_clusters']}")
    elif stage == "dedup":
        retained = pipeline.stage_dedup(config)
        print(f"{retained['num_groups']} duplicate groups, {len(retained['removed_rows'])} removed, "
              f"{retained['num_rows']} kept")
    elif stage == "review":
        if args.action == "export":
            record = pipeline.stage_review_export(config)
            print(f"review {record['review_id']}: {len(record['batches'])} pages in "
                  f"{Path(config.work_dir) / 'review'}")
        elif args.action == "import":
            print(f"imported {pipeline.review_import(config, args.decisions)} decisions")
        else:
            summary = pipeline.review_finalize(config)
            print(json.dumps(summary, indent=1))
    elif stage == "report":
        print(curation_report.format_report(curation_report.write_report(config)), end="")
    return 0
