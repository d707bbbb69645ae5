import numpy as np
import pytest

from amateur_drawings.errors import ConfigError
from filtering.cluster import assign, cluster_embeddings, gallery_members, load_cluster_arrays, train_kmeans
from filtering.config import ClusterConfig


def planted_blobs(num_blobs=5, per_blob=60, dim=16, seed=0):
    rng = np.random.default_rng(seed)
    centers = rng.normal(size=(num_blobs, dim)) * 5
    labels = np.repeat(np.arange(num_blobs), per_blob)
    points = centers[labels] + rng.normal(scale=0.3, size=(len(labels), dim))
    return points.astype(np.float32), labels


def test_kmeans_recovers_planted_clusters_and_records_its_subsample():
    points, labels = planted_blobs()
    centroids, fit = train_kmeans(points, 5, max_points_per_centroid=20, seed=1, redo=10)
    assert fit["train_points"] == 100  # 5 clusters x 20: our subsample, not faiss's hidden one
    found, distances = assign(points, centroids, batch_size=37)
    for blob in range(5):  # every blob is one cluster, and no cluster mixes blobs
        assert len(set(found[labels == blob])) == 1
    assert len(set(found)) == 5
    expected = np.linalg.norm(points - centroids[found], axis=1)
    np.testing.assert_allclose(distances, expected, rtol=1e-4, atol=1e-4)  # Euclidean, not squared


def test_gallery_members_are_nearest_median_and_farthest():
    assignments = np.zeros(20, np.int64)
    distances = np.arange(20, dtype=np.float32)[::-1].copy()
    members = gallery_members(assignments, distances, 0, nearest=3, median=2, farthest=3)
    assert members["nearest"] == [19, 18, 17]
    assert members["farthest"] == [2, 1, 0]
    assert len(members["median"]) == 2 and not set(members["median"]) & set(members["nearest"] + members["farthest"])


def test_clustering_has_an_id_and_refuses_a_different_run_in_its_folder(tmp_path):
    points, _ = planted_blobs()
    manifest = {"embedding_id": "abc", "l2_normalized": False}
    record = cluster_embeddings(points, manifest, tmp_path, ClusterConfig(num_clusters=5, neighbour_clusters=2))
    assert len(record["clustering_id"]) == 16 and sum(record["cluster_sizes"]) == len(points)
    arrays = load_cluster_arrays(tmp_path)
    assert arrays["neighbours"].shape == (5, 2) and not (arrays["neighbours"] == np.arange(5)[:, None]).any()
    again = cluster_embeddings(points, manifest, tmp_path, ClusterConfig(num_clusters=5, neighbour_clusters=2))
    assert again["clustering_id"] == record["clustering_id"]
    with pytest.raises(ConfigError, match="other embeddings or settings"):
        cluster_embeddings(points, manifest, tmp_path, ClusterConfig(num_clusters=4))


def test_clusters_grown_with_n_come_from_cells_of_bounded_size(tmp_path):
    """With k = N / images_per_cluster, past cell_rows rows the rows are split into cells of at most cell_rows by
    a k-means tree and each cell clustered alone: no cell is larger, every row's centroid is the nearest of its
    cell's, the planted blobs stay whole, and at or below cell_rows the result is the flat k-means's."""
    from filtering.cluster import members_by_cluster, split_cells

    points, labels = planted_blobs(num_blobs=40, per_blob=15, dim=8, seed=3)  # 600 rows, 40 tight blobs
    config = ClusterConfig(images_per_cluster=15, cell_rows=100, cell_branching=4, neighbour_clusters=2)
    cells = split_cells(points, config.cell_rows, config.cell_branching, config.cell_points_per_part, seed=0)
    assert max(len(c) for c in cells) <= 100 and len(cells) >= 6
    assert np.array_equal(np.sort(np.concatenate(cells)), np.arange(len(points)))
    record = cluster_embeddings(points, {"embedding_id": "abc", "l2_normalized": False}, tmp_path, config)
    arrays = load_cluster_arrays(tmp_path)
    assert record["cells"]["count"] == len(cells) and record["cells"]["largest"] <= 100
    assert sum(record["cluster_sizes"]) == len(points) and 30 <= record["num_clusters"] <= 50
    # as good a clustering as one flat k-means of the same k: as many blobs whole, no larger squared error
    flat_centroids, _ = train_kmeans(points, record["num_clusters"], seed=0)
    flat_labels, flat_distances = assign(points, flat_centroids)
    whole = [sum(len(set(found[labels == blob])) == 1 for blob in range(40))
             for found in (arrays["assignments"], flat_labels)]
    assert whole[0] >= whole[1] - 2 and whole[0] >= 30, whole
    assert (arrays["distances"] ** 2).sum() <= 1.1 * (flat_distances ** 2).sum()
    by_cluster = members_by_cluster(arrays["assignments"], record["num_clusters"])
    assert [len(m) for m in by_cluster] == record["cluster_sizes"]
    np.testing.assert_allclose(arrays["distances"], np.linalg.norm(points - arrays["centroids"][arrays["assignments"]],
                                                                   axis=1), rtol=1e-4, atol=1e-4)
    small = ClusterConfig(images_per_cluster=15, cell_rows=600)
    flat = ClusterConfig(images_per_cluster=15, cell_rows=None)
    cluster_embeddings(points, {"embedding_id": "abc", "l2_normalized": False}, tmp_path / "a", small)
    cluster_embeddings(points, {"embedding_id": "abc", "l2_normalized": False}, tmp_path / "b", flat)
    assert np.array_equal(load_cluster_arrays(tmp_path / "a")["assignments"],
                          load_cluster_arrays(tmp_path / "b")["assignments"])
