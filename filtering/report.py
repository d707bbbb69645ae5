"""The run's report: the funnel (images left after each stage, beside the paper's 1.7M -> 178,166) and, with a
truth file, the scores of :mod:`filtering.scoring`; ``report.json`` and ``report.md``."""

from __future__ import annotations

from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text
from filtering import cluster as clustering
from filtering.config import FilterRunConfig
from filtering.extract import load_embeddings
from filtering.layout import Paths, read_json
from filtering.scoring import score_against_truth


def funnel(config: FilterRunConfig) -> dict:
    paths = Paths(config.work_dir)
    _, manifest = load_embeddings(paths.features)
    stages = [("uploads listed", manifest["num_items"]), ("readable (embedded)", manifest["num_embedded"])]
    if (paths.cluster / "retained.json").exists():
        cluster_kept = read_json(paths.cluster / "retained.json", "cluster stage")
        record = clustering.load_clustering(paths.cluster)
        stages.append((f"after cluster review ({len(cluster_kept['discarded_clusters'])} of "
                       f"{record['num_clusters']} clusters discarded, {len(cluster_kept.get('mixed_clusters', []))} "
                       f"mixed)", cluster_kept["num_rows"]))
    if config.image_review.enabled and (paths.image_review / "retained.json").exists():
        images = read_json(paths.image_review / "retained.json", "image review")
        unshown = sum(images.get("not_shown", {}).values())
        never = (f"; {unshown} of {images['num_candidates']} images to decide never shown: the page's budget is "
                 f"{images['budget']} (image_review.max_fraction, min_count)") if unshown else ""
        stages.append((f"after the image page ({images['shown']} shown, {images['rescued']} rescued, "
                       f"{images['removed']} removed, {images['pending']} pending{never})", images["num_rows"]))
    if (paths.dedup / "retained.json").exists():
        dedup = read_json(paths.dedup / "retained.json", "dedup")
        if dedup.get("method") == "signals":
            stages.append((f"after near-duplicate removal (joined signals, {len(dedup['rule'])}-clause rule; "
                           f"{dedup['num_groups']} groups)", dedup["num_rows"]))
        else:
            rule = dedup.get("threshold_rule", "fixed")
            how = "" if rule == "fixed" else f" calibrated by {rule}, configured {config.dedup.threshold:g}"
            stages.append((f"after near-duplicate removal (distance < {dedup['threshold']:.4g}{how}; "
                           f"{dedup['num_groups']} groups)", dedup["num_rows"]))
    if (paths.review / "final.json").exists():
        final = read_json(paths.review / "final.json", "review")
        stages.append((f"after manual review ({final['num_excluded']} excluded, {final['num_pending']} pending)",
                       final["num_rows"]))
    return {"stages": [{"stage": name, "count": int(count)} for name, count in stages],
            "paper": [{"stage": "uploads", "count": 1_700_000}, {"stage": "after cluster review + dedup",
                                                                 "count": 471_405},
                      {"stage": "after manual review", "count": 178_166}]}


def write_report(config: FilterRunConfig) -> dict:
    paths = Paths(config.work_dir)
    report = {"funnel": funnel(config)}
    if config.input.truth_file:
        report["scores"] = score_against_truth(config)
    atomic_write_json(paths.root / "report.json", report, indent=1)
    atomic_write_text(paths.root / "report.md", format_report(report))
    return report


def format_report(report: dict) -> str:
    lines = ["# Curation funnel", "", "| stage | images | of uploads |", "|---|---:|---:|"]
    stages = report["funnel"]["stages"]
    first = max(1, stages[0]["count"])
    for stage in stages:
        lines.append(f"| {stage['stage']} | {stage['count']:,} | {stage['count'] / first:.1%} |")
    lines += ["", "Paper: 1.7M uploads -> 471,405 after cluster review and dedup -> 178,166 after manual review.", ""]
    scores = report.get("scores")
    if scores:
        lines += ["## Against the stream's truth", ""]
        if scores.get("distinct_drawings"):
            d = scores["distinct_drawings"]
            lines += [f"**Distinct drawings lost: {d['lost']} of {d['total']} ({d['lost_fraction']:.2%})** "
                      f"({d['lost_to_out_of_domain_filter']} to the out-of-domain filter, {d['lost_to_dedup']} to "
                      f"near-duplicate removal)", ""]
        lines += ["| filter | precision | recall | TP / predicted / actual |", "|---|---:|---:|---|"]
        for name in ("out_of_domain", "out_of_domain_clusters_only", "near_duplicates", "near_duplicate_pairs",
                     "near_duplicates_at_configured_threshold"):
            if name in scores:
                s = scores[name]
                lines.append(f"| {name} | {s['precision']} | {s['recall']} | {s['true_positive']} / {s['predicted']}"
                             f" / {s['actual']} |")
        if scores.get("near_duplicate_threshold"):
            t = scores["near_duplicate_threshold"]
            lines += ["", f"Near-duplicate threshold used: {t['used']:.4g} ({t['rule']}; configured "
                          f"{t['configured']:g}, the paper's 0.5 is for its ResNet-50; features L2-normalised: "
                          f"{t['l2_normalized']})."]
        if scores.get("near_duplicate_threshold_sweep"):
            lines += ["", "Near-duplicate removal at other thresholds: " + "; ".join(
                f"{s['threshold']:g}: P {s['precision']} R {s['recall']} ({s['predicted']} removed)"
                for s in scores["near_duplicate_threshold_sweep"])]
        if scores.get("image_review"):
            r = scores["image_review"]
            lines += ["", f"Image page: {r['shown']} images shown, {r['rescued']} rescued from discarded clusters, "
                          f"{r['removed']} removed from kept ones."]
        if scores.get("near_duplicates_by_transform"):
            lines += ["", "Re-uploads found (paired with another upload of their drawing) by transform: " + ", ".join(
                f"{k} {v['found']}/{v['uploads']}" for k, v in sorted(scores["near_duplicates_by_transform"].items()))]
        if "discarded_by_kind" in scores:
            lines += ["", "Discarded by kind: " + ", ".join(f"{k} {v['discarded']}/{v['count']}"
                                                          for k, v in scores["discarded_by_kind"].items())]
        lines += [f"Unreadable: {scores['unreadable']['reported']} reported and skipped "
                  f"({scores['unreadable']['matched']} of {scores['unreadable']['truth']} planted)."]
        if scores.get("final_out_of_domain_fraction") is not None:
            lines.append(f"Out-of-domain fraction left after dedup: {scores['final_out_of_domain_fraction']:.2%}")
    return "\n".join(lines) + "\n"
