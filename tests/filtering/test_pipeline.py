import json

import numpy as np
import pytest

from amateur_drawings.cli.main import main
from amateur_drawings.config import load_config
from filtering import pipeline
from filtering.config import FilterRunConfig
from filtering.extract import load_embeddings
from filtering.review_html import DecisionError
from tiny_curation import write_tiny_filter_config


def test_filter_run_end_to_end_reports_funnel_and_scores(tiny_stream, tmp_path, capsys):
    config_path = write_tiny_filter_config(tmp_path, tiny_stream)
    assert main(["filter", "run", str(config_path)]) == 0
    out = capsys.readouterr().out
    assert "after near-duplicate removal" in out and "out_of_domain" in out
    work = tmp_path / "work"
    report = json.loads((work / "report.json").read_text())
    counts = [stage["count"] for stage in report["funnel"]["stages"]]
    assert counts[0] == 24 and counts[1] == 22 and counts == sorted(counts, reverse=True)
    assert report["scores"]["unreadable"] == {"truth": 2, "reported": 2, "matched": 2}
    assert {"out_of_domain", "near_duplicates", "near_duplicate_pairs"} <= set(report["scores"])
    scores = report["scores"]
    assert scores["near_duplicate_rule"]["rule"][0] == {"same_file_min": 1.0}
    lost = scores["distinct_drawings"]
    assert lost["total"] > 0 and lost["lost"] == lost["lost_to_out_of_domain_filter"] + lost["lost_to_dedup"]
    assert "Distinct drawings lost" in (work / "report.md").read_text()
    assert scores["image_review"]["shown"] >= 1 and scores["image_review"]["pending"] == 0
    # the whole images are embedded beside the box crops (the whole_embedding pair feature), row for row
    config = load_config(config_path, FilterRunConfig).model
    boxes, manifest = load_embeddings(work / "embed" / "features")
    whole = pipeline.whole_image_embeddings(config, boxes, manifest)
    assert whole is not None and whole.shape == boxes.shape and not np.allclose(whole, boxes)
    groups = json.loads((work / "dedup" / "groups.json").read_text())
    assert groups["whole_embedding_scale"] > 0
    assert groups["candidate_search"] == {"method": "exact", "rows": groups["candidate_search"]["rows"],
                                          "ivf_from_rows": 20_000}  # recorded; 22 rows are far below the switch
    assert isinstance(boxes, np.memmap)  # embed/features/embeddings.npy, read as it is indexed
    from filtering.calibrate import COPY_WEIGHT_GRID, calibrate_copy_weights

    copies = calibrate_copy_weights(config)  # the kept-copy weights' grid search on this stream's true groups
    assert copies["groups"] >= 1 and set(copies["weights"]) == set(COPY_WEIGHT_GRID)
    assert 0 <= copies["share_resolution_and_sharpness"] <= copies["share_best"] <= 1
    capsys.readouterr()
    record = tmp_path / "rule.json"  # the rule's calibration on this stream, from the command line
    assert main(["filter", "calibrate", str(config_path), "--target-precision", "0.99", "--out", str(record)]) == 0
    calibrated = json.loads(capsys.readouterr().out)
    assert calibrated == json.loads(record.read_text()) and calibrated["rule"][0] == {"same_file_min": 1.0}
    assert 0 <= calibrated["recall"] <= 1 and calibrated["true_pairs"] >= 1
    for name in ("cluster/gallery.html", "dedup/histogram.png", "dedup/groups.json", "review/batch_000.html",
                 "signals/signals.json", "image_review/images.html", "image_review/scores.npy",
                 "config.resolved.yaml", "cluster/retained.json", "dedup/retained.json"):
        assert (work / name).exists(), name
    # the manual review round trip: accept everything on the first page, then finalize
    config = load_config(config_path, FilterRunConfig).model
    record = json.loads((work / "review" / "review.json").read_text())
    rows = record["batches"][0]["rows"]
    export = tmp_path / "review_export.json"
    decisions = [{"index": rows[0], "decision": "exclude", "reasons": ["no_full_figure"]}] + [
        {"index": r, "decision": "keep"} for r in rows[1:]]
    export.write_text(json.dumps({"kind": "review_decisions", "run_id": record["review_id"], "batch": 0,
                                  "decisions": decisions}))
    assert main(["filter", "review-import", str(config_path), str(export)]) == 0
    assert json.loads(capsys.readouterr().out)["appended"] == len(rows)
    log = work / "review" / "decisions.jsonl"
    lines = log.read_text()
    capsys.readouterr()
    # re-importing the same export is a no-op (the shared importer skips a known export_sha256); the old spelling
    # still works and says the new one
    assert main(["filter", "review", "import", str(config_path), "--decisions", str(export)]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["appended"] == 0
    assert "`amateur-drawings filter review import` is now `amateur-drawings filter review-import`" in captured.err
    assert log.read_text() == lines
    # so is applying the cluster decisions again (the simulated reviewer's export is deterministic)
    cluster_log = work / "cluster" / "decisions.jsonl"
    cluster_lines = cluster_log.read_text()
    retained = json.loads((work / "cluster" / "retained.json").read_text())
    again = pipeline.stage_apply_clusters(config)
    assert cluster_log.read_text() == cluster_lines and again["rows"] == retained["rows"]
    assert pipeline.stage_apply_clusters(config, [str(work / "cluster" / "simulated_decisions.json")])["rows"] == \
        retained["rows"] and cluster_log.read_text() == cluster_lines
    summary = pipeline.review_finalize(config)
    assert summary["accepted"] == len(rows) - 1 and summary["excluded"] == 1
    assert summary["pending"] == record["num_rows"] - len(rows)
    table = {r["reason"]: r["count"] for r in summary["reasons"]}
    assert table["no_full_figure"] == 1 and sum(table.values()) == 1
    final = json.loads((work / "review" / "final.json").read_text())
    assert final["num_rows"] == len(rows) - 1
    # groups.json names each group's files, and groups.png is captioned with them
    entries = json.loads((work / "embed" / "features" / "manifest.json").read_text())["entries"]
    groups = json.loads((work / "dedup" / "groups.json").read_text())["groups"]
    assert groups and all(g["kept_file"] == entries[g["kept"]]["file_name"] and g["kept_file"] in g["member_files"]
                          and g["member_files"] == [entries[r]["file_name"] for r in g["members"]] for g in groups)
    # a page budget smaller than what there is to decide: the page says what it left unshown, and so does the funnel
    small = load_config(config_path, FilterRunConfig, ["image_review.max_fraction=0.05",
                                                       "image_review.min_count=0"]).model
    images = pipeline.stage_image_review(small)
    assert images["shown"] == images["budget"] == 2 and images["num_candidates"] > 2
    assert sum(images["not_shown"].values()) == images["num_candidates"] - 2
    page = (work / "image_review" / "images.html").read_text()
    assert f"This page shows 2 of the {images['num_candidates']} images to decide one by one" in page
    assert f"Not shown: {images['num_candidates'] - 2} (" in page
    from filtering.report import funnel

    line = next(s["stage"] for s in funnel(small)["stages"] if s["stage"].startswith("after the image page"))
    assert f"{images['num_candidates'] - 2} of {images['num_candidates']} images to decide never shown" in line


def test_run_stops_for_cluster_review_and_refuses_other_decisions(tiny_stream, tmp_path, capsys):
    config_path = write_tiny_filter_config(tmp_path, tiny_stream, source="file")
    assert main(["filter", "run", str(config_path)]) == 2  # stopped: the gallery awaits a reviewer
    assert "clusters have no decision yet" in capsys.readouterr().out
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"kind": "cluster_decisions", "run_id": "0123456789abcdef", "decisions": []}))
    assert main(["filter", "apply", str(config_path), "--decisions", str(foreign)]) == 1
    assert "cannot be applied to another run" in capsys.readouterr().err
    config = load_config(config_path, FilterRunConfig).model
    with pytest.raises(DecisionError):
        pipeline.stage_apply_clusters(config, [str(foreign)])


def test_embed_stage_resumes_after_sigkill(tiny_stream, tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    import torch

    config_path = write_tiny_filter_config(tmp_path, tiny_stream)
    command = [sys.executable, "-m", "amateur_drawings.cli.main", "filter", "embed", str(config_path),
               "--set", "embed.steps=80", "embed.checkpoint_every_steps=1", "embed.log_every_steps=1"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    checkpoint = tmp_path / "work" / "embed" / "train" / "latest.pth"  # the one trainer's checkpoint
    deadline = time.monotonic() + 120
    while not checkpoint.exists() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.2)
    time.sleep(0.5)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert checkpoint.exists(), "no checkpoint before the kill"
    killed_at = torch.load(checkpoint, weights_only=False)["trainer"]["iteration"]
    assert 0 < killed_at < 80
    finished = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert finished.returncode == 0, finished.stderr[-2000:]
    records = [json.loads(line) for line in (checkpoint.parent / "metrics.jsonl").read_text().splitlines()]
    steps = [r["iteration"] for r in records if r["kind"] == "train"]
    assert steps[-1] == 80 and killed_at + 1 in steps
    assert steps.count(1) == 1  # it never started over
    assert (tmp_path / "work" / "embed" / "features" / "manifest.json").exists()


def test_shipped_filter_configs_validate():
    from pathlib import Path

    paths = sorted((Path(__file__).resolve().parents[2] / "configs" / "filter").glob("*.yaml"))
    assert len(paths) >= 3  # paper, stream_cpu, uploads_cpu at least: a moved folder must not leave nothing to check
    for path in paths:
        assert load_config(path, FilterRunConfig).model.work_dir, path


def test_a_rule_with_an_unknown_feature_is_refused_at_load_naming_the_clause(tmp_path):
    from amateur_drawings.errors import ConfigError

    path = tmp_path / "bad.yaml"
    path.write_text("input: {images_dir: x}\nwork_dir: w\ndedup: {rule: [{same_file_min: 1}, {colour_max: 3}]}\n")
    with pytest.raises(ConfigError, match=r"rule\[1\] key 'colour_max'"):
        load_config(path, FilterRunConfig)


def test_mixed_clusters_are_re_clustered_and_shown_by_sub_cluster(tiny_stream, tmp_path):
    config_path = write_tiny_filter_config(tmp_path, tiny_stream)
    assert main(["filter", "run", str(config_path), "--set", "cluster_review.simulated_mixed_share=0.01",
                 "image_review.sub_cluster_size=3", "image_review.sub_cluster_shown=2",
                 "image_review.max_fraction=1.0"]) == 0
    work = tmp_path / "work"
    page = json.loads((work / "image_review" / "page.json").read_text())
    assert page["num_mixed_rows"] > 0 and page["sub_clusters"]
    shown = {r for group in page["sub_clusters"] for r in group}
    assert shown <= set(page["rows"]) and all(1 <= len(group) <= 2 for group in page["sub_clusters"])
    assert "sub-cluster" in (work / "image_review" / "images.html").read_text()
    retained = json.loads((work / "image_review" / "retained.json").read_text())
    counts = retained["sub_clusters"]
    assert counts["sub_clusters"] == len(page["sub_clusters"]) and counts["agreed"] + counts["disagreed"] >= 1
    report = json.loads((work / "report.json").read_text())
    assert report["scores"]["image_review"]["sub_clusters"] == counts
    assert sum(retained["shown_by_section"].values()) == len(page["rows"])
    assert retained["shown_by_section"]["mixed"] >= len(shown)


def test_own_uploads_on_a_cpu_with_the_documented_command_as_written(tiny_stream, tmp_path, capsys):
    """docs/curation.md's own-uploads commands: a folder of images, no COCO file, no truth, clusters decided by
    hand; the run stops for the gallery, the decisions are applied, and the run goes on to the review pages. The
    embedding is trained on the folder itself (2 of the config's 300 steps here, to stay test-sized)."""
    work = tmp_path / "curate"
    config = "configs/filter/uploads_cpu.yaml"
    overrides = ["--set", f"input.images_dir={tiny_stream / 'images'}", f"work_dir={work}", "embed.steps=2"]
    assert main(["filter", "run", config, *overrides]) == 2  # stopped: the clusters are yours to decide
    out = capsys.readouterr().out
    assert f"open {work / 'cluster' / 'gallery.html'}" in out and (work / "cluster" / "gallery.html").exists()
    clustering = json.loads((work / "cluster" / "clustering.json").read_text())
    export = tmp_path / "cluster_decisions.json"
    export.write_text(json.dumps({"kind": "cluster_decisions", "run_id": clustering["clustering_id"], "batch": 0,
                                  "decisions": [{"cluster": c, "decision": "keep"}
                                                for c in range(clustering["num_clusters"])]}))
    assert main(["filter", "apply", config, "--decisions", str(export), *overrides]) == 0
    assert main(["filter", "run", config, *overrides]) == 0
    out = capsys.readouterr().out
    assert "after near-duplicate removal" in out and "review pages:" in out
    assert (work / "review" / "batch_000.html").exists() and (work / "image_review" / "images.html").exists()
    assert (work / "embed" / "train" / "latest.pth").exists()  # trained on the folder's own images, no labels
