import numpy as np

from filtering.ood import disputed_rows, image_features, out_of_fold_scores


def test_out_of_fold_scores_rescue_a_drawing_from_a_cluster_of_photos():
    rng = np.random.default_rng(0)
    drawings = rng.normal(1.0, 0.3, (120, 6))
    photos = rng.normal(-1.0, 0.3, (120, 6))
    features = np.concatenate([drawings, photos])
    clusters = np.repeat(np.arange(24), 10)  # clusters 0-11 drawings, 12-23 photos
    kept = (clusters < 12).astype(np.int64)
    # a drawing that sits in a discarded cluster of photos, and a photo in a kept cluster of drawings
    features[130] = drawings[0] + 0.1
    features[5] = photos[0] - 0.1
    scores = out_of_fold_scores(features, kept, clusters, np.ones(len(kept), bool), folds=4)
    assert scores[130] > 0.5 > scores[5]
    assert (scores[:120] > 0.5).sum() >= 118 and (scores[120:] < 0.5).sum() >= 118
    page = disputed_rows(scores, kept.astype(bool), np.arange(len(kept)), 0.5, max_count=5)
    assert page[:2] == [130, 5]  # the drawing to rescue first, then the stray
    assert disputed_rows(scores, kept.astype(bool), np.arange(len(kept)), 0.5, max_count=3, always=[7]) == [130, 7, 5]


def test_image_features_tolerate_unreadable_rows_and_balance_the_blocks():
    statistics = np.array([[1.0, 2.0], [np.nan, np.nan], [3.0, 0.0]])
    embeddings = np.eye(3, 8)
    features = image_features(statistics, embeddings)
    assert features.shape == (3, 10) and np.isfinite(features).all()
    assert np.allclose(features[1, :2], 0)
    assert image_features(statistics, None).shape == (3, 2)


def test_mixed_clusters_split_into_sub_clusters_whose_unshown_members_follow_the_shown():
    from filtering.ood import follow_sub_clusters, sub_clusters

    rng = np.random.default_rng(0)
    # one mixed cluster (0): 12 drawings near (0, 0) and 12 photos near (10, 10); cluster 1 is not mixed
    features = np.concatenate([rng.normal(0, 0.3, (12, 2)), rng.normal(10, 0.3, (12, 2)),
                               rng.normal(5, 0.3, (6, 2))]).astype(np.float32)
    assignments = np.array([0] * 24 + [1] * 6)
    sub, shown = sub_clusters(features, assignments, [0], size=12, shown=3)
    assert (sub[24:] == -1).all() and len(shown) == 2 and all(len(s) == 3 for s in shown)
    assert {frozenset(np.flatnonzero(sub == k).tolist()) for k in range(2)} == {
        frozenset(range(12)), frozenset(range(12, 24))}
    drawing = {k: int(np.flatnonzero(sub == k)[0]) < 12 for k in range(2)}
    decisions = {int(r): "keep" if drawing[k] else "discard" for k, rows in enumerate(shown) for r in rows}
    scores = np.full(30, 0.9, np.float32)
    followed, counts = follow_sub_clusters(sub, shown, decisions, scores, 0.5)
    assert counts["agreed"] == 2 and counts["followed"] == 18 and len(followed) == 18
    assert all(followed[r] == (r < 12) for r in followed)
    # shown rows that disagree: the others go by their own score; none decided: nothing follows
    first = [int(r) for r in shown[0]]
    split = {first[0]: "keep", first[1]: "discard"}
    followed, counts = follow_sub_clusters(sub, shown, split, scores, 0.5)
    assert counts["disagreed"] == 1 and counts["by_score"] == 10 and all(followed.values())
    assert all(int(sub[r]) == int(sub[first[0]]) for r in followed)


def test_image_features_made_on_demand_equal_the_features_of_all_rows_at_once():
    """ImageFeatures gathers its column statistics chunk by chunk and makes only the rows asked for: the same
    features as the whole array (rows with NaN statistics included), and the classifier trained on a capped sample
    of its rows still tells the two kinds apart."""
    from filtering.ood import ImageFeatures

    rng = np.random.default_rng(1)
    statistics = rng.normal(3.0, 2.0, (50, 4))
    statistics[[4, 31]] = np.nan
    embeddings = rng.normal(0.5, 1.0, (50, 12)).astype(np.float32)
    lazy = ImageFeatures(statistics, embeddings, 0.7, chunk_rows=7)
    whole = ImageFeatures(statistics, embeddings, 0.7, chunk_rows=50)
    assert lazy.shape == (50, 16)
    np.testing.assert_allclose(lazy[np.arange(50)], whole[np.arange(50)], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(lazy)[[3, 9, 31]], lazy[np.array([3, 9, 31])])
    np.testing.assert_allclose(np.asarray(lazy)[:, :4].mean(axis=0), 0, atol=1e-6)  # NaN rows standardised as 0
    drawings, photos = rng.normal(1.0, 0.3, (200, 6)), rng.normal(-1.0, 0.3, (200, 6))
    features, clusters = np.concatenate([drawings, photos]), np.repeat(np.arange(40), 10)
    kept = (clusters < 20).astype(np.int64)
    capped = out_of_fold_scores(features, kept, clusters, np.ones(400, bool), folds=4, max_train_rows=40,
                                chunk_rows=9)
    assert (capped[:200] > 0.5).mean() > 0.95 and (capped[200:] < 0.5).mean() > 0.95
    full = out_of_fold_scores(features, kept, clusters, np.ones(400, bool), folds=4, chunk_rows=9)
    np.testing.assert_array_equal(full, out_of_fold_scores(features, kept, clusters, np.ones(400, bool), folds=4))
