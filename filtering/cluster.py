"""k-means over the embeddings (paper: k = 100), with faiss's hidden defaults made explicit.

faiss's ``Kmeans`` silently trains on a random ``k * max_points_per_centroid`` points when given more. Here the
training subsample is drawn by us (``seed``), its size recorded, and faiss is told not to subsample again. Every
point is then assigned in batches (``assign_batch_size``) with its Euclidean distance to the centroid.

Outputs in ``out_dir``: ``centroids.npy`` ``(k, D)``, ``assignments.npy`` ``(N,)`` int64, ``distances.npy``
``(N,)`` float32 (Euclidean, not squared), ``neighbours.npy`` ``(k, m)`` (each cluster's nearest other clusters
by centroid) and ``clustering.json`` whose ``clustering_id`` every decision file must carry.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import faiss
import numpy as np

from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import atomic_path, atomic_write_json
from filtering.config import ClusterConfig, read_stage_record

logger = logging.getLogger(__name__)

CLUSTERING_FILE = "clustering.json"


def train_kmeans(embeddings: np.ndarray, num_clusters: int, iterations: int = 20, max_points_per_centroid: int = 256,
                 seed: int = 0, redo: int = 1) -> tuple[np.ndarray, dict]:
    """``(k, D)`` float32 centroids and facts about the fit (``train_points``, ``objective``).

    Trains on ``min(N, num_clusters * max_points_per_centroid)`` points drawn with ``seed``.
    """
    count, dim = embeddings.shape
    if count < num_clusters:
        raise ValueError(f"k-means: {count} points cannot make {num_clusters} clusters")
    sample_size = min(count, num_clusters * max_points_per_centroid)
    rng = np.random.default_rng(seed)
    # Only the sample is read (``embeddings`` may be memory-mapped).
    sample = embeddings if sample_size == count else embeddings[np.sort(rng.choice(count, sample_size, False))]
    sample = np.ascontiguousarray(sample, dtype=np.float32)
    kmeans = faiss.Kmeans(dim, num_clusters, niter=iterations, nredo=redo, seed=seed, verbose=False,
                          # We already subsampled: stop faiss from doing it again (and from warning about it).
                          max_points_per_centroid=-(-sample_size // num_clusters) + 1, min_points_per_centroid=1)
    kmeans.train(sample)
    objective = float(kmeans.obj[-1]) if len(kmeans.obj) else float("nan")
    return kmeans.centroids.copy(), {"train_points": int(sample_size), "objective": objective}


def assign(embeddings: np.ndarray, centroids: np.ndarray, batch_size: int = 65536) -> tuple[np.ndarray, np.ndarray]:
    """Nearest centroid of every point, in batches: ``(N,)`` int64 cluster and ``(N,)`` float32 Euclidean
    distance (faiss returns squared L2; the square root is taken here)."""
    index = faiss.IndexFlatL2(centroids.shape[1])
    index.add(np.ascontiguousarray(centroids, dtype=np.float32))
    labels = np.empty(len(embeddings), np.int64)
    distances = np.empty(len(embeddings), np.float32)
    for start in range(0, len(embeddings), batch_size):
        chunk = np.ascontiguousarray(embeddings[start:start + batch_size], dtype=np.float32)
        squared, nearest = index.search(chunk, 1)
        labels[start:start + len(chunk)] = nearest[:, 0]
        distances[start:start + len(chunk)] = np.sqrt(np.maximum(squared[:, 0], 0))
    return labels, distances


def neighbour_clusters(centroids: np.ndarray, count: int) -> np.ndarray:
    """``(k, min(count, k - 1))`` int64: each cluster's nearest other clusters by centroid distance."""
    count = min(count, len(centroids) - 1)
    if count <= 0:
        return np.zeros((len(centroids), 0), np.int64)
    index = faiss.IndexFlatL2(centroids.shape[1])
    index.add(np.ascontiguousarray(centroids, dtype=np.float32))
    _, nearest = index.search(np.ascontiguousarray(centroids, dtype=np.float32), count + 1)
    out = np.empty((len(centroids), count), np.int64)
    for cluster, row in enumerate(nearest):
        out[cluster] = [c for c in row if c != cluster][:count]
    return out


def members_by_cluster(assignments: np.ndarray, num_clusters: int) -> list[np.ndarray]:
    """Each cluster's rows (ascending), from one sort of the assignments (not a pass over them per cluster)."""
    assignments = np.asarray(assignments)
    order = np.argsort(assignments, kind="stable")
    bounds = np.searchsorted(assignments[order], np.arange(num_clusters + 1))
    return [order[bounds[c]:bounds[c + 1]] for c in range(num_clusters)]


def gallery_members(assignments: np.ndarray, distances: np.ndarray, cluster: int, nearest: int, median: int,
                    farthest: int, rows: np.ndarray | None = None) -> dict[str, list[int]]:
    """Rows shown for ``cluster``: the ``nearest`` to its centroid, ``median`` around the median distance and the
    ``farthest`` (disjoint, each sorted by distance). ``rows``: the cluster's rows when known
    (:func:`members_by_cluster`), else found in ``assignments``."""
    rows = np.flatnonzero(assignments == cluster) if rows is None else np.sort(np.asarray(rows, np.int64))
    rows = rows[np.argsort(distances[rows], kind="stable")]
    near = rows[:nearest]
    far = rows[len(near):][-farthest:] if farthest else rows[:0]
    middle_pool = rows[len(near):len(rows) - len(far)]
    mid_start = max(0, len(middle_pool) // 2 - median // 2)
    middle = middle_pool[mid_start:mid_start + median]
    return {"nearest": near.tolist(), "median": middle.tolist(), "farthest": far.tolist()}


def split_cells(points, cell_rows: int, branching: int = 16, points_per_part: int = 64, iterations: int = 10,
                seed: int = 0, batch_size: int = 8192) -> list[np.ndarray]:
    """The rows of ``points`` (an array, a memory map or :class:`filtering.ood.ImageFeatures`) split into cells of
    at most ``cell_rows`` rows by a k-means tree: a node of more rows is split into ``min(branching,
    ceil(rows / cell_rows))`` parts by k-means trained on ``points_per_part`` of its rows a part, every row of it
    assigned to its nearest part, ``batch_size`` at a time; the parts are split in turn. Cells in depth-first
    order, each an ascending row array. A node no split separates (identical points) stays one cell."""
    rng = np.random.default_rng(seed)
    cells: list[np.ndarray] = []
    stack = [np.arange(len(points))]
    while stack:
        node = stack.pop()
        if len(node) <= cell_rows:
            cells.append(node)
            continue
        parts = min(branching, -(-len(node) // cell_rows))
        size = min(len(node), parts * points_per_part)
        sample = node if size == len(node) else np.sort(rng.choice(node, size, replace=False))
        centroids, _ = train_kmeans(np.ascontiguousarray(points[sample], np.float32), parts, iterations,
                                    points_per_part, seed)
        labels = np.concatenate([assign(points[node[start:start + batch_size]], centroids, batch_size)[0]
                                 for start in range(0, len(node), batch_size)])
        children = [node[labels == part] for part in range(parts)]
        if max(len(child) for child in children) == len(node):
            cells.append(node)
            continue
        stack.extend(child for child in reversed(children) if len(child))
    return cells


def cluster_in_cells(points, config: ClusterConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """k-means with ``k`` growing with the rows (``images_per_cluster``) at a cost per row and a memory that do not:
    the rows split into cells of at most ``cell_rows`` (:func:`split_cells`), each cell clustered on its own into
    ``round(rows / images_per_cluster)`` clusters (its rows alone in memory), the clusters numbered cell after cell.
    A flat k-means of ``N / images_per_cluster`` clusters costs ``N^2 / images_per_cluster`` distance evaluations
    a pass; this costs ``N * cell_rows / images_per_cluster`` plus the tree's ``N * branching`` a level. Returns
    centroids, assignments, distances (to the row's own centroid) and the facts of the fit."""
    cells = split_cells(points, config.cell_rows, config.cell_branching, config.cell_points_per_part,
                        config.iterations, config.seed, config.assign_batch_size)
    labels = np.empty(len(points), np.int64)
    distances = np.empty(len(points), np.float32)
    centroids, train_points, objective = [], 0, 0.0
    for cell in cells:
        cell_points = np.ascontiguousarray(points[cell], np.float32)
        count = min(len(cell), max(1, int(round(len(cell) / config.images_per_cluster))))
        cell_centroids, fit = train_kmeans(cell_points, count, config.iterations, config.max_points_per_centroid,
                                           config.seed, config.redo)
        cell_labels, cell_distances = assign(cell_points, cell_centroids, config.assign_batch_size)
        labels[cell] = cell_labels + sum(len(c) for c in centroids)
        distances[cell] = cell_distances
        centroids.append(cell_centroids)
        train_points += fit["train_points"]
        objective += fit["objective"] if np.isfinite(fit["objective"]) else 0.0
    sizes = [len(cell) for cell in cells]
    return np.concatenate(centroids), labels, distances, {
        "train_points": int(train_points), "objective": float(objective),
        "cells": {"count": len(cells), "cell_rows": config.cell_rows, "branching": config.cell_branching,
                  "smallest": int(min(sizes)), "largest": int(max(sizes))}}


def cluster_embeddings(embeddings: np.ndarray, embedding_manifest: dict, out_dir: str | os.PathLike,
                       config: ClusterConfig = ClusterConfig()) -> dict:
    """Fit, assign and write the clustering of ``embeddings``; returns the ``clustering.json`` record.

    A folder that already holds the same clustering (same embeddings, same config) is reused as it is.
    """
    out_dir = Path(out_dir)
    settings = config.model_dump(mode="json")
    key = {"embedding_id": embedding_manifest["embedding_id"], "config": settings}
    existing = load_clustering(out_dir, required=False)
    if existing is not None:
        if {"embedding_id": existing["embedding_id"], "config": existing["config"]} == key:
            return existing
        raise ConfigError(f"{out_dir / CLUSTERING_FILE}: holds a clustering of other embeddings or settings; "
                          f"use a new output folder")
    if config.threads:
        faiss.omp_set_num_threads(config.threads)
    wanted = config.num_clusters if config.images_per_cluster is None else \
        max(1, int(round(len(embeddings) / config.images_per_cluster)))
    num_clusters = min(wanted, len(embeddings))
    if num_clusters < wanted:
        logger.warning("only %d points: using k = %d instead of %d", len(embeddings), num_clusters, wanted)
    if config.images_per_cluster is not None and config.cell_rows is not None and len(embeddings) > config.cell_rows:
        centroids, labels, distances, fit = cluster_in_cells(embeddings, config)
        num_clusters = len(centroids)
    else:
        centroids, fit = train_kmeans(embeddings, num_clusters, config.iterations, config.max_points_per_centroid,
                                      config.seed, config.redo)
        labels, distances = assign(embeddings, centroids, config.assign_batch_size)
    neighbours = neighbour_clusters(centroids, config.neighbour_clusters)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, array in (("centroids", centroids), ("assignments", labels), ("distances", distances),
                        ("neighbours", neighbours)):
        with atomic_path(out_dir / f"{name}.npy") as tmp:
            np.save(tmp, array)
    digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode())
    digest.update(centroids.tobytes())
    digest.update(labels.tobytes())
    sizes = np.bincount(labels, minlength=num_clusters)
    record = {"clustering_id": digest.hexdigest()[:16], **key, "num_clusters": int(num_clusters),
              "num_points": int(len(embeddings)), **fit, "l2_normalized": embedding_manifest["l2_normalized"],
              "cluster_sizes": sizes.tolist()}
    atomic_write_json(out_dir / CLUSTERING_FILE, record, indent=1)
    return record


def load_clustering(out_dir: str | os.PathLike, required: bool = True) -> dict | None:
    """The ``clustering.json`` record (arrays: :func:`load_cluster_arrays`); None when absent and not
    ``required``."""
    return read_stage_record(Path(out_dir) / CLUSTERING_FILE,
                             "no clustering here; run `amateur-drawings filter cluster` first", required)


def load_cluster_arrays(out_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """``centroids`` ``(k, D)``, ``assignments`` ``(N,)``, ``distances`` ``(N,)`` and ``neighbours`` ``(k, m)``."""
    out_dir = Path(out_dir)
    return {name: np.load(out_dir / f"{name}.npy") for name in ("centroids", "assignments", "distances",
                                                               "neighbours")}
