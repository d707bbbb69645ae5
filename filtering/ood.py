"""Out-of-domain scores per image, learnt from the clusters a reviewer marked (paper: clusters discarded by eye).

A cluster decision labels every member at once, which is wrong for the members unlike their cluster: a drawing
in a cluster of photos, a photo in a cluster of drawings. A small classifier (logistic regression on the
whole-image statistics of :mod:`filtering.signals` and the box-crop embedding) is trained on the members of the
decided clusters with the cluster's decision as label, and scores each image *out of fold*: the clusters are
split into ``folds`` groups and an image is scored by the model trained without its own cluster, so a score
says how much an image looks like the clusters that were kept, not which cluster it sits in.

The images whose score contradicts their cluster's decision (likely drawings in discarded clusters, likely strays
in kept ones), and every member of the clusters the reviewer marked ``mixed``, go on a second page
(``cluster/images.html``) where the reviewer decides image by image; those decisions override the cluster's.
"""

from __future__ import annotations

import logging

import numpy as np

logger = logging.getLogger(__name__)


#: Rows a feature block is made of at a time (:class:`ImageFeatures`): memory for features is this many rows
#: of ``F`` float64 values (about 17 MB at the stream configs' 2,080 features), whatever the number of rows.
FEATURE_CHUNK_ROWS = 1024
#: At most this many labelled rows train each fold's classifier (:func:`out_of_fold_scores`; drawn with its
#: ``seed``): its memory (rows x features x 8 bytes, 166 MB at 2,080 features) and its time stay bounded at any N;
#: below it every labelled row trains, as before.
MAX_TRAIN_ROWS = 10_000


def _column_moments(array: np.ndarray, chunk_rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per column: the count of non-NaN values, their mean and their (population) variance, read ``chunk_rows``
    rows at a time (Chan's pairwise combination of the chunks' moments, float64)."""
    count = mean = m2 = None
    for start in range(0, len(array), chunk_rows):
        chunk = np.asarray(array[start:start + chunk_rows], np.float64)
        n = np.sum(~np.isnan(chunk), axis=0).astype(np.float64)
        with np.errstate(invalid="ignore", divide="ignore"):
            mu = np.where(n > 0, np.nansum(chunk, axis=0) / np.maximum(n, 1), 0.0)
        q = np.nansum((chunk - mu) ** 2, axis=0)
        if count is None:
            count, mean, m2 = n, mu, q
            continue
        total = count + n
        delta = mu - mean
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(total > 0, mean + delta * n / np.maximum(total, 1), 0.0)
            m2 = m2 + q + delta ** 2 * count * n / np.maximum(total, 1)
        count = total
    with np.errstate(invalid="ignore", divide="ignore"):
        variance = np.where(count > 0, m2 / np.maximum(count, 1), np.nan)
    mean = np.where(count > 0, mean, np.nan)
    return count, mean, variance


class ImageFeatures:
    """The ``(N, F)`` float32 classifier and clustering features of :func:`image_features`, made on demand: the
    column statistics are gathered in one pass over the rows (``chunk_rows`` at a time), then ``features[rows]``
    (an index, slice or row array) computes just those rows from the (memory-mapped) statistics and embeddings.
    Memory is a chunk, not the rows: the features of all rows are never held at once."""

    def __init__(self, statistics: np.ndarray, embeddings: np.ndarray | None, embedding_weight: float = 1.0,
                 chunk_rows: int = FEATURE_CHUNK_ROWS):
        self.statistics = statistics
        self.embeddings = embeddings if embeddings is not None and embedding_weight > 0 else None
        self.weight = embedding_weight
        self.chunk_rows = chunk_rows
        _, self.mean, variance = _column_moments(statistics, chunk_rows)
        std = np.sqrt(variance)
        self.std = np.where(std > 1e-9, std, 1.0)
        dim = statistics.shape[1]
        if self.embeddings is not None:
            _, self.embedding_mean, embedding_variance = _column_moments(self.embeddings, chunk_rows)
            # the centred block's overall standard deviation: its columns have mean 0, so it is the root of the
            # columns' mean variance
            spread = float(np.sqrt(np.mean(embedding_variance)))
            self.embedding_scale = np.sqrt(dim / max(1, self.embeddings.shape[1])) / max(1e-9, spread) * \
                embedding_weight
            dim += self.embeddings.shape[1]
        self.shape = (len(statistics), dim)
        self.dtype = np.dtype(np.float32)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, rows) -> np.ndarray:
        if isinstance(rows, (int, np.integer)):
            return self[np.array([rows])][0]
        if isinstance(rows, slice):
            rows = np.arange(len(self))[rows]
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        if len(rows) > self.chunk_rows:  # float64 work a chunk at a time; only the float32 result is whole
            out = np.empty((len(rows), self.shape[1]), np.float32)
            for start in range(0, len(rows), self.chunk_rows):
                out[start:start + self.chunk_rows] = self._rows(rows[start:start + self.chunk_rows])
            return out
        return self._rows(rows)

    def _rows(self, rows: np.ndarray) -> np.ndarray:
        statistics = np.asarray(self.statistics[rows], np.float64)
        blocks = [np.nan_to_num((statistics - self.mean) / self.std)]
        if self.embeddings is not None:
            embeddings = np.asarray(self.embeddings[rows], np.float64)
            blocks.append((embeddings - self.embedding_mean) * self.embedding_scale)
        return np.concatenate(blocks, axis=1).astype(np.float32)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        out = np.empty(self.shape, np.float32)
        for start in range(0, len(self), self.chunk_rows):
            out[start:start + self.chunk_rows] = self[start:start + self.chunk_rows]
        return out if dtype is None else out.astype(dtype)


def image_features(statistics: np.ndarray, embeddings: np.ndarray | None, embedding_weight: float = 1.0) -> np.ndarray:
    """``(N, F)`` float32: the statistics standardised over the rows (NaN rows, unreadable files, as zeros),
    followed by the embedding times ``embedding_weight`` times sqrt(F_statistics / D) so that neither block
    outweighs the other by its dimension alone (all rows at once: :class:`ImageFeatures` makes them on demand)."""
    return np.asarray(ImageFeatures(np.asarray(statistics, np.float64), embeddings, embedding_weight))


def out_of_fold_scores(features: np.ndarray, labels: np.ndarray, clusters: np.ndarray, train: np.ndarray,
                       folds: int = 5, regularization: float = 1.0, seed: int = 0,
                       max_train_rows: int = MAX_TRAIN_ROWS, chunk_rows: int = FEATURE_CHUNK_ROWS) -> np.ndarray:
    """``(N,)`` float32 in-domain probability of every row. ``labels``: 1 for rows of kept clusters, 0 for
    discarded; ``train``: the rows with a label to learn from (members of decided clusters). Clusters are dealt
    into ``folds`` groups at random (``seed``); every row is scored by the model fitted on the other groups' train
    rows (at most ``max_train_rows`` of them, drawn with ``seed``). A fold whose training rows hold one class only
    scores that class's rows' share. ``features``: an array or :class:`ImageFeatures`, read ``chunk_rows`` rows at
    a time for scoring."""
    from sklearn.linear_model import LogisticRegression

    labels = np.asarray(labels, np.int64)
    train = np.asarray(train, bool)
    rng = np.random.default_rng(seed)
    unique, inverse = np.unique(np.asarray(clusters), return_inverse=True)
    fold = (rng.permutation(len(unique)) % max(1, folds))[inverse.reshape(-1)]
    scores = np.zeros(len(features), np.float32)
    for k in range(max(1, folds)):
        held = fold == k
        fit = train & ~held if folds > 1 else train
        if not held.any():
            continue
        classes = np.unique(labels[fit])
        if len(classes) < 2:
            scores[held] = float(classes[0]) if len(classes) else 0.5
            continue
        fit_rows = np.flatnonzero(fit)
        if len(fit_rows) > max_train_rows:
            fit_rows = np.sort(np.random.default_rng([seed, k]).choice(fit_rows, max_train_rows, replace=False))
        model = LogisticRegression(C=regularization, max_iter=2000, class_weight="balanced")
        model.fit(np.asarray(features[fit_rows], np.float64), labels[fit_rows])
        column = list(model.classes_).index(1)
        held_rows = np.flatnonzero(held)
        for start in range(0, len(held_rows), chunk_rows):
            chunk = held_rows[start:start + chunk_rows]
            scores[chunk] = model.predict_proba(np.asarray(features[chunk], np.float64))[:, column]
    return scores


def disputed_rows(scores: np.ndarray, kept: np.ndarray, candidates: np.ndarray, threshold: float,
                  max_count: int, always: np.ndarray | None = None) -> list[int]:
    """Rows for the per-image page, at most ``max_count``, in this order: rows of discarded clusters scoring
    ``>= threshold`` (likely drawings about to be lost: the costliest mistake), highest first; then the
    ``always`` rows (members of mixed clusters) in their order; then rows of kept clusters scoring below the
    threshold (likely strays), lowest first. ``candidates``: the rows of decided clusters."""
    scores = np.asarray(scores, np.float64)
    kept = np.asarray(kept, bool)
    candidates = np.asarray(candidates, np.int64)
    rescue = candidates[~kept[candidates] & (scores[candidates] >= threshold)]
    rescue = rescue[np.argsort(-scores[rescue], kind="stable")]
    strays = candidates[kept[candidates] & (scores[candidates] < threshold)]
    strays = strays[np.argsort(scores[strays], kind="stable")]
    ordered = [int(r) for r in rescue] + [int(r) for r in (always if always is not None else [])] + \
        [int(r) for r in strays]
    return list(dict.fromkeys(ordered))[:max_count]


def sub_clusters(features: np.ndarray, assignments: np.ndarray, clusters, size: int, shown: int,
                 seed: int = 0) -> tuple[np.ndarray, list[np.ndarray]]:
    """Each of ``clusters`` (those a reviewer marked mixed) split by k-means on ``features`` into
    ``ceil(members / size)`` smaller sub-clusters. Returns ``(N,)`` int64 sub-cluster ids (-1 outside them) and,
    per sub-cluster, the rows to show for it: the ``shown - 1`` nearest to its centre and the farthest (sorted by
    distance; all of them when it has no more than ``shown``)."""
    from filtering.cluster import assign, train_kmeans

    sub = np.full(len(assignments), -1, np.int64)
    representatives: list[np.ndarray] = []
    for cluster in sorted(int(c) for c in clusters):
        rows = np.flatnonzero(assignments == cluster)
        if not len(rows):
            continue
        count = max(1, int(np.ceil(len(rows) / size)))
        points = np.ascontiguousarray(features[rows], np.float32)  # one mixed cluster's rows (features on demand)
        if count == 1:
            labels = np.zeros(len(rows), np.int64)
            distances = np.linalg.norm(points - points.mean(axis=0), axis=1)
        else:
            centroids, _ = train_kmeans(points, count, seed=seed)
            labels, distances = assign(points, centroids)
        for label in range(count):
            members = rows[labels == label]
            if not len(members):
                continue
            members = members[np.argsort(distances[labels == label], kind="stable")]
            sub[members] = len(representatives)
            representatives.append(members if len(members) <= shown else
                                   np.concatenate([members[:max(0, shown - 1)], members[-1:]]))
    return sub, representatives


def follow_sub_clusters(sub: np.ndarray, representatives: list[np.ndarray], decisions: dict[int, str],
                        scores: np.ndarray, threshold: float) -> tuple[dict[int, bool], dict[str, int]]:
    """What the members of each sub-cluster not decided one by one become: when the decisions on its shown rows
    (``decisions``: row -> ``keep`` / ``discard``) all agree, that decision; when they disagree, each member by its
    in-domain ``scores`` (kept at ``>= threshold``); nothing when none of its shown rows was decided. Returns
    ``row -> kept`` and counts (``followed``: rows given their sub-cluster's decision; ``by_score``)."""
    result: dict[int, bool] = {}
    counts = {"sub_clusters": len(representatives), "agreed": 0, "disagreed": 0, "followed": 0, "by_score": 0}
    for number, shown in enumerate(representatives):
        seen = {decisions[int(r)] for r in shown if int(r) in decisions}
        if not seen:
            continue
        members = [int(r) for r in np.flatnonzero(sub == number) if int(r) not in decisions]
        if len(seen) == 1:
            counts["agreed"] += 1
            counts["followed"] += len(members)
            result.update({r: seen == {"keep"} for r in members})
        else:
            counts["disagreed"] += 1
            counts["by_score"] += len(members)
            result.update({r: bool(scores[r] >= threshold) for r in members})
    return result, counts
