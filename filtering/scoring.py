"""A curation run scored against an upload stream's truth (:mod:`amateur_drawings.synth.uploads`): the distinct
drawings lost, and the precision and recall of the out-of-domain filter and of near-duplicate removal."""

from __future__ import annotations

import numpy as np

from amateur_drawings.synth.uploads import load_truth
from filtering import cluster as clustering
from filtering import dedup as duplicates
from filtering.config import FilterRunConfig
from filtering.extract import load_embeddings
from filtering.layout import Paths, read_json


def precision_recall(true_positive: int, predicted: int, actual: int) -> dict:
    return {"true_positive": true_positive, "predicted": predicted, "actual": actual,
            "precision": round(true_positive / predicted, 4) if predicted else None,
            "recall": round(true_positive / actual, 4) if actual else None}


def _true_groups(labels: list[dict], rows) -> dict:
    groups: dict = {}
    for row in rows:
        group = labels[row]["duplicate_group"]
        if group is not None:
            groups.setdefault(group, []).append(row)
    return groups


def selection_scores(labels: list[dict], kept_as_drawings: set[int], removed: set[int] | None,
                     pairs: np.ndarray | None = None) -> dict:
    """Scores of one curation outcome against the truth (``labels``: the truth record of each row): the
    out-of-domain filter (positives: out-of-domain rows; predicted: rows not in ``kept_as_drawings``), what it
    discarded by kind, and, when ``removed`` (rows removed as near-duplicates) is given, the distinct drawings
    lost end to end and duplicate removal (a removal is correct while it removes at most ``n - 1`` of a true group
    of ``n`` uploads among the kept rows) and, given the predicted duplicate ``pairs`` (rows ``i, j``), the
    re-uploads found by transform (found: paired with another upload of the same drawing). Any method can be
    scored with it (``bench/bench_curation.py`` scores the pHash baseline so)."""
    out_of_domain = np.array([not t["in_domain"] for t in labels])
    discarded = np.array([i not in kept_as_drawings for i in range(len(labels))])
    scores: dict = {"out_of_domain": precision_recall(int((out_of_domain & discarded).sum()), int(discarded.sum()),
                                                       int(out_of_domain.sum()))}
    per_kind = {}
    for kind in sorted({t["kind"] for t in labels}):
        mask = np.array([t["kind"] == kind for t in labels])
        per_kind[kind] = {"count": int(mask.sum()), "discarded": int((mask & discarded).sum())}
    scores["discarded_by_kind"] = per_kind
    if removed is None:
        return scores

    def drawing(label: dict):
        return label.get("drawing", label.get("drawing_index")) if label["in_domain"] else None

    distinct = {drawing(t) for t in labels} - {None}
    after_filter = {drawing(labels[r]) for r in kept_as_drawings} - {None}
    after_dedup = {drawing(labels[r]) for r in kept_as_drawings if r not in removed} - {None}
    scores["distinct_drawings"] = {"total": len(distinct), "lost": len(distinct - after_dedup),
                                   "lost_to_out_of_domain_filter": len(distinct - after_filter),
                                   "lost_to_dedup": len(after_filter - after_dedup),
                                   "lost_fraction": round(len(distinct - after_dedup) / max(1, len(distinct)), 4)}
    groups = _true_groups(labels, sorted(kept_as_drawings))
    correct = sum(min(sum(r in removed for r in members), len(members) - 1) for members in groups.values())
    should = sum(len(members) - 1 for members in groups.values())
    scores["near_duplicates"] = precision_recall(int(correct), len(removed), int(should))
    kept_as: dict = {}
    for members in groups.values():
        left = [r for r in members if r not in removed]
        if len(members) > 1 and len(left) == 1:  # the group was reduced to one copy: which one?
            label = labels[left[0]]
            name = (label.get("transform") or "rephotograph") if label["kind"] == "near_duplicate" else "original"
            kept_as[name] = kept_as.get(name, 0) + 1
    reduced = sum(kept_as.values())
    best = kept_as.get("original", 0) + kept_as.get("exact", 0)
    scores["kept_copies"] = {"groups_reduced_to_one": reduced, "original_or_exact_copy": best,
                             "share": round(best / reduced, 4) if reduced else None, "by_kept": kept_as}
    if pairs is not None:
        found = set()
        for i, j in np.asarray(pairs)[:, :2].astype(np.int64):
            group = labels[i]["duplicate_group"]
            if group is not None and group == labels[j]["duplicate_group"]:
                found.update((int(i), int(j)))
        transforms: dict = {}
        for members in groups.values():
            for row in members:
                name = labels[row].get("transform")
                if name and len(members) > 1:
                    entry = transforms.setdefault(name, {"uploads": 0, "found": 0})
                    entry["uploads"] += 1
                    entry["found"] += int(row in found)
        scores["near_duplicates_by_transform"] = transforms
    return scores


def score_against_truth(config: FilterRunConfig) -> dict:
    """Precision/recall of the out-of-domain filter (positives: out-of-domain images among the embedded ones;
    predicted: rows of discarded clusters) and of duplicate removal (a removal is correct while it removes at most
    ``n - 1`` of a true group of ``n`` re-uploads; pairs are scored too)."""
    paths = Paths(config.work_dir)
    truth = load_truth(config.input.truth_file)
    _, manifest = load_embeddings(paths.features)
    entries = manifest["entries"]
    labels = [truth[e["file_name"]] for e in entries]
    unreadable_truth = [f for f, t in truth.items() if t["kind"] == "unreadable"]
    failed = {f["file_name"] for f in manifest["failures"]}
    scores: dict = {"unreadable": {"truth": len(unreadable_truth), "reported": len(failed),
                                   "matched": len(failed & set(unreadable_truth))}}
    if not (paths.cluster / "retained.json").exists():
        return scores  # cluster decisions not applied yet: nothing else to score
    cluster_kept = set(read_json(paths.cluster / "retained.json", "cluster stage")["rows"])
    image_path = paths.image_review / "retained.json"
    domain = read_json(image_path, "image review") if config.image_review.enabled and image_path.exists() else None
    kept_clusters = set(domain["rows"]) if domain else cluster_kept
    dedup_path = paths.dedup / "retained.json"
    dedup = read_json(dedup_path, "dedup") if dedup_path.exists() else None
    scores.update(selection_scores(labels, kept_clusters, set(dedup["removed_rows"]) if dedup else None,
                                   np.load(paths.dedup / "pairs.npy") if dedup else None))
    if domain:
        scores["out_of_domain_clusters_only"] = selection_scores(labels, cluster_kept, None)["out_of_domain"]
        scores["image_review"] = {k: domain[k] for k in ("shown", "decided", "rescued", "removed", "pending",
                                                         "shown_by_section") if k in domain}
        if domain.get("sub_clusters", {}).get("sub_clusters"):
            scores["image_review"]["sub_clusters"] = domain["sub_clusters"]
    if dedup:
        candidates = sorted(kept_clusters)
        groups = _true_groups(labels, candidates)
        pairs = np.load(paths.dedup / "pairs.npy")
        true_pairs = sum(len(m) * (len(m) - 1) // 2 for m in groups.values())
        hit = sum(1 for i, j, _ in pairs if labels[int(i)]["duplicate_group"] is not None
                  and labels[int(i)]["duplicate_group"] == labels[int(j)]["duplicate_group"])
        scores["near_duplicate_pairs"] = precision_recall(int(hit), int(len(pairs)), int(true_pairs))
        if dedup.get("method", "clusters") != "signals":
            scores["near_duplicate_threshold"] = {"used": dedup["threshold"],
                                                  "rule": dedup.get("threshold_rule", "fixed"),
                                                  "configured": config.dedup.threshold,
                                                  "l2_normalized": dedup.get("l2_normalized")}
            scores["near_duplicate_threshold_sweep"] = _threshold_sweep(config, labels, candidates, groups,
                                                                        dedup["threshold"])
            if dedup.get("threshold_rule", "fixed") != "fixed":
                scores["near_duplicates_at_configured_threshold"] = _threshold_sweep(
                    config, labels, candidates, groups, config.dedup.threshold, (1.0,))[0]
        else:
            scores["near_duplicate_rule"] = {"rule": dedup["rule"], "candidates": dedup["num_candidates"]}
        final_rows = dedup["rows"]
        scores["final_out_of_domain_fraction"] = round(float(np.mean([not labels[r]["in_domain"]
                                                                      for r in final_rows])), 4) if final_rows else None
    return scores


def _threshold_sweep(config: FilterRunConfig, labels: list[dict], rows: list[int], groups: dict[int, list[int]],
                     around: float, fractions: tuple[float, ...] = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0)) -> list[dict]:
    """Duplicate-removal precision/recall at thresholds around ``around`` (the one used): to see, with the
    truth, how sensitive the choice is. Reported only; the truth never chooses the threshold."""
    paths = Paths(config.work_dir)
    embeddings, manifest = load_embeddings(paths.features)
    arrays = clustering.load_cluster_arrays(paths.cluster)
    sizes = np.array([[e["width"], e["height"]] for e in manifest["entries"]], np.int64).reshape(-1, 2)
    should = sum(len(members) - 1 for members in groups.values())
    sweep = []
    for fraction in fractions:
        threshold = round(around * fraction, 6)
        result = duplicates.find_duplicates(embeddings, np.array(rows, np.int64), sizes, threshold,
                                            config.dedup.method, arrays["assignments"], arrays["neighbours"],
                                            config.dedup.keep_rule, config.dedup.ivf_lists, config.dedup.ivf_probes)
        removed = set(result["removed"].tolist())
        correct = sum(min(sum(r in removed for r in members), len(members) - 1) for members in groups.values())
        sweep.append({"threshold": threshold, **precision_recall(int(correct), len(removed), int(should))})
    return sweep
