"""The curation stages end to end (paper, Amateur Drawing Dataset): embed -> image signals -> cluster -> apply
cluster decisions -> per-image out-of-domain review -> near-duplicates -> manual review. The work directory's
layout is :mod:`filtering.layout`; the report (the funnel and, on a synthetic upload stream, the scores against its
truth) is :mod:`filtering.report` and :mod:`filtering.scoring`. Every ``retained.json`` / ``final.json`` is a
manifest: the embedding rows kept and their files and boxes.
"""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import faiss
import numpy as np

from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.review.decisions import decision_log_keys
from amateur_drawings.util.fileio import atomic_write_json, replace_file
from amateur_drawings.util.progress import progress_bar
from amateur_drawings.viz.overlays import make_gallery, save_png
from filtering import cluster as clustering
from filtering import copy_choice
from filtering import dedup as duplicates
from filtering import simulated_reviewer
from filtering.config import FilterRunConfig
from filtering.embed_train import train_embedding
from filtering.extract import extract_embeddings, load_embeddings
from filtering.items import Item, list_items, load_crop
from filtering.layout import Paths, read_json
from filtering.report import write_report
from filtering.review_html import (REASONS, DecisionError, import_cluster_decisions, import_image_decisions,
                                   import_review_decisions, read_decision_log, thumbnail_data_uri,
                                   write_cluster_gallery, write_image_page, write_review_batch)

logger = logging.getLogger(__name__)


def _retained_manifest(stage: str, rows: np.ndarray, manifest: dict, **extra) -> dict:
    rows = np.asarray(rows, dtype=np.int64)
    return {"kind": "retained", "stage": stage, "embedding_id": manifest["embedding_id"], **extra,
            "num_rows": int(len(rows)), "rows": rows.tolist(),
            "entries": [manifest["entries"][int(r)] for r in rows]}


def _tile(images_dir: str, entry: dict, size_px: int) -> str:
    try:
        crop, _ = load_crop(images_dir, Item.from_dict(entry))
    except ImageLoadError:
        crop = np.full((size_px, size_px, 3), 128, np.uint8)
    return thumbnail_data_uri(crop, size_px)


def stage_embed(config: FilterRunConfig, progress: bool = True) -> Path:
    """Train the embedding (unless ``config.checkpoint``) and extract features; returns the manifest path."""
    paths = Paths(config.work_dir)
    items = list_items(config.input.images_dir, config.input.coco_file)
    if not items:
        raise ConfigError(f"{config.input.images_dir}: no images found")
    model_path = Path(config.checkpoint) if config.checkpoint else None
    if model_path is None:
        model_path = train_embedding(config.embed, config.input.images_dir, items, paths.train,
                                     bbox_margin=config.extract.bbox_margin, progress=progress)
    manifest_path = extract_embeddings(model_path, config.input.images_dir, items, paths.features, config.extract,
                                       progress=progress, engine=config.engine)
    if manifest_path is not None and _embeds_whole_images_too(config, items):
        whole_items = [Item(item.row, item.file_name) for item in items]
        extract_embeddings(model_path, config.input.images_dir, whole_items, paths.features_whole, config.extract,
                           progress=progress, engine=config.engine)
    return manifest_path


def _embeds_whole_images_too(config: FilterRunConfig, items) -> bool:
    return config.extract.whole_image and config.extract.crop_to_bbox and any(
        item.bbox_xywh is not None for item in items)


def whole_image_embeddings(config: FilterRunConfig, embeddings: np.ndarray, manifest: dict) -> np.ndarray | None:
    """The whole-image embedding of every row (aligned with ``embeddings``): the rows' own embeddings when they
    are whole images already, ``embed/features_whole/`` when the rows are box crops (None when it was not made)."""
    if not manifest["crop_to_bbox"] or all(e.get("bbox_xywh") is None for e in manifest["entries"]):
        return embeddings
    path = Paths(config.work_dir).features_whole
    if not (path / "manifest.json").exists():
        return None
    whole, whole_manifest = load_embeddings(path)
    if [e["row"] for e in whole_manifest["entries"]] != [e["row"] for e in manifest["entries"]]:
        raise ConfigError(f"{path}: whole-image embeddings do not list the rows of {Paths(config.work_dir).features}; "
                          f"delete {path} and run `filter embed` again")
    return whole


def embedding_search(space: np.ndarray, rows: np.ndarray, k: int, plan: dict) -> tuple[np.ndarray, np.ndarray]:
    """Each of ``rows``' ``k`` nearest among ``rows`` in an embedding space (squared distances, positions in
    ``rows``), searched as the candidate search searches (``plan``), the rows read from ``space`` as needed."""
    points = duplicates.rows_of(space, np.asarray(rows, np.int64))
    return duplicates.nearest(points, points, k, plan, binary=False)


def relative_scale(embeddings: np.ndarray | None, rows: np.ndarray, plan: dict | None = None,
                   searched: tuple[np.ndarray, np.ndarray] | None = None) -> float | None:
    """Otsu's split of the nearest-neighbour distances among ``rows``: the unit of an embedding pair feature (the
    neighbours found as the candidate search finds them, ``plan``; ``searched``: that search's result when made)."""
    if embeddings is None or len(rows) <= 2:
        return None
    squared = (searched or embedding_search(embeddings, rows, 2, plan or {"method": "exact"}))[0]
    nearest = np.sqrt(np.maximum(squared[:, 1], 0))
    nearest = nearest[np.isfinite(nearest) & (nearest > 0)]
    return duplicates.otsu_threshold(nearest) if len(nearest) >= 2 else None


def dedup_candidates(config: FilterRunConfig, embeddings: np.ndarray, manifest: dict, rows: np.ndarray,
                     record: dict, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, dict]:
    """Candidate pairs among ``rows`` and the embedding scales and candidate search used (each embedding space
    searched once: for its scale and for its candidates)."""
    rows = np.sort(np.asarray(rows, np.int64))
    whole = whole_image_embeddings(config, embeddings, manifest)
    search = config.dedup.candidate_search
    plan = duplicates.candidate_search_plan(len(rows), search.method, search.ivf_from_rows, search.lists,
                                            search.probes, search.seed, rerank=search.rerank)
    spaces = {"embedding": embeddings, "whole_embedding": whole}
    k = min(config.dedup.candidate_neighbours + 1, len(rows))
    searched = {name: embedding_search(space, rows, k, plan) if space is not None and len(rows) > 2 else None
                for name, space in spaces.items()}
    scales = {name: relative_scale(space, rows, plan, searched[name]) for name, space in spaces.items()}
    scales["candidate_search"] = plan
    ids = None if len(rows) <= 2 else [searched[name][1] for name, space in spaces.items() if space is not None]
    candidates = duplicates.candidate_pairs(signals, record["sha256"], rows, config.dedup.candidate_neighbours,
                                            embeddings, whole, plan, ids)
    return candidates, scales


def dedup_pair_features(config: FilterRunConfig, embeddings: np.ndarray, manifest: dict, rows: np.ndarray,
                        record: dict, signals: dict[str, np.ndarray]) -> tuple[np.ndarray, dict, dict]:
    """Candidate pairs among ``rows`` (:func:`dedup_candidates`), their joined features and the embedding scales
    and candidate search used."""
    candidates, scales = dedup_candidates(config, embeddings, manifest, rows, record, signals)
    features = duplicates.pair_features(signals, record["sha256"], candidates, embeddings, scales["embedding"],
                                        whole_image_embeddings(config, embeddings, manifest),
                                        scales["whole_embedding"])
    return candidates, features, scales


def stage_cluster(config: FilterRunConfig, progress: bool = True) -> dict:
    """k-means and the keep/discard gallery (``cluster/gallery.html``); returns the clustering record."""
    paths = Paths(config.work_dir)
    embeddings, manifest = load_embeddings(paths.features)
    record = clustering.cluster_embeddings(_cluster_features(config, embeddings), manifest, paths.cluster,
                                           config.cluster)
    arrays = clustering.load_cluster_arrays(paths.cluster)
    gallery = config.cluster.gallery
    by_cluster = clustering.members_by_cluster(arrays["assignments"], record["num_clusters"])

    def cards():  # one cluster's thumbnails at a time: the page is written card by card
        for cluster in progress_bar(range(record["num_clusters"]), desc="cluster gallery", unit="cluster",
                                    disable=not progress):
            rows = by_cluster[cluster]
            members = clustering.gallery_members(arrays["assignments"], arrays["distances"], cluster,
                                                 gallery.nearest, gallery.median, gallery.farthest, rows)
            groups = {name: [(f"row {r} · d={arrays['distances'][r]:.3f} · {manifest['entries'][r]['file_name']}",
                              _tile(config.input.images_dir, manifest["entries"][r], gallery.thumbnail_px))
                             for r in member_rows] for name, member_rows in members.items()}
            yield {"cluster": cluster, "size": int(len(rows)),
                   "mean_distance": float(arrays["distances"][rows].mean()) if len(rows) else 0.0, "groups": groups}

    write_cluster_gallery(paths.cluster / "gallery.html", record["clustering_id"], cards())
    return record


def _cluster_features(config: FilterRunConfig, embeddings: np.ndarray):
    """What k-means sees (``cluster.features``): the (memory-mapped) embeddings, or their features beside the
    statistics made on demand (:class:`filtering.ood.ImageFeatures`)."""
    if config.cluster.features == "embedding":
        return embeddings
    from filtering.ood import ImageFeatures

    _, signals = image_signals(config)
    return ImageFeatures(signals["statistics"], embeddings)


def stage_apply_clusters(config: FilterRunConfig, decisions_files: list[str] | None = None) -> dict:
    """Import cluster decisions (refused if made for another clustering) and write ``cluster/retained.json``."""
    paths = Paths(config.work_dir)
    record = clustering.load_clustering(paths.cluster)
    log = paths.cluster / "decisions.jsonl"
    files = list(decisions_files or [])
    if not files and config.cluster_review.source == "simulated":
        files = [str(simulated_reviewer.simulated_cluster_decisions(config, paths.cluster / "simulated_decisions.json"))]
    elif not files and config.cluster_review.decisions_file:
        files = [config.cluster_review.decisions_file]
    for path in files:
        import_cluster_decisions(path, record, log)
    latest = read_decision_log(log, "clustering_id", record["clustering_id"], "cluster")
    sizes = record["cluster_sizes"]
    undecided = [c for c in range(record["num_clusters"]) if c not in latest and sizes[c] > 0]
    if undecided and config.cluster_review.undecided == "error":
        raise DecisionError(f"{paths.cluster / 'gallery.html'}: {len(undecided)} of {record['num_clusters']} "
                            f"clusters have no decision yet (e.g. {undecided[:5]}); review them and export, or set "
                            f"cluster_review.undecided to keep or discard")
    discard_default = config.cluster_review.undecided == "discard"
    discarded = sorted(c for c in range(record["num_clusters"])
                       if (latest[c]["decision"] == "discard" if c in latest else discard_default))
    mixed = sorted(c for c in latest if latest[c]["decision"] == "mixed")  # kept until decided image by image
    _, manifest = load_embeddings(paths.features)
    assignments = clustering.load_cluster_arrays(paths.cluster)["assignments"]
    rows = np.flatnonzero(~np.isin(assignments, discarded))
    retained = _retained_manifest("cluster", rows, manifest, clustering_id=record["clustering_id"],
                                  discarded_clusters=discarded, mixed_clusters=mixed, undecided_clusters=undecided)
    atomic_write_json(paths.cluster / "retained.json", retained)
    return retained


def stage_signals(config: FilterRunConfig, progress: bool = True) -> dict:
    """Hashes, ORB key points and statistics of every embedded row's image (``signals/``); reused when done."""
    from filtering.signals import compute_signals

    paths = Paths(config.work_dir)
    _, manifest = load_embeddings(paths.features)
    return compute_signals(config.input.images_dir, manifest["entries"], paths.signals, progress=progress,
                           chunk_files=config.extract.shard_size, engine=config.engine)


def image_signals(config: FilterRunConfig) -> tuple[dict, dict[str, np.ndarray]]:
    from filtering.signals import load_signals

    paths = Paths(config.work_dir)
    if load_signals(paths.signals, required=False) is None:
        stage_signals(config, progress=False)
    return load_signals(paths.signals)


def stage_image_review(config: FilterRunConfig, decisions_files: list[str] | None = None) -> dict:
    """Per-image in-domain scores learnt from the cluster decisions, the image page (``image_review/images.html``)
    and its decisions on top of the clusters' (``image_review/retained.json``)."""
    from filtering.ood import ImageFeatures, disputed_rows, follow_sub_clusters, out_of_fold_scores, sub_clusters

    paths = Paths(config.work_dir)
    review = config.image_review
    embeddings, manifest = load_embeddings(paths.features)
    cluster_kept = read_json(paths.cluster / "retained.json", "cluster decisions applied")
    record = clustering.load_clustering(paths.cluster)
    assignments = clustering.load_cluster_arrays(paths.cluster)["assignments"]
    num_rows = len(assignments)
    kept = np.zeros(num_rows, bool)
    kept[np.array(cluster_kept["rows"], np.int64)] = True
    mixed = np.isin(assignments, cluster_kept.get("mixed_clusters", []))
    decided = ~mixed & ~np.isin(assignments, cluster_kept.get("undecided_clusters", []))
    _, signals = image_signals(config)
    features = ImageFeatures(signals["statistics"], embeddings if review.embedding_weight > 0 else None,
                             review.embedding_weight)
    scores = out_of_fold_scores(features, kept.astype(np.int64), assignments, decided, review.folds,
                                review.regularization, review.seed)
    paths.image_review.mkdir(parents=True, exist_ok=True)
    from amateur_drawings.util.fileio import atomic_path

    with atomic_path(paths.image_review / "scores.npy") as tmp:
        np.save(tmp, scores)
    max_count = max(1, review.min_count, int(np.ceil(review.max_fraction * num_rows)))
    mixed_rows = np.flatnonzero(mixed)
    always = mixed_rows[np.argsort(scores[mixed_rows], kind="stable")]
    sub, representatives = np.full(num_rows, -1, np.int64), []
    if review.sub_cluster_size and len(mixed_rows):
        sub, representatives = sub_clusters(features, assignments, cluster_kept.get("mixed_clusters", []),
                                            review.sub_cluster_size, review.sub_cluster_shown, review.seed)
        always = np.concatenate(representatives) if representatives else always[:0]
    candidates = disputed_rows(scores, kept & ~mixed, np.flatnonzero(~mixed), review.threshold, num_rows, always)
    rows, unshown = candidates[:max_count], candidates[max_count:]
    page_id = hashlib.sha256(json.dumps([record["clustering_id"], cluster_kept["rows"], rows,
                                         review.model_dump(mode="json", exclude={"decisions_file"})])
                             .encode()).hexdigest()[:16]
    status = {int(r): ("mixed" if mixed[r] else "kept" if kept[r] else "discarded") for r in candidates}
    sections = (("rescue_candidates", "discarded"), ("mixed", "mixed"), ("stray_candidates", "kept"))
    not_shown = {name: sum(1 for r in unshown if status[r] == prefix) for name, prefix in sections}
    page = {"page_id": page_id, "clustering_id": record["clustering_id"], "rows": rows,
            "num_mixed_rows": int(len(mixed_rows)), "max_count": max_count, "num_candidates": len(candidates),
            "not_shown": not_shown, "sub_clusters": [group.tolist() for group in representatives]}
    atomic_write_json(paths.image_review / "page.json", page, indent=1)
    status.update({int(r): f"mixed; sub-cluster {int(sub[r])}, {int((sub == sub[r]).sum())} uploads" for r in rows
                   if sub[r] >= 0})
    items = [{"row": r, "caption": f"row {r} · cluster {int(assignments[r])} ({status[r]}) · in-domain score "
                                   f"{scores[r]:.2f} · {manifest['entries'][r]['file_name']}",
              "uri": _tile(config.input.images_dir, manifest["entries"][r], review.thumbnail_px)} for r in rows]
    write_image_page(paths.image_review / "images.html", page_id, items, budget={
        "shown": len(rows), "candidates": len(candidates), "max_count": max_count, "max_fraction": review.max_fraction,
        "min_count": review.min_count,
        "num_rows": num_rows, "not_shown": not_shown})
    files = list(decisions_files or [])
    if not files and config.cluster_review.source == "simulated":
        files = [str(simulated_reviewer.simulated_image_decisions(config, page, paths.image_review / "simulated_decisions.json"))]
    elif not files and review.decisions_file:
        files = [review.decisions_file]
    log = paths.image_review / "decisions.jsonl"
    _image_log(log, page_id)  # sets aside the log of an earlier page
    for path in files:
        import_image_decisions(path, page_id, set(rows), log)
    latest = _image_log(log, page_id)
    final = kept.copy()
    followed, sub_counts = follow_sub_clusters(sub, representatives, {r: d["decision"] for r, d in latest.items()},
                                               scores, review.threshold)
    for row, keep in followed.items():
        final[row] = keep
    for row, decision in latest.items():
        final[row] = decision["decision"] == "keep"
    retained_rows = np.flatnonzero(final)
    rescued = sum(1 for r, d in latest.items() if d["decision"] == "keep" and not kept[r])
    removed = sum(1 for r, d in latest.items() if d["decision"] == "discard" and kept[r])
    retained = _retained_manifest("image_review", retained_rows, manifest, clustering_id=record["clustering_id"],
                                  page_id=page_id, shown=len(rows), decided=len(latest), rescued=rescued,
                                  removed=removed, pending=len(rows) - len(latest), sub_clusters=sub_counts,
                                  shown_by_section={name: sum(1 for r in rows if status[r].startswith(prefix))
                                                    for name, prefix in sections},
                                  budget=max_count, num_candidates=len(candidates), not_shown=not_shown)
    atomic_write_json(paths.image_review / "retained.json", retained)
    return retained


def _image_log(log: Path, page_id: str) -> dict[int, dict]:
    """The latest decision per row for ``page_id`` (a log made for an earlier page is started afresh: the page
    changes when the cluster decisions do)."""
    if log.exists():
        ids = decision_log_keys(log, "page_id")
        if ids - {page_id}:
            replace_file(log, log.with_name(f"decisions.{sorted(ids - {page_id})[0]}.jsonl"))
    return read_decision_log(log, "page_id", page_id, "row")


def _domain_retained(config: FilterRunConfig) -> dict:
    """The rows kept as drawings: after the image review when it is enabled, else after the cluster review."""
    paths = Paths(config.work_dir)
    if config.image_review.enabled:
        return stage_image_review(config)
    return read_json(paths.cluster / "retained.json", "cluster decisions applied")


def _dedup_by_signals(config: FilterRunConfig, embeddings: np.ndarray, manifest: dict, rows: np.ndarray) -> dict:
    """Candidate pairs, their joined features, the rule and non-chaining groups (``dedup.method: signals``)."""
    record, signals = image_signals(config)
    candidates, features, scales = dedup_pair_features(config, embeddings, manifest, rows, record, signals)
    scale = scales["embedding"]
    is_duplicate = duplicates.rule_matches(config.dedup.rule, features)
    verified = np.concatenate([candidates[is_duplicate].astype(np.float64),
                               features["matches"][is_duplicate, None].astype(np.float64)], axis=1) \
        if len(candidates) else np.zeros((0, 3), np.float64)
    groups = copy_choice.best_copies(copy_choice.leader_groups(candidates[is_duplicate], signals["quality"]),
                                    verified, signals)
    kept = np.array([k for k, _ in groups], np.int64)
    removed = np.sort(np.concatenate([m[m != k] for k, m in groups])) if groups else np.zeros(0, np.int64)
    pairs = verified
    nearest_hash = np.full(len(rows), np.inf, np.float32)
    if len(candidates):  # each row's smallest pHash distance among its candidate pairs
        order = np.argsort(rows, kind="stable")
        for side in (0, 1):
            np.minimum.at(nearest_hash, order[np.searchsorted(rows, candidates[:, side], sorter=order)],
                          features["phash"])
    return {"pairs": pairs, "groups": [m for _, m in groups], "kept": kept, "removed": removed,
            "retained": np.setdiff1d(rows, removed), "nearest": nearest_hash, "embedding_scale": scale,
            "whole_embedding_scale": scales["whole_embedding"], "candidate_search": scales["candidate_search"],
            "num_candidates": int(len(candidates)), "candidates": candidates, "features": features}


def stage_dedup(config: FilterRunConfig, kept_drawings: dict | None = None) -> dict:
    """Near-duplicates among the rows kept as drawings (after the image review, or the cluster review when it is
    off; ``kept_drawings``: that stage's manifest when it was just made); writes ``dedup/``."""
    paths = Paths(config.work_dir)
    embeddings, manifest = load_embeddings(paths.features)
    record = clustering.load_clustering(paths.cluster)
    cluster_kept = read_json(paths.cluster / "retained.json", "cluster decisions applied")
    if cluster_kept["clustering_id"] != record["clustering_id"]:
        raise DecisionError(f"{paths.cluster / 'retained.json'}: made for another clustering; run `filter apply`")
    kept_drawings = kept_drawings or _domain_retained(config)
    arrays = clustering.load_cluster_arrays(paths.cluster)
    sizes = np.array([[e["width"], e["height"]] for e in manifest["entries"]], np.int64).reshape(-1, 2)
    if config.dedup.threads:
        faiss.omp_set_num_threads(config.dedup.threads)
    rows = np.array(kept_drawings["rows"], np.int64)
    calibration = None
    threshold = None
    if config.dedup.method == "signals":
        result = _dedup_by_signals(config, embeddings, manifest, rows)
        rule_bounds = [v for clause in config.dedup.rule for k, v in clause.items() if k == "phash_max"]
        histogram_line = float(max(rule_bounds)) if rule_bounds else 10.0
    else:
        def search(threshold: float) -> dict:
            return duplicates.find_duplicates(
                embeddings, rows, sizes, threshold, config.dedup.method, arrays["assignments"],
                arrays["neighbours"], config.dedup.keep_rule, config.dedup.ivf_lists, config.dedup.ivf_probes,
                config.dedup.query_batch_size)

        result = search(config.dedup.threshold)
        threshold = config.dedup.threshold
        if config.dedup.threshold_rule != "fixed":
            calibration = duplicates.calibrate_threshold(result["nearest"], config.dedup.threshold_rule,
                                                         config.dedup.threshold_percentile,
                                                         config.dedup.threshold_scale,
                                                         config.dedup.threshold_max_fraction)
            calibration["configured_threshold"] = config.dedup.threshold
            calibration["at_configured_threshold"] = {
                "pairs": int(len(result["pairs"])), "groups": len(result["groups"]),
                "removed": int(len(result["removed"])),
                "largest_group": int(len(result["groups"][0])) if result["groups"] else 0}
            threshold = calibration["threshold"]
            logger.info("near-duplicate threshold %s: %.4g (the configured %.4g would remove %d of %d)",
                        config.dedup.threshold_rule, threshold, config.dedup.threshold, len(result["removed"]),
                        len(rows))
            result = search(threshold)
        histogram_line = threshold
    paths.dedup.mkdir(parents=True, exist_ok=True)
    duplicates.write_pairs(paths.dedup / "pairs.npy", result["pairs"])
    entries = manifest["entries"]
    groups = [{"kept": int(k), "kept_file": entries[int(k)]["file_name"], "members": g.tolist(),
               "member_files": [entries[int(r)]["file_name"] for r in g]}
              for g, k in zip(result["groups"], result["kept"])]
    facts = {"method": config.dedup.method, "l2_normalized": manifest["l2_normalized"]}
    if config.dedup.method == "signals":
        facts.update(rule=config.dedup.rule, candidate_neighbours=config.dedup.candidate_neighbours,
                     num_candidates=result["num_candidates"], embedding_scale=result["embedding_scale"],
                     whole_embedding_scale=result["whole_embedding_scale"],
                     candidate_search=result["candidate_search"],
                     grouping="leader: every member a duplicate of the kept, best copy")
    else:
        facts.update(threshold=threshold, threshold_rule=config.dedup.threshold_rule, calibration=calibration,
                     keep_rule=config.dedup.keep_rule)
    atomic_write_json(paths.dedup / "groups.json", {**facts, "groups": groups})
    histogram, counts = duplicates.distance_histogram(result["nearest"], histogram_line, config.dedup.histogram_bins)
    save_png(paths.dedup / "histogram.png", histogram)
    atomic_write_json(paths.dedup / "histogram.json", counts)
    _groups_gallery(config, manifest, groups, paths.dedup / "groups.png")
    retained = _retained_manifest("dedup", result["retained"], manifest, clustering_id=record["clustering_id"],
                                  **facts, num_pairs=int(len(result["pairs"])), num_groups=len(groups),
                                  removed_rows=result["removed"].tolist())
    atomic_write_json(paths.dedup / "retained.json", retained)
    return retained


def _groups_gallery(config: FilterRunConfig, manifest: dict, groups: list[dict], path: Path, per_row: int = 6) -> None:
    from amateur_drawings.images.load import image_path, load_image

    tiles, captions = [], []
    blank = np.full((8, 8, 3), 90, np.uint8)
    for number, group in enumerate(groups[:config.dedup.gallery_groups]):
        members = sorted(group["members"], key=lambda r: r != group["kept"])[:per_row]
        for row in members:
            entry = manifest["entries"][row]
            try:
                tiles.append(load_image(image_path(config.input.images_dir, entry["file_name"])))
            except ImageLoadError:
                tiles.append(blank)
            captions.append(f"group {number} {'KEEP' if row == group['kept'] else 'copy'}\n{entry['file_name']}")
        tiles += [blank] * (per_row - len(members))
        captions += [""] * (per_row - len(members))
    if tiles:
        save_png(path, make_gallery(tiles, captions, columns=per_row, tile_size=128, max_caption_lines=2))


def stage_review_export(config: FilterRunConfig) -> dict:
    """Manual-review batches (``review/batch_NNN.html``) over the dedup stage's retained rows."""
    paths = Paths(config.work_dir)
    retained = read_json(paths.dedup / "retained.json", "dedup result")
    review_id = hashlib.sha256(json.dumps([retained["embedding_id"], retained["clustering_id"],
                                           retained["rows"]]).encode()).hexdigest()[:16]
    rows = retained["rows"]
    size = config.review.batch_size
    batches = []
    for batch, start in enumerate(range(0, len(rows), size)):
        entries = retained["entries"][start:start + size]
        items = [{"index": e["index"], "caption": f"row {e['index']} · {e['file_name']}",
                  "uri": _tile(config.input.images_dir, e, config.review.thumbnail_px)} for e in entries]
        page = paths.review / f"batch_{batch:03d}.html"
        write_review_batch(page, review_id, batch, items)
        batches.append({"batch": batch, "page": page.name, "rows": [e["index"] for e in entries]})
    record = {"review_id": review_id, "embedding_id": retained["embedding_id"],
              "clustering_id": retained["clustering_id"], "num_rows": len(rows), "batches": batches}
    atomic_write_json(paths.review / "review.json", record, indent=1)
    return record


def review_import(config: FilterRunConfig, files: list[str]) -> int:
    paths = Paths(config.work_dir)
    record = read_json(paths.review / "review.json", "review export")
    valid = {row for batch in record["batches"] for row in batch["rows"]}
    return sum(import_review_decisions(path, record["review_id"], valid, paths.review / "decisions.jsonl")
               for path in files)


def review_finalize(config: FilterRunConfig) -> dict:
    """The final manifest (accepted rows) and the exclusion-reason table in the paper's form."""
    paths = Paths(config.work_dir)
    record = read_json(paths.review / "review.json", "review export")
    latest = read_decision_log(paths.review / "decisions.jsonl", "review_id", record["review_id"], "index")
    _, manifest = load_embeddings(paths.features)
    rows = [row for batch in record["batches"] for row in batch["rows"]]
    accepted = [r for r in rows if r in latest and latest[r]["decision"] == "keep"]
    excluded = [r for r in rows if r in latest and latest[r]["decision"] == "exclude"]
    pending = [r for r in rows if r not in latest]
    mentions = {name: 0 for name, _, _ in REASONS}
    for row in excluded:
        for reason in latest[row]["reasons"]:
            mentions[reason] += 1
    total = max(1, sum(mentions.values()))
    table = [{"reason": name, "label": label, "count": mentions[name], "share": round(mentions[name] / total, 4),
              "paper_share": paper} for name, label, paper in REASONS]
    atomic_write_json(paths.review / "exclusions.json", {"review_id": record["review_id"], "excluded": len(excluded),
                                                         "reasons": table}, indent=1)
    final = _retained_manifest("review", np.array(accepted, np.int64), manifest, review_id=record["review_id"],
                               clustering_id=record["clustering_id"], num_excluded=len(excluded),
                               num_pending=len(pending))
    atomic_write_json(paths.review / "final.json", final)
    return {"accepted": len(accepted), "excluded": len(excluded), "pending": len(pending), "reasons": table}


def run_all(config: FilterRunConfig, progress: bool = True) -> dict:
    """embed -> cluster -> apply -> dedup -> review export -> report. Stops (with a report) after clustering when
    cluster decisions are still to be made in ``cluster/gallery.html``."""
    stage_embed(config, progress)
    stage_signals(config, progress)
    stage_cluster(config, progress)
    try:
        stage_apply_clusters(config)
    except DecisionError as error:
        report = write_report(config)
        report["stopped"] = str(error)
        return report
    stage_dedup(config)
    stage_review_export(config)
    return write_report(config)
