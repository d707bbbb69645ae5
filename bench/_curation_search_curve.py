"""bench/bench_curation_scale.py's second part: the candidate search's recall against the exact search, on a finished
run's stored arrays (the in-domain rows) padded with distractor rows to each size (the distractors are described in
bench_curation_scale.py's docstring). Split from that script, which runs the stages (part 1) and fits and plots them
(part 3)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np


# --- part 2: candidate search on stored arrays with distractors ----------------------------------------------
def _stored(work: Path, stream: Path) -> dict:
    from amateur_drawings.synth.uploads import load_truth
    from filtering.extract import load_embeddings
    from filtering.signals import load_signals

    boxes, manifest = load_embeddings(work / "embed" / "features")
    whole, _ = load_embeddings(work / "embed" / "features_whole")
    _, signals = load_signals(work / "signals")
    truth = load_truth(stream / "truth.json")
    labels = [truth[e["file_name"]] for e in manifest["entries"]]
    rows = np.array([r for r, t in enumerate(labels) if t["in_domain"]], np.int64)
    return {"embeddings": np.asarray(boxes[rows]), "whole": np.asarray(whole[rows]),
            **{key: np.asarray(signals[key][rows]) for key in ("phash", "phash_variants", "ink_phash", "ink_variants")},
            "groups": [labels[r]["duplicate_group"] for r in rows]}


def _with_distractors(stored: dict, size: int, seed: int) -> dict:
    """``stored`` followed by ``size - len(stored)`` distractor rows (see bench_curation_scale.py's docstring)."""
    rng = np.random.default_rng(seed)
    count = len(stored["groups"])
    extra = max(0, size - count)
    source = rng.integers(0, count, extra)
    out = {"groups": stored["groups"] + [None] * extra}
    for key in ("embeddings", "whole"):
        from filtering import dedup as duplicates

        base = stored[key]
        squared, _ = duplicates.nearest(base, base[rng.choice(count, min(count, 1000), False)], 2, {"method": "exact"},
                                        binary=False)
        scale = 2.0 * float(np.median(np.sqrt(np.maximum(squared[:, 1], 0)))) / np.sqrt(base.shape[1])
        moved = base[source] + rng.normal(0, scale, (extra, base.shape[1])).astype(np.float32)
        moved /= np.linalg.norm(moved, axis=1, keepdims=True)
        out[key] = np.concatenate([base, moved.astype(np.float32)])
    for key, variants in (("phash", "phash_variants"), ("ink_phash", "ink_variants")):
        flips = np.zeros((extra, 64), np.uint8)
        np.put_along_axis(flips, np.argsort(rng.random((extra, 64)), axis=1)[:, :20], 1, axis=1)
        mask = np.packbits(flips, axis=1)
        out[key] = np.concatenate([stored[key], stored[key][source] ^ mask])
        out[variants] = np.concatenate([stored[variants], stored[variants][source] ^ mask[:, None]])
    return out


def _true_pairs(pairs: np.ndarray, groups: list) -> set[tuple[int, int]]:
    return {(int(i), int(j)) for i, j in pairs if groups[i] is not None and groups[i] == groups[j]}


def _search(data: dict, plan: dict, query_rows: np.ndarray, timed_rows: np.ndarray) -> tuple[np.ndarray, dict]:
    """Candidate pairs of ``query_rows`` (every index built on all rows), and the CPU seconds: of building the
    indexes, and of querying ``timed_rows`` scaled to all rows (a query's cost does not depend on which row asks)."""
    from filtering import dedup as duplicates

    size = len(data["groups"])
    found, build, timed = [], 0.0, 0.0
    spaces = [(base, variants, True) for base, variants in (("phash", "phash_variants"), ("ink_phash", "ink_variants"))]
    spaces += [(key, None, False) for key in ("embeddings", "whole")]
    for base, variants, binary in spaces:
        cpu = time.process_time()
        index = duplicates.build_index(data[base], plan, binary)
        build += time.process_time() - cpu

        def queries(rows):
            if not binary:
                return data[base][rows]
            return np.concatenate([data[base][rows][:, None], data[variants][rows]], axis=1).reshape(-1, 8)

        rerank = plan.get("rerank", 0) if plan.get("pca_dims") and not binary else 0
        cpu = time.process_time()
        duplicates.search_index(index, queries(timed_rows), 3, binary, base=data[base], rerank=rerank)
        timed += time.process_time() - cpu
        _, ids = duplicates.search_index(index, queries(query_rows), 3, binary, base=data[base], rerank=rerank)
        per_row = ids.size // max(1, len(query_rows))
        owner = np.repeat(query_rows, per_row)
        found.append(np.stack([owner, ids.reshape(-1)], 1)[ids.reshape(-1) >= 0])
        del index
    pairs = np.sort(np.concatenate(found), axis=1)
    pairs = np.unique(pairs[pairs[:, 0] != pairs[:, 1]], axis=0)
    return pairs, {"build_cpu_s": build, "query_cpu_s": timed * size / max(1, len(timed_rows)),
                   "cpu_s": build + timed * size / max(1, len(timed_rows)), "timed_queries": int(len(timed_rows))}


def parse_plans(text: str) -> list[dict]:
    """``ivf:probes=32;hnsw:ef_search=128,pca_dims=0`` -> the keyword arguments of each plan."""
    plans = []
    for item in (t for t in text.split(";") if t.strip()):
        method, _, rest = item.strip().partition(":")
        plans.append({"method": method, **{k: int(v) for k, v in (kv.split("=") for kv in rest.split(",") if kv)}})
    return plans


def search_curve(stored: dict, sizes: list[int], plans: list[dict], seed: int, exact_queries: int) -> list[dict]:
    from filtering import dedup as duplicates

    rows_real = np.arange(len(stored["groups"]))
    out = []
    for size in sizes:
        data = _with_distractors(stored, size, seed)
        # Exact: the true pairs need only the real rows' queries (every true pair has two real rows); its cost is
        # measured on `exact_queries` queries and scaled to all of them.
        timed = np.sort(np.random.default_rng(seed).choice(size, min(size, exact_queries), False))
        exact_pairs, exact_cost = _search(data, {"method": "exact"}, rows_real, timed)
        truth = _true_pairs(exact_pairs, data["groups"])
        row = {"size": size, "true_pairs_exact": len(truth), "exact": exact_cost, "approximate": []}
        for kwargs in plans:
            kwargs = dict(kwargs)
            method = kwargs.pop("method")
            plan = duplicates.candidate_search_plan(size, method, 1, **{"seed": seed, **kwargs})
            pairs, cost = _search(data, plan, rows_real, timed)
            hit = len(truth & _true_pairs(pairs, data["groups"]))
            row["approximate"].append({**plan, **cost, "recall_of_exact": hit / max(1, len(truth))})
            cpu = cost["cpu_s"]
            print(f"  search n={size} {describe(plan)}: recall {row['approximate'][-1]['recall_of_exact']:.4f}, "
                  f"{cpu:.1f} CPU s ({cost['build_cpu_s']:.1f} building); exact {row['exact']['cpu_s']:.1f} CPU s "
                  f"(queries timed on {len(timed)} rows, scaled to {size:,}); load {os.getloadavg()[0]:.1f}", flush=True)
        out.append(row)
    return out


def merge_curves(earlier: list[dict], later: list[dict]) -> list[dict]:
    """The search curve of an earlier call with a later call's sizes added; at a size both measured, the later exact
    search and the plans of both (a plan measured twice: the later)."""
    rows = {row["size"]: row for row in earlier}
    for row in later:
        if row["size"] in rows:
            kept = [plan for plan in rows[row["size"]]["approximate"]
                    if describe(plan) not in {describe(p) for p in row["approximate"]}]
            row = {**row, "approximate": kept + row["approximate"]}
        rows[row["size"]] = row
    return [rows[size] for size in sorted(rows)]


def describe(plan: dict) -> str:
    """A plan in a few words: ``ivf 1265 lists, 64 probes, PCA 128`` or ``hnsw m 32, ef 128, no PCA``."""
    pca = f"PCA {plan['pca_dims']}" if plan.get("pca_dims") else "no PCA"
    if plan.get("pca_dims") and plan.get("rerank"):
        pca += f", re-ranked from {plan['rerank']}x"
    if plan["method"] == "ivf":
        return f"ivf {plan['lists']} lists, {plan['probes']} probes, {pca}"
    if plan["method"] == "hnsw":
        return f"hnsw m {plan['m']}, ef {plan['ef_search']}, {pca}"
    return plan["method"]
