"""Near-duplicate removal: pairs closer than a Euclidean threshold, grouped, one kept per group.

Paper: near-duplicates removed "where the Euclidean distance was under 0.5". faiss's range search takes the
*squared* L2 radius and returns squared distances; :func:`range_pairs` is the one place that squares the threshold
and takes the square root back, so every other function speaks Euclidean distance.

Search strategies (``method``):

- ``clusters``: each k-means cluster's members against the members of that cluster and of its ``m`` nearest
  clusters (by centroid). Cost ~ sum of |cluster| x |cluster + neighbours| instead of N^2; duplicates that fall
  in clusters further apart are missed (``bench/bench_dedup.py`` measures the recall against ``exact``);
- ``ivf``: one faiss ``IndexIVFFlat`` searched with ``ivf_probes`` lists (approximate, for millions);
- ``exact``: all pairs, a flat index (the reference).

Pairs become groups by connected components; the kept member of a group is the largest image (width x height),
ties to the lowest row (the first upload); rule ``first`` keeps the lowest row.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import cv2
import faiss
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

logger = logging.getLogger(__name__)


def range_pairs(index: faiss.Index, queries: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (query, base) pair of Euclidean distance < ``threshold``: query positions, base ids, distances."""
    radius_squared = float(threshold) ** 2  # faiss range_search takes the squared L2 radius
    limits, squared, ids = index.range_search(np.ascontiguousarray(queries, dtype=np.float32), radius_squared)
    query = np.repeat(np.arange(len(queries), dtype=np.int64), np.diff(limits.astype(np.int64)))
    return query, ids.astype(np.int64), np.sqrt(np.maximum(squared, 0)).astype(np.float32)


def _unique_pairs(first: np.ndarray, second: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """``(P, 3)`` float64 rows ``i, j, distance`` with ``i < j``, each pair once, sorted."""
    keep = first != second
    low, high = np.minimum(first, second)[keep], np.maximum(first, second)[keep]
    distance = distance[keep]
    if not len(low):
        return np.zeros((0, 3), np.float64)
    order = np.lexsort((high, low))
    low, high, distance = low[order], high[order], distance[order]
    fresh = np.ones(len(low), bool)
    fresh[1:] = (low[1:] != low[:-1]) | (high[1:] != high[:-1])
    return np.stack([low[fresh], high[fresh], distance[fresh]], axis=1).astype(np.float64)


def pairs_exact(embeddings: np.ndarray, rows: np.ndarray, threshold: float, batch_size: int = 16384,
                with_nearest: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """All pairs among ``rows`` under ``threshold`` (flat index), and each row's nearest-neighbour distance."""
    points = np.ascontiguousarray(embeddings[rows], dtype=np.float32)
    index = faiss.IndexFlatL2(points.shape[1])
    index.add(points)
    return _search_all(index, points, rows, threshold, batch_size, with_nearest)


def pairs_ivf(embeddings: np.ndarray, rows: np.ndarray, threshold: float, lists: int = 1024, probes: int = 8,
              batch_size: int = 16384, seed: int = 0, with_nearest: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Approximate pairs with an IVF index (trained on at most ``256 * lists`` points, drawn with ``seed``)."""
    points = np.ascontiguousarray(embeddings[rows], dtype=np.float32)
    index = ivf_index(points, lists, probes, seed)
    index.add(points)
    return _search_all(index, points, rows, threshold, batch_size, with_nearest)


def _ivf_sample(count: int, lists: int, seed: int, per_list: int = 256) -> np.ndarray:
    """The rows an IVF quantizer trains on: at most ``per_list * lists``, drawn with ``seed`` (faiss would otherwise
    subsample by itself, silently)."""
    size = min(count, per_list * lists)
    return np.arange(count) if size == count else np.sort(np.random.default_rng(seed).choice(count, size, False))


def ivf_index(points: np.ndarray, lists: int, probes: int, seed: int = 0, pca_dims: int | None = None,
              train_per_list: int = 256, iterations: int = 10) -> faiss.Index:
    """An empty, trained L2 ``IndexIVFFlat`` of ``min(lists, N // 4)`` lists searching ``probes`` of them, trained
    on at most ``train_per_list`` points a list (``iterations`` of k-means); with ``pca_dims`` (below the points'
    dimension) the vectors are first projected on their first principal components (a PCA trained on the same
    points), which the lists then hold instead of the full vectors."""
    lists = max(1, min(lists, len(points) // 4))
    dim = points.shape[1]
    reduced = pca_dims if pca_dims and pca_dims < dim else None
    ivf = faiss.IndexIVFFlat(faiss.IndexFlatL2(reduced or dim), reduced or dim, lists, faiss.METRIC_L2)
    sample = _ivf_sample(len(points), lists, seed, train_per_list)
    ivf.cp.max_points_per_centroid = -(-len(sample) // lists) + 1  # we subsampled; faiss must not again
    ivf.cp.niter = iterations
    ivf.cp.seed = seed
    ivf.nprobe = min(probes, lists)
    index = faiss.IndexPreTransform(faiss.PCAMatrix(dim, reduced), ivf) if reduced else ivf
    index.train(np.ascontiguousarray(points[sample], dtype=np.float32))
    return index


def binary_ivf_index(codes: np.ndarray, lists: int, probes: int, seed: int = 0, train_per_list: int = 256,
                     iterations: int = 10) -> faiss.IndexBinaryIVF:
    """The same for ``(N, bytes)`` uint8 binary codes (Hamming distance): an empty, trained ``IndexBinaryIVF``."""
    lists = max(1, min(lists, len(codes) // 4))
    bits = codes.shape[1] * 8
    index = faiss.IndexBinaryIVF(faiss.IndexBinaryFlat(bits), bits, lists)
    sample = _ivf_sample(len(codes), lists, seed, train_per_list)
    index.cp.max_points_per_centroid = -(-len(sample) // lists) + 1
    index.cp.niter = iterations
    index.cp.seed = seed
    index.train(np.ascontiguousarray(codes[sample]))
    index.nprobe = min(probes, lists)
    return index


def _search_all(index: faiss.Index, points: np.ndarray, rows: np.ndarray, threshold: float,
                batch_size: int, with_nearest: bool) -> tuple[np.ndarray, np.ndarray]:
    found = []
    nearest = np.full(len(rows), np.inf, np.float32)
    for start in range(0, len(points), batch_size):
        chunk = points[start:start + batch_size]
        query, base, distance = range_pairs(index, chunk, threshold)
        found.append((rows[query + start], rows[base], distance))
        if with_nearest:
            squared, ids = index.search(chunk, 2)
            other = (ids >= 0) & (ids != np.arange(start, start + len(chunk))[:, None])
            nearest[start:start + len(chunk)] = np.where(other, np.sqrt(np.maximum(squared, 0)), np.inf).min(axis=1)
    return _concat(found), nearest


def pairs_within_clusters(embeddings: np.ndarray, rows: np.ndarray, assignments: np.ndarray,
                          neighbours: np.ndarray, threshold: float,
                          with_nearest: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Pairs among ``rows`` under ``threshold``, each cluster searched against itself and its neighbour clusters
    (``neighbours`` ``(k, m)``), and each row's nearest-neighbour distance within that search (for the
    histogram; inf where ``with_nearest`` is False). Nearest distances are aligned with ``sorted(rows)``."""
    rows = np.sort(np.asarray(rows, dtype=np.int64))
    labels = assignments[rows]
    order = np.argsort(labels, kind="stable")
    sorted_labels = labels[order]
    clusters = np.unique(sorted_labels)
    starts = np.searchsorted(sorted_labels, clusters)
    ends = np.searchsorted(sorted_labels, clusters, side="right")
    members = {int(c): rows[order[s:e]] for c, s, e in zip(clusters, starts, ends)}
    rows_sorted = np.sort(rows)
    nearest = np.full(len(rows), np.inf, np.float32)
    found = []
    for cluster, own in members.items():
        base_rows = np.concatenate([own] + [members[int(n)] for n in neighbours[cluster] if int(n) in members])
        index = faiss.IndexFlatL2(embeddings.shape[1])
        index.add(np.ascontiguousarray(embeddings[base_rows], dtype=np.float32))
        queries = np.ascontiguousarray(embeddings[own], dtype=np.float32)
        query, base, distance = range_pairs(index, queries, threshold)
        found.append((own[query], base_rows[base], distance))
        if with_nearest:
            squared, ids = index.search(queries, min(2, len(base_rows)))
            other = (ids >= 0) & (base_rows[np.maximum(ids, 0)] != own[:, None])
            values = np.where(other, np.sqrt(np.maximum(squared, 0)), np.inf).min(axis=1)
            nearest[np.searchsorted(rows_sorted, own)] = values
    return _concat(found), nearest


def _concat(found: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> np.ndarray:
    if not found:
        return np.zeros((0, 3), np.float64)
    return _unique_pairs(*(np.concatenate([f[k] for f in found]) for k in range(3)))


def group_pairs(pairs: np.ndarray) -> list[np.ndarray]:
    """Connected components of the pair graph with two or more members, as sorted row arrays (largest first)."""
    if not len(pairs):
        return []
    first, second = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    nodes, inverse = np.unique(np.concatenate([first, second]), return_inverse=True)
    count = len(nodes)
    graph = coo_matrix((np.ones(len(first)), (inverse[:len(first)], inverse[len(first):])), shape=(count, count))
    _, labels = connected_components(graph, directed=False)
    groups = [np.sort(nodes[labels == label]) for label in np.unique(labels)]
    return sorted(groups, key=lambda g: (-len(g), int(g[0])))


def choose_kept(group: np.ndarray, sizes_wh: np.ndarray, rule: str = "largest_resolution") -> int:
    """The row kept from a duplicate ``group`` (see the module docstring for the rules)."""
    if rule == "first":
        return int(group.min())
    if rule != "largest_resolution":
        raise ValueError(f"unknown keep rule {rule!r}")
    pixels = sizes_wh[group, 0].astype(np.int64) * sizes_wh[group, 1]
    best = np.flatnonzero(pixels == pixels.max())
    return int(group[best].min())


def distance_histogram(nearest: np.ndarray, threshold: float, bins: int = 50, width_px: int = 640,
                       height_px: int = 320) -> tuple[np.ndarray, dict]:
    """A PNG-ready ``(H, W, 3)`` uint8 histogram of nearest-neighbour distances with the threshold as a red line,
    and its counts (``edges``, ``counts``). Pairs under the threshold are the mass left of the line."""
    values = nearest[np.isfinite(nearest)]
    top = float(max(threshold * 2, np.quantile(values, 0.99) if len(values) else 1.0))
    counts, edges = np.histogram(np.clip(values, 0, top), bins=bins, range=(0, top))
    image = np.full((height_px, width_px, 3), 255, np.uint8)
    left, bottom, plot_w, plot_h = 50, height_px - 40, width_px - 70, height_px - 70
    peak = max(1, int(counts.max()) if len(counts) else 1)
    for i, count in enumerate(counts):
        x0 = left + int(i * plot_w / bins)
        x1 = left + int((i + 1) * plot_w / bins) - 1
        colour = (200, 90, 90) if edges[i + 1] <= threshold else (110, 110, 110)
        cv2.rectangle(image, (x0, bottom - int(count / peak * plot_h)), (x1, bottom), colour, -1)
    x = left + int(threshold / top * plot_w)
    cv2.line(image, (x, bottom), (x, bottom - plot_h - 5), (220, 0, 0), 2)
    cv2.line(image, (left, bottom), (left + plot_w, bottom), (0, 0, 0), 1)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for fraction in (0, 0.25, 0.5, 0.75, 1.0):
        px = left + int(fraction * plot_w)
        cv2.putText(image, f"{fraction * top:.2f}", (px - 12, bottom + 16), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(image, f"nearest-neighbour distance (threshold {threshold:g}; peak {peak})", (left, 20), font, 0.5,
                (0, 0, 0), 1, cv2.LINE_AA)
    return image, {"edges": edges.tolist(), "counts": counts.tolist()}


def otsu_threshold(values: np.ndarray, bins: int = 256) -> float:
    """Otsu's split of ``log(values)``: the cut maximising the between-class variance of the two sides.

    On nearest-neighbour distances of a collection with re-uploads, the left mode is the re-uploads (their
    nearest neighbour is another photo of the same sheet) and the right mode everything else; the cut is the
    valley between them. Deterministic, no labels."""
    values = np.asarray(values, np.float64)
    values = values[np.isfinite(values) & (values > 0)]
    if len(values) < 2:
        raise ValueError("otsu_threshold: fewer than two finite, positive distances")
    logs = np.log(values)
    counts, edges = np.histogram(logs, bins=bins)
    centers = (edges[:-1] + edges[1:]) / 2
    weights = counts / counts.sum()
    w0 = np.cumsum(weights)[:-1]
    m0 = np.cumsum(weights * centers)[:-1]
    total = float((weights * centers).sum())
    w1 = 1 - w0
    with np.errstate(divide="ignore", invalid="ignore"):
        between = np.where((w0 > 0) & (w1 > 0), (m0 * w1 - (total - m0) * w0) ** 2 / (w0 * w1), -1.0)
    return float(np.exp(edges[int(np.argmax(between)) + 1]))


def calibrate_threshold(nearest: np.ndarray, rule: str, percentile: float = 10.0, scale: float = 1.0,
                        max_fraction: float = 0.5) -> dict:
    """A near-duplicate threshold from the embedding's own nearest-neighbour distances (no labels).

    ``rule``: ``otsu`` (:func:`otsu_threshold` of the NN distances, times ``scale``) or ``percentile`` (the
    ``percentile``-th percentile of the NN distances, times ``scale``). Either is capped at the
    ``max_fraction`` quantile of the NN distances, so that at most that share of the rows can have a pair.
    Returns ``threshold`` and the facts that made it (recorded next to the paper's 0.5).
    """
    values = nearest[np.isfinite(nearest)]
    if rule == "otsu":
        raw = otsu_threshold(values) * scale
    elif rule == "percentile":
        raw = float(np.percentile(values, percentile)) * scale
    else:
        raise ValueError(f"unknown threshold rule {rule!r}")
    cap = float(np.quantile(values, max_fraction))
    threshold = min(raw, cap)
    return {"rule": rule, "threshold": threshold, "uncapped": raw, "cap": cap, "max_fraction": max_fraction,
            "scale": scale, "percentile": percentile if rule == "percentile" else None,
            "nearest_quantiles": {str(q): float(np.quantile(values, q)) for q in (0.01, 0.05, 0.1, 0.25, 0.5)},
            "fraction_of_rows_under": float(np.mean(values < threshold))}


def find_duplicates(embeddings: np.ndarray, rows: np.ndarray, sizes_wh: np.ndarray, threshold: float,
                    method: str = "clusters", assignments: np.ndarray | None = None,
                    neighbours: np.ndarray | None = None, keep_rule: str = "largest_resolution",
                    ivf_lists: int = 1024, ivf_probes: int = 8, batch_size: int = 16384) -> dict:
    """Pairs, groups and the kept/removed rows among ``rows`` (numpy in, numpy out).

    Returns ``pairs`` ``(P, 3)`` (i, j, distance), ``groups`` (list of row arrays), ``kept`` (one row per
    group), ``removed`` (sorted rows), ``retained`` (sorted ``rows`` minus ``removed``) and ``nearest`` (each row's
    nearest-neighbour distance, aligned with ``rows``).
    """
    rows = np.sort(np.asarray(rows, dtype=np.int64))
    if method == "clusters":
        if assignments is None or neighbours is None:
            raise ValueError("method 'clusters' needs assignments and neighbours")
        pairs, nearest = pairs_within_clusters(embeddings, rows, assignments, neighbours, threshold)
    elif method == "ivf":
        pairs, nearest = pairs_ivf(embeddings, rows, threshold, ivf_lists, ivf_probes, batch_size)
    elif method == "exact":
        pairs, nearest = pairs_exact(embeddings, rows, threshold, batch_size)
    else:
        raise ValueError(f"unknown dedup method {method!r}")
    groups = group_pairs(pairs)
    kept = np.array([choose_kept(g, sizes_wh, keep_rule) for g in groups], np.int64)
    removed = np.sort(np.concatenate([g[g != k] for g, k in zip(groups, kept)])) if groups else np.zeros(0, np.int64)
    retained = np.setdiff1d(rows, removed)
    return {"pairs": pairs, "groups": groups, "kept": kept, "removed": removed, "retained": retained,
            "nearest": nearest}


def write_pairs(path: str | os.PathLike, pairs: np.ndarray) -> Path:
    from amateur_drawings.util.fileio import atomic_path

    with atomic_path(path) as tmp:
        np.save(tmp, pairs)
    return Path(path)


# --- near-duplicates by joined signals (file hash, perceptual hashes, verified local features, embeddings) -------
#: The pair features a rule clause can bound: ``same_file`` (1 when the bytes are identical), ``phash`` and
#: ``ink_phash`` (rotation- and crop-tolerant Hamming distances of 64-bit hashes, :mod:`filtering.signals`),
#: ``matches`` (ORB matches agreeing with one homography), ``embedding`` (the box crops' Euclidean embedding
#: distance divided by this run's Otsu split of nearest-neighbour distances, so that it is in the same units for
#: every trained embedding; inf where there is no embedding), ``whole_embedding`` (the same for the embeddings of
#: the whole images, :attr:`filtering.config.ExtractConfig.whole_image`).
PAIR_FEATURES = ("same_file", "phash", "ink_phash", "matches", "embedding", "whole_embedding")


def candidate_search_plan(num_rows: int, method: str, from_rows: int,
                          lists: int | None = None, probes: int = 256, seed: int = 0, pca_dims: int = 128,
                          train_per_list: int = 64, iterations: int = 10, auto: str = "ivf", m: int = 32,
                          ef_search: int = 128, ef_construction: int = 64, rerank: int = 8) -> dict:
    """The index parameters :func:`candidate_pairs` uses for ``num_rows`` rows (recorded in the run), by
    :class:`filtering.config.CandidateSearchConfig`: ``{"method": "exact"}`` (``method`` exact, or auto below
    ``from_rows``); ``ivf`` with its ``lists`` (default ``4 * sqrt(N)``, at most ``N / 39``), ``probes``, ``seed``,
    the PCA the embeddings are searched in (``pca_dims``, 0: none; hashes are searched as they are) and the
    quantizer's training (``train_per_list`` points a list, ``iterations`` of k-means): see :func:`ivf_index`; or
    ``hnsw`` (faiss's HNSW graph, ``m`` links a node, ``ef_search`` / ``ef_construction`` candidates a search / an
    insertion, the embeddings in the same PCA): see :func:`hnsw_index`. ``method`` auto past ``from_rows`` is
    ``auto``. ``rerank`` (with a PCA): an embedding query takes ``rerank`` times as many nearest by the index and keeps
    the nearest of them by the full vectors (:func:`search_index`): the PCA alone found 0.71 and 0.78 of the exact
    search's true pairs by box-crop and whole-image embedding at 30,000 rows, whatever the probes."""
    if method == "exact" or (method == "auto" and num_rows < from_rows):
        return {"method": "exact", "rows": int(num_rows), "ivf_from_rows": int(from_rows)}
    if method == "auto":
        method = auto
    if method == "hnsw":
        return {"method": "hnsw", "rows": int(num_rows), "ivf_from_rows": int(from_rows), "m": int(m),
                "ef_search": int(ef_search), "ef_construction": int(ef_construction), "pca_dims": int(pca_dims),
                "seed": int(seed), "pca_train_points": PCA_TRAIN_POINTS, "rerank": int(rerank)}
    if method != "ivf":
        raise ValueError(f"unknown candidate search {method!r}")
    # 4 sqrt(N) lists, at least 39 points each (fewer and faiss's k-means warns)
    lists = lists or max(1, min(int(round(4 * np.sqrt(num_rows))), num_rows // 39))
    return {"method": "ivf", "rows": int(num_rows), "ivf_from_rows": int(from_rows), "lists": int(lists),
            "probes": int(min(probes, lists)), "seed": int(seed), "pca_dims": int(pca_dims),
            "train_per_list": int(train_per_list), "train_points_max": int(train_per_list * lists),
            "kmeans_iterations": int(iterations), "rerank": int(rerank)}


#: The rows a PCA in front of an HNSW graph is trained on (drawn with the plan's seed).
PCA_TRAIN_POINTS = 16384


def hnsw_index(points: np.ndarray, m: int, ef_search: int, ef_construction: int, pca_dims: int | None = None,
               seed: int = 0) -> faiss.Index:
    """An empty L2 HNSW graph (``IndexHNSWFlat``, ``m`` links a node); with ``pca_dims`` below the points'
    dimension the vectors first go through a PCA trained on :data:`PCA_TRAIN_POINTS` of them."""
    dim = points.shape[1]
    reduced = pca_dims if pca_dims and pca_dims < dim else None
    graph = faiss.IndexHNSWFlat(reduced or dim, m)
    graph.hnsw.efConstruction = ef_construction
    graph.hnsw.efSearch = ef_search
    if not reduced:
        return graph
    index = faiss.IndexPreTransform(faiss.PCAMatrix(dim, reduced), graph)
    sample = _ivf_sample(len(points), 1, seed, PCA_TRAIN_POINTS)
    index.train(np.ascontiguousarray(points[sample], dtype=np.float32))
    return index


def binary_hnsw_index(codes: np.ndarray, m: int, ef_search: int, ef_construction: int) -> faiss.Index:
    """The same graph for ``(N, bytes)`` uint8 codes (Hamming distance, ``IndexBinaryHNSW``)."""
    index = faiss.IndexBinaryHNSW(codes.shape[1] * 8, m)
    index.hnsw.efConstruction = ef_construction
    index.hnsw.efSearch = ef_search
    return index


def build_index(base: np.ndarray, plan: dict, binary: bool, batch_size: int = 16384):
    """A faiss index holding ``base`` (uint8 codes for Hamming distance when ``binary``, else float32 vectors for
    L2), flat or IVF by ``plan`` (:func:`candidate_search_plan`), added ``batch_size`` rows at a time (``base`` may
    be memory-mapped or a :class:`RowsView`)."""
    if plan["method"] == "ivf":
        if binary:
            index = binary_ivf_index(base, plan["lists"], plan["probes"], plan["seed"], plan["train_per_list"],
                                     plan["kmeans_iterations"])
        else:
            index = ivf_index(base, plan["lists"], plan["probes"], plan["seed"], plan["pca_dims"],
                              plan["train_per_list"], plan["kmeans_iterations"])
    elif plan["method"] == "hnsw":
        index = binary_hnsw_index(base, plan["m"], plan["ef_search"], plan["ef_construction"]) if binary else \
            hnsw_index(base, plan["m"], plan["ef_search"], plan["ef_construction"], plan["pca_dims"], plan["seed"])
    else:
        index = faiss.IndexBinaryFlat(base.shape[1] * 8) if binary else faiss.IndexFlatL2(base.shape[1])
    for start in range(0, len(base), batch_size):
        index.add(_cast(base[start:start + batch_size], binary))
    return index


def _cast(array: np.ndarray, binary: bool) -> np.ndarray:
    return np.ascontiguousarray(array) if binary else np.ascontiguousarray(array, dtype=np.float32)


def search_index(index, queries: np.ndarray, k: int, binary: bool, batch_size: int = 16384,
                 base: np.ndarray | None = None, rerank: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, k)`` distances and int64 ids of each query's ``k`` nearest in ``index`` (-1 where fewer), the queries
    read ``batch_size`` at a time. With ``base`` (the vectors the index was built on, full size; may be memory-mapped
    or a :class:`RowsView`) and ``rerank`` > 1: each query's ``rerank * k`` nearest by the index (which may search a
    PCA of them) are re-ranked by their squared L2 distance to ``base``'s rows, and the ``k`` nearest kept, 1,024
    queries at a time (their candidates' rows read then: 8 KB a 2048-d row)."""
    if base is not None and rerank > 1 and not binary:
        found = [_reranked(index, base, _cast(queries[start:start + 1024], False), k, rerank)
                 for start in range(0, len(queries), 1024)]
    else:
        found = [index.search(_cast(queries[start:start + batch_size], binary), k)
                 for start in range(0, len(queries), batch_size)]
    if not found:
        return np.zeros((0, k), np.float32), np.zeros((0, k), np.int64)
    return (np.concatenate([d for d, _ in found]).astype(np.float32),
            np.concatenate([i for _, i in found]).astype(np.int64))


def _reranked(index, base: np.ndarray, queries: np.ndarray, k: int, rerank: int) -> tuple[np.ndarray, np.ndarray]:
    _, ids = index.search(queries, k * rerank)
    wanted = np.unique(ids[ids >= 0])
    vectors = np.asarray(base[wanted], np.float32) if len(wanted) else np.zeros((0, queries.shape[1]), np.float32)
    where = np.searchsorted(wanted, np.maximum(ids, 0))
    distances = np.empty(ids.shape, np.float32)
    for column in range(ids.shape[1]):
        distances[:, column] = ((vectors[where[:, column]] - queries) ** 2).sum(axis=1) if len(wanted) else np.inf
    distances[ids < 0] = np.inf
    order = np.lexsort((ids, distances), axis=1)[:, :k]  # nearest first, the lower id on a tie
    ids, distances = np.take_along_axis(ids, order, 1), np.take_along_axis(distances, order, 1)
    ids[~np.isfinite(distances)] = -1
    return distances, ids


def nearest(base: np.ndarray, queries: np.ndarray, k: int, plan: dict, binary: bool,
            batch_size: int = 16384) -> tuple[np.ndarray, np.ndarray]:
    """``(Q, k)`` distances (Hamming, or squared L2 as faiss gives them) and int64 positions in ``base`` of each
    query's ``k`` nearest (-1 where fewer), by Hamming distance (``binary``: uint8 codes) or L2; flat or IVF by
    ``plan``. Base and queries are read ``batch_size`` rows at a time (they may be memory-mapped)."""
    return search_index(build_index(base, plan, binary, batch_size), queries, k, binary, batch_size, base,
                        plan.get("rerank", 0) if plan.get("pca_dims") else 0)


class RowsView:
    """``array[rows]`` without the copy: ``len``, ``shape`` and indexing (a slice or row positions) read just the rows
    asked for from ``array`` (which may be memory-mapped)."""

    def __init__(self, array: np.ndarray, rows: np.ndarray):
        self.array, self.rows = array, np.asarray(rows, np.int64)
        self.shape = (len(self.rows), *array.shape[1:])
        self.dtype = array.dtype

    def __len__(self) -> int:
        return len(self.rows)

    def __getitem__(self, index) -> np.ndarray:
        return np.asarray(self.array[self.rows[index]])


def rows_of(array: np.ndarray, rows: np.ndarray):
    """``array[rows]`` as a :class:`RowsView` (nothing read yet), or ``array`` itself when ``rows`` is every row in
    order (a memory-mapped array stays on disk)."""
    if len(rows) == len(array) and np.array_equal(rows, np.arange(len(array))):
        return array
    return RowsView(array, rows)


def candidate_pairs(signals: dict[str, np.ndarray], sha256: list[str | None], rows: np.ndarray, neighbours: int,
                    embeddings: np.ndarray | None = None, whole_embeddings: np.ndarray | None = None,
                    plan: dict | None = None, embedding_ids: list[np.ndarray] | None = None,
                    chunk_rows: int = 16384) -> np.ndarray:
    """``(P, 2)`` int64 row pairs (``i < j``) worth verifying among ``rows``: identical files, and each row's
    ``neighbours`` nearest by tolerant pHash, by tolerant ink pHash (faiss binary indexes, queried with each
    image's hash and its rotated, cropped and right-angle variants) and, when given, by box-crop and by whole-image
    embedding (L2 indexes; ``embedding_ids``: those searches' ``(len(rows), >= neighbours + 1)`` positions in
    ``rows`` when already made); the indexes flat (exact) or IVF by ``plan`` (:func:`candidate_search_plan`;
    default exact). Queries run ``chunk_rows`` rows at a time and the pairs are kept as one int64 key each: memory
    is the indexes, one chunk's neighbours and 8 bytes a pair, whatever the rows."""
    rows = np.sort(np.asarray(rows, np.int64))
    plan = plan or {"method": "exact"}
    width = int(rows.max()) + 1 if len(rows) else 1
    merged, pending = np.zeros(0, np.int64), []

    def keep(first: np.ndarray, second: np.ndarray) -> None:
        nonlocal merged, pending
        low, high = np.minimum(first, second), np.maximum(first, second)
        pending.append(np.unique((low * width + high)[low != high]))
        if sum(len(p) for p in pending) > max(len(merged), 1 << 16):
            merged, pending = np.unique(np.concatenate([merged, *pending])), []

    by_hash: dict[str, list[int]] = {}
    for row in rows:
        if sha256[row] is not None:
            by_hash.setdefault(sha256[row], []).append(int(row))
    for members in by_hash.values():
        members = np.array(members)
        if len(members) > 1:
            i, j = np.triu_indices(len(members), 1)
            keep(members[i], members[j])
    k = min(neighbours + 1, len(rows))
    for base, variants in (("phash", "phash_variants"), ("ink_phash", "ink_variants")):
        index = build_index(rows_of(signals[base], rows), plan, binary=True)
        for start in range(0, len(rows), chunk_rows):
            chunk = rows[start:start + chunk_rows]
            queries = np.concatenate([np.asarray(signals[base][chunk])[:, None], np.asarray(signals[variants][chunk])],
                                     axis=1)
            per_query = queries.shape[1]
            _, ids = search_index(index, queries.reshape(-1, queries.shape[2]), k, binary=True)
            ids = ids.reshape(len(chunk), per_query, k)
            found = ids >= 0
            owner = np.broadcast_to(chunk[:, None, None], ids.shape)
            keep(owner[found], rows[ids[found]])
        del index
    spaces = [e for e in (embeddings, whole_embeddings) if e is not None]
    for number, space in enumerate(spaces):
        if embedding_ids is not None:
            ids = embedding_ids[number][:, :k]
        else:
            points = rows_of(space, rows)
            _, ids = search_index(build_index(points, plan, binary=False), points, k, binary=False, base=points,
                                  rerank=plan.get("rerank", 0) if plan.get("pca_dims") else 0)
        found = ids >= 0
        keep(np.broadcast_to(rows[:, None], ids.shape)[found], rows[ids[found]])
    keys = np.unique(np.concatenate([merged, *pending]))
    return np.stack([keys // width, keys % width], axis=1)


def pair_features(signals: dict[str, np.ndarray], sha256: list[str | None], pairs: np.ndarray,
                  embeddings: np.ndarray | None = None, embedding_scale: float | None = None,
                  whole_embeddings: np.ndarray | None = None,
                  whole_scale: float | None = None, chunk_pairs: int = 4096) -> dict[str, np.ndarray]:
    """:data:`PAIR_FEATURES` of each row pair (arrays aligned with ``pairs``), ``chunk_pairs`` pairs at a time:
    besides the result (24 bytes a pair), memory holds one chunk's hashes and embedding rows (the signals and
    embeddings may be memory-mapped)."""
    from filtering.signals import tolerant_distance

    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    features = {name: np.full(len(pairs), np.inf, np.float32) for name in PAIR_FEATURES}
    spaces = (("embedding", embeddings, embedding_scale), ("whole_embedding", whole_embeddings, whole_scale))
    for start in range(0, len(pairs), chunk_pairs):
        part = slice(start, start + chunk_pairs)
        first, second = pairs[part, 0], pairs[part, 1]
        features["same_file"][part] = [sha256[i] is not None and sha256[i] == sha256[j] for i, j in pairs[part]]
        for name in ("phash", "ink_phash"):
            features[name][part] = tolerant_distance(signals, first, second, name)
        features["matches"][part] = _verified_matches_of(signals, pairs[part])
        for name, space, scale in spaces:
            if space is not None and scale:
                distance = np.linalg.norm(np.asarray(space[first]) - np.asarray(space[second]), axis=1)
                features[name][part] = distance / scale
    return features


def _verified_matches_of(signals: dict[str, np.ndarray], pairs: np.ndarray, rows_at_once: int = 2048) -> list[int]:
    """:func:`filtering.signals.verified_matches` of each row pair, the key points of at most ``rows_at_once`` rows
    read at a time (12 KB a row) rather than row by row from the memory map."""
    from filtering.signals import homography_of, ransac_seed

    counts = []
    for start in range(0, len(pairs), rows_at_once // 2):
        part = pairs[start:start + rows_at_once // 2]
        rows = np.unique(part)
        count = np.asarray(signals["orb_count"][rows])
        points, descriptors = np.asarray(signals["orb_points"][rows]), np.asarray(signals["orb_descriptors"][rows])
        for i, j in zip(np.searchsorted(rows, part[:, 0]), np.searchsorted(rows, part[:, 1])):
            count_a, count_b = int(count[i]), int(count[j])
            if count_a < 8 or count_b < 8:
                counts.append(0)
                continue
            counts.append(homography_of(points[i, :count_a], descriptors[i, :count_a], points[j, :count_b],
                                        descriptors[j, :count_b], ransac_seed(rows[i], rows[j]))[0])
    return counts


def rule_matches(rule: list[dict[str, float]], features: dict[str, np.ndarray]) -> np.ndarray:
    """Which pairs the rule calls duplicates: a rule is a list of clauses (OR); a clause maps ``FEATURE_max`` or
    ``FEATURE_min`` (:data:`PAIR_FEATURES`) to a bound (AND)."""
    count = len(next(iter(features.values()))) if features else 0
    decided = np.zeros(count, bool)
    for clause in rule:
        hit = np.ones(count, bool)
        for key, bound in clause.items():
            name, _, side = key.rpartition("_")
            if name not in PAIR_FEATURES or side not in ("max", "min"):
                raise ValueError(f"rule clause key {key!r}: expected FEATURE_max or FEATURE_min with FEATURE one of "
                                 f"{PAIR_FEATURES}")
            if name not in features:
                raise ValueError(f"rule clause key {key!r}: the pairs have no {name!r} feature")
            hit &= features[name] <= bound if side == "max" else features[name] >= bound
        decided |= hit
    return decided


#: The clause shapes the calibration searches, with the bounds it tries for each feature.
CLAUSE_GRID: tuple[dict[str, tuple[float, ...]], ...] = (
    {"same_file_min": (1.0,)},
    {"matches_min": (12, 15, 20, 25, 30, 40, 50, 60, 80)},
    {"ink_phash_max": (2, 4, 6, 8)},
    {"matches_min": (6, 8, 10, 12, 15, 20), "ink_phash_max": (8, 10, 12, 14, 16, 20)},
    {"matches_min": (6, 8, 10, 12, 15, 20), "phash_max": (8, 10, 12, 14, 16, 20)},
    {"matches_min": (6, 8, 10, 12, 15), "embedding_max": (0.5, 0.75, 1.0, 1.25)},
    {"embedding_max": (0.25, 0.5, 0.75), "ink_phash_max": (8, 12, 16)},
    {"whole_embedding_max": (0.1, 0.2, 0.3, 0.5)},
    {"matches_min": (6, 8, 10, 12, 15), "whole_embedding_max": (0.5, 0.75, 1.0, 1.25)},
    {"whole_embedding_max": (0.25, 0.5, 0.75, 1.0), "phash_max": (8, 12, 16)},
    {"whole_embedding_max": (0.25, 0.5, 0.75, 1.0), "ink_phash_max": (8, 12, 16)},
)


def calibrate_rule(features: dict[str, np.ndarray], is_duplicate: np.ndarray, target_precision: float = 0.98,
                   grid: tuple[dict[str, tuple[float, ...]], ...] = CLAUSE_GRID) -> dict:
    """A rule (list of clauses) from labelled candidate pairs: clauses are added greedily, each the grid clause
    that adds the most true pairs while the rule's precision on these pairs stays >= ``target_precision``.
    Returns ``rule`` and its precision/recall on the pairs (recall of the candidate pairs given)."""
    import itertools

    is_duplicate = np.asarray(is_duplicate, bool)
    options = []
    for shape in grid:
        keys = list(shape)
        if any(k.rpartition("_")[0] not in features for k in keys):
            continue  # a feature these pairs do not have (e.g. no whole-image embedding)
        for bounds in itertools.product(*(shape[k] for k in keys)):
            clause = dict(zip(keys, (float(b) for b in bounds)))
            options.append((clause, rule_matches([clause], features)))
    rule: list[dict[str, float]] = []
    decided = np.zeros(len(is_duplicate), bool)
    while True:
        best = None
        for clause, hit in options:
            union = decided | hit
            true_positive = int((union & is_duplicate).sum())
            precision = true_positive / max(1, int(union.sum()))
            gain = true_positive - int((decided & is_duplicate).sum())
            if gain > 0 and precision >= target_precision and (best is None or gain > best[0]):
                best = (gain, clause, union)
        if best is None:
            break
        rule.append(best[1])
        decided = best[2]
    true_positive = int((decided & is_duplicate).sum())
    return {"rule": rule, "target_precision": target_precision, "pairs": int(len(is_duplicate)),
            "duplicate_pairs": int(is_duplicate.sum()), "precision": true_positive / max(1, int(decided.sum())),
            "recall_of_candidates": true_positive / max(1, int(is_duplicate.sum()))}
