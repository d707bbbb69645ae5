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
