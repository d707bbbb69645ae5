import numpy as np
import pytest

from filtering.cluster import assign, neighbour_clusters, train_kmeans
from filtering.dedup import choose_kept, distance_histogram, find_duplicates, range_pairs


def planted_duplicates(num_unique=300, dim=32, seed=0):
    """Unit vectors far apart (~1.4) plus planted groups of 2-4 copies within ~0.1 of their original."""
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(num_unique, dim))
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    groups, extra = [], []
    for original in range(0, 60, 3):
        copies = int(rng.integers(1, 4))
        members = [original]
        for _ in range(copies):
            copy = points[original] + rng.normal(scale=0.1 / np.sqrt(dim), size=dim)
            extra.append(copy / np.linalg.norm(copy))
            members.append(num_unique + len(extra) - 1)
        groups.append(sorted(members))
    points = np.concatenate([points, np.array(extra)]).astype(np.float32)
    return points, sorted(groups)


@pytest.mark.parametrize("method", ["exact", "clusters", "ivf"])
def test_planted_duplicate_groups_are_found(method):
    points, groups = planted_duplicates()
    centroids, _ = train_kmeans(points, 8, seed=0)
    assignments, _ = assign(points, centroids)
    neighbours = neighbour_clusters(centroids, 7)  # all other clusters: must equal exact
    sizes = np.full((len(points), 2), 100)
    result = find_duplicates(points, np.arange(len(points)), sizes, 0.5, method, assignments, neighbours,
                             ivf_lists=4, ivf_probes=4)
    assert sorted(g.tolist() for g in result["groups"]) == groups
    assert len(result["removed"]) == sum(len(g) - 1 for g in groups)
    assert len(result["retained"]) == len(points) - len(result["removed"])
    assert np.isfinite(result["nearest"]).all()


def test_threshold_is_a_euclidean_distance_not_a_squared_one():
    import faiss

    base = np.zeros((3, 2), np.float32)
    base[1, 0], base[2, 0] = 0.45, 0.6  # squared: 0.2025 and 0.36, both under 0.5
    index = faiss.IndexFlatL2(2)
    index.add(base)
    query, ids, distances = range_pairs(index, base[:1], 0.5)
    assert sorted(ids.tolist()) == [0, 1]  # 0.6 is not a duplicate at threshold 0.5
    np.testing.assert_allclose(sorted(distances), [0.0, 0.45], atol=1e-6)


def test_keep_rule_prefers_the_largest_image_then_the_first_upload():
    sizes = np.array([[100, 100], [200, 100], [200, 100], [50, 50]])
    assert choose_kept(np.array([0, 1, 2, 3]), sizes) == 1
    assert choose_kept(np.array([0, 3]), sizes) == 0
    assert choose_kept(np.array([1, 2, 3]), sizes, "first") == 1


def test_dedup_only_searches_the_rows_it_is_given():
    points, groups = planted_duplicates()
    rows = np.array([r for r in range(len(points)) if r not in groups[0][1:]])
    result = find_duplicates(points, rows, np.ones((len(points), 2)), 0.5, "exact")
    assert groups[0] not in [g.tolist() for g in result["groups"]]
    assert set(result["retained"].tolist()) <= set(rows.tolist())


def test_histogram_marks_the_threshold():
    image, counts = distance_histogram(np.array([0.1, 0.2, 0.9, 1.3, np.inf]), 0.5, bins=10)
    assert image.dtype == np.uint8 and image.ndim == 3
    assert sum(counts["counts"]) == 4


def test_calibrated_threshold_separates_planted_duplicates_when_everything_is_close():
    """A collapsed embedding (every point within 0.5 of every other, as a briefly trained CPU model gives):
    the paper's 0.5 joins everything, Otsu's split of the nearest-neighbour distances finds the planted groups."""
    from filtering.dedup import calibrate_threshold, otsu_threshold

    points, groups = planted_duplicates()
    squeezed = points * 0.1  # all pairwise distances now ~0.14: under 0.5
    squeezed[:, 0] += 1.0
    everything = find_duplicates(squeezed, np.arange(len(squeezed)), np.ones((len(squeezed), 2), np.int64), 0.5,
                                 "exact")
    assert len(everything["groups"]) == 1 and len(everything["groups"][0]) == len(squeezed)
    calibration = calibrate_threshold(everything["nearest"], "otsu")
    assert calibration["threshold"] == pytest.approx(min(otsu_threshold(everything["nearest"]), calibration["cap"]))
    found = find_duplicates(squeezed, np.arange(len(squeezed)), np.ones((len(squeezed), 2), np.int64),
                            calibration["threshold"], "exact")
    assert sorted(g.tolist() for g in found["groups"]) == groups
    percentile = calibrate_threshold(everything["nearest"], "percentile", percentile=5.0)
    assert percentile["threshold"] == pytest.approx(np.percentile(everything["nearest"], 5.0))
    with pytest.raises(ValueError, match="unknown threshold rule"):
        calibrate_threshold(everything["nearest"], "median")


def test_ivf_candidate_search_finds_the_exact_search_pairs_and_says_how():
    """Planted near-copies among 4,000 uploads (embeddings a little apart, hashes a few bits apart): the IVF search
    (PCA, inverted lists) finds the pairs the exact one finds, with the parameters it was given."""
    from filtering.dedup import candidate_pairs, candidate_search_plan

    rng = np.random.default_rng(4)
    count, copies = 4000, 200
    embeddings = rng.normal(size=(count, 256)).astype(np.float32)
    embeddings[count - copies:] = embeddings[:copies] + rng.normal(0, 0.05, (copies, 256)).astype(np.float32)
    embeddings /= np.linalg.norm(embeddings, axis=1, keepdims=True)
    codes = rng.integers(0, 256, (count, 8), dtype=np.uint8)
    flips = np.packbits(rng.random((copies, 64)) < 0.04, axis=1)
    codes[count - copies:] = codes[:copies] ^ flips
    signals = {"phash": codes, "ink_phash": codes[:, ::-1].copy(),
               "phash_variants": codes[:, None].repeat(2, 1), "ink_variants": codes[:, None, ::-1].repeat(2, 1)}
    rows = np.arange(count)
    planted = {(i, count - copies + i) for i in range(copies)}
    exact = candidate_search_plan(count, "auto", 20_000)
    plan = candidate_search_plan(count, "auto", 1_000, probes=8)
    assert exact["method"] == "exact" and plan["method"] == "ivf" and plan["lists"] == min(253, count // 39)
    assert plan["probes"] == 8 and plan["pca_dims"] == 128
    graph = candidate_search_plan(count, "auto", 1_000, auto="hnsw", ef_search=64)
    assert graph["method"] == "hnsw" and graph["ef_search"] == 64 and graph["m"] == 32
    found = {name: {tuple(p) for p in candidate_pairs(signals, [None] * count, rows, 2, embeddings, None, p).tolist()}
             for name, p in (("exact", exact), ("ivf", plan), ("hnsw", graph))}
    assert planted <= found["exact"]
    assert len(planted & found["ivf"]) >= 0.99 * len(planted)
    assert len(planted & found["hnsw"]) >= 0.99 * len(planted)


def test_a_pca_index_re_ranked_by_the_full_vectors_finds_the_exact_neighbours():
    """Each query's candidates from an index searched in a PCA are re-ranked by their full vectors: with every list
    probed and every row a candidate the result is the exact search's, distances included; with a few candidates
    it orders them by the full vectors' distances, which the PCA's own order does not."""
    from filtering.dedup import build_index, candidate_search_plan, nearest, search_index

    rng = np.random.default_rng(7)
    count, dim = 1200, 256
    # the large-variance dimensions (the PCA keeps them) carry no neighbours; the small ones (it drops) do
    points = np.concatenate([rng.normal(0, 1.0, (count, 32)), rng.normal(0, 0.3, (count, dim - 32))], 1)
    points[600:] = points[:600] + np.concatenate([rng.normal(0, 0.5, (600, 32)), rng.normal(0, 0.01, (600, dim - 32))], 1)
    points = points.astype(np.float32)
    exact_d, exact_i = nearest(points, points, 3, {"method": "exact"}, binary=False)
    plan = candidate_search_plan(count, "ivf", 1, lists=8, probes=8, pca_dims=32, rerank=count // 3)
    d, i = nearest(points, points, 3, plan, binary=False)
    assert np.array_equal(i, exact_i) and np.allclose(d, exact_d, rtol=1e-4, atol=1e-3)
    index = build_index(points, plan, binary=False)
    plain_d, plain = search_index(index, points, 3, binary=False)
    re_d, re_ranked = search_index(index, points, 3, binary=False, base=points, rerank=4)
    full = ((points[re_ranked] - points[:, None]) ** 2).sum(-1)
    assert np.allclose(re_d, full, rtol=1e-4, atol=1e-3)  # the full vectors' distances, nearest first
    assert (np.diff(re_d, axis=1) >= 0).all()
    assert not np.allclose(plain_d, ((points[plain] - points[:, None]) ** 2).sum(-1), rtol=1e-2)  # the PCA's own
    assert (re_ranked == exact_i).mean() > (plain == exact_i).mean()
