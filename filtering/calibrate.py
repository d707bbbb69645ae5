"""Calibrate the near-duplicate rule on a labelled split: a curation run over an upload stream with truth.

    amateur-drawings filter calibrate CONFIG [--target-precision 0.98] [--out rule.json] [--set KEY=VALUE ...]
    amateur-drawings filter calibrate CONFIG --copy-weights [--set KEY=VALUE ...]   # the kept-copy weights instead

``CONFIG`` is a ``filter run`` config whose stream has a truth file and whose embed and signals stages have run
(``amateur-drawings filter run`` does both). The split is the stream's drawings and their re-uploads (what near-
duplicate removal sees once the out-of-domain filter has done its work): their candidate pairs
(:func:`filtering.dedup.candidate_pairs`), the pair features, and the truth (same ``duplicate_group``) go to
:func:`filtering.dedup.calibrate_rule`; identical files always count as duplicates (the first clause). It prints
the rule (to put in ``dedup.rule`` or ``filtering.config.CALIBRATED_RULE``) with its precision and recall on this
split; score it on another stream (a new seed and size) before trusting it.
"""

from __future__ import annotations

import numpy as np

from amateur_drawings.errors import ConfigError
from filtering import dedup as duplicates
from filtering.config import FilterRunConfig


def _truth(config: FilterRunConfig) -> dict:
    if not config.input.truth_file:
        raise ConfigError(f"{config.work_dir}: input.truth_file is needed to calibrate (a `filter stream` folder's "
                          "truth.json)")
    from amateur_drawings.synth.uploads import load_truth

    return load_truth(config.input.truth_file)


def calibration_split(config: FilterRunConfig) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, int]:
    """Candidate pairs among the stream's in-domain rows, their features, their truth and the number of true
    duplicate pairs among those rows."""
    from filtering import pipeline
    from filtering.extract import load_embeddings
    from filtering.layout import Paths

    paths = Paths(config.work_dir)
    embeddings, manifest = load_embeddings(paths.features)
    truth = _truth(config)
    labels = [truth[e["file_name"]] for e in manifest["entries"]]
    record, signals = pipeline.image_signals(config)
    rows = np.array([r for r, t in enumerate(labels) if t["in_domain"]], np.int64)
    pairs, features, _ = pipeline.dedup_pair_features(config, embeddings, manifest, rows, record, signals)
    group = [t["duplicate_group"] for t in labels]
    is_duplicate = np.array([group[i] is not None and group[i] == group[j] for i, j in pairs], bool)
    members: dict = {}
    for row in rows:
        if group[row] is not None:
            members.setdefault(group[row], []).append(row)
    true_pairs = sum(len(m) * (len(m) - 1) // 2 for m in members.values())
    return pairs, features, is_duplicate, true_pairs


def embedding_alone(features: dict[str, np.ndarray], is_duplicate: np.ndarray, true_pairs: int,
                    target_precision: float, decided: np.ndarray | None = None) -> dict:
    """For each embedding pair feature: the largest recall (of ``true_pairs``) a single bound on it reaches at
    ``target_precision`` on these candidate pairs, and that bound; how far an embedding alone would carry the
    rule (an untrained against a trained embedding, say). Given ``decided`` (the pairs a rule calls duplicates),
    also ``beyond_rule``: the true pairs under that bound the rule does not have."""
    report = {}
    for name in ("embedding", "whole_embedding"):
        values = features.get(name)
        if values is None or not np.isfinite(values).any():
            continue
        order = np.argsort(values, kind="stable")
        hits = np.cumsum(is_duplicate[order])
        precision = hits / np.arange(1, len(order) + 1)
        good = np.flatnonzero((precision >= target_precision) & np.isfinite(values[order]))
        best = int(good[np.argmax(hits[good])]) if len(good) else None
        report[name] = {"recall": round(float(hits[best]) / max(1, true_pairs), 4) if best is not None else 0.0,
                        "bound": float(values[order][best]) if best is not None else None}
        if decided is not None and best is not None:
            under = values <= values[order][best]
            report[name]["beyond_rule"] = int((under & is_duplicate & ~np.asarray(decided, bool)).sum())
    return report


#: The weights :func:`calibrate_copy_weights` tries (:data:`filtering.signals.QUALITY_WEIGHTS`,
#: :data:`filtering.copy_choice.COVERAGE_WEIGHT`, :data:`filtering.copy_choice.ORIENTATION_WEIGHT` and
#: :data:`filtering.copy_choice.AGREEMENT_WEIGHT`).
COPY_WEIGHT_GRID = {"detail": (0.0, 0.5, 1.0), "dark_border": (0.0, 2.0, 4.0), "periodicity": (0.0, 0.5, 1.0),
                    "coverage": (0.0, 0.5, 1.0, 2.0), "orientation": (0.0, 1.0), "agreement": (0.0, 0.5, 1.0, 2.0)}


def calibrate_copy_weights(config: FilterRunConfig) -> dict:
    """The kept-copy weights by grid search on the stream's true duplicate groups (two or more readable uploads of
    one drawing): the share of groups whose highest-scored member is the original or an exact copy, with
    resolution and sharpness alone and with the best weights of :data:`COPY_WEIGHT_GRID` (first best in grid order)."""
    import itertools
    from pathlib import Path

    from amateur_drawings.images.load import load_image
    from filtering import pipeline
    from filtering.copy_choice import copy_group_terms
    from filtering.extract import load_embeddings
    from filtering.layout import Paths
    from filtering.signals import analysis_size, copy_terms, image_statistics

    _, manifest = load_embeddings(Paths(config.work_dir).features)
    truth = _truth(config)
    labels = [truth[e["file_name"]] for e in manifest["entries"]]
    _, signals = pipeline.image_signals(config)
    groups: dict = {}
    for row, label in enumerate(labels):
        if label["in_domain"] and label["duplicate_group"] is not None:
            groups.setdefault(label["duplicate_group"], []).append(row)
    members_terms = []
    for rows in (r for r in groups.values() if len(r) > 1):
        terms = []
        for row in rows:
            rgb = load_image(Path(config.input.images_dir) / manifest["entries"][row]["file_name"])
            terms.append({"base": image_statistics(analysis_size(rgb), rgb.shape[1], rgb.shape[0])[1],
                          **copy_terms(rgb), **copy_group_terms(signals, row, [o for o in rows if o != row]),
                          "original": labels[row]["kind"] != "near_duplicate" or labels[row]["transform"] == "exact"})
        most = max(t["matches"] for t in terms)
        for t in terms:
            t["agreement"] = t["matches"] / most if most > 0 else 0.0
        members_terms.append(terms)

    def share(weights: dict) -> float:
        hits = 0
        for terms in members_terms:
            scores = [t["base"] + weights["detail"] * t["detail"] - weights["dark_border"] * t["dark_border"]
                      - weights["periodicity"] * t["periodicity"] + weights["coverage"] * t["coverage"]
                      + weights["orientation"] * t["orientation"] + weights["agreement"] * t["agreement"]
                      for t in terms]
            hits += terms[int(np.argmax(scores))]["original"]
        return round(hits / max(1, len(members_terms)), 4)

    best = None
    for values in itertools.product(*COPY_WEIGHT_GRID.values()):
        weights = dict(zip(COPY_WEIGHT_GRID, values))
        value = share(weights)
        if best is None or value > best[0]:
            best = (value, weights)
    from filtering.copy_choice import AGREEMENT_WEIGHT, COVERAGE_WEIGHT, ORIENTATION_WEIGHT
    from filtering.signals import QUALITY_WEIGHTS

    shipped = {**{k: QUALITY_WEIGHTS[k] for k in ("detail", "dark_border", "periodicity")},
               "coverage": COVERAGE_WEIGHT, "orientation": ORIENTATION_WEIGHT, "agreement": AGREEMENT_WEIGHT}
    return {"groups": len(members_terms), "share_resolution_and_sharpness": share(dict.fromkeys(COPY_WEIGHT_GRID, 0.0)),
            "share_shipped": share(shipped), "share_shipped_without_orientation": share({**shipped, "orientation": 0.0}),
            "share_shipped_without_agreement": share({**shipped, "agreement": 0.0}),
            "share_best": best[0], "weights": best[1]}


def calibrate(config: FilterRunConfig, target_precision: float = 0.98) -> dict:
    """The near-duplicate rule calibrated on the run's stream at ``target_precision``, with its precision and recall
    on this split, the recall of each embedding alone and what the split holds."""
    pairs, features, is_duplicate, true_pairs = calibration_split(config)
    result = duplicates.calibrate_rule(features, is_duplicate, target_precision)
    result["rule"] = [{"same_file_min": 1.0}] + [c for c in result["rule"] if c != {"same_file_min": 1.0}]
    decided = duplicates.rule_matches(result["rule"], features)
    hit = int((decided & is_duplicate).sum())
    result.update(precision=round(hit / max(1, int(decided.sum())), 4), recall=round(hit / max(1, true_pairs), 4),
                  true_pairs=true_pairs, candidate_recall=round(int(is_duplicate.sum()) / max(1, true_pairs), 4),
                  stream=config.input.truth_file, candidate_neighbours=config.dedup.candidate_neighbours,
                  embedding_alone=embedding_alone(features, is_duplicate, true_pairs, target_precision, decided))
    return result
