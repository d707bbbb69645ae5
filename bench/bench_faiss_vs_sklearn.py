"""faiss against scikit-learn on the same embeddings: k-means (KMeans, MiniBatchKMeans) and radius search
(NearestNeighbors.radius_neighbors), time and peak memory, at 100k+ points.

The embeddings are planted (100 clusters, 5% near-copies, unit vectors); ``--dim`` 128 keeps 100k points at
50 MB (the paper's 2048-d ResNet-50 features are 16x that). Every measurement runs in its own process.

    python bench/bench_faiss_vs_sklearn.py [--num 100000] [--dim 128] [--clusters 100] [--threads 2]
        [--radius-num 100000] [--radius 0.5]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _filter_common import machine_line, measure, planted_embeddings  # noqa: E402

DATA: dict = {}


def faiss_kmeans(k: int, iterations: int, threads: int):
    import faiss

    from filtering.cluster import assign, train_kmeans

    faiss.omp_set_num_threads(threads)
    x = DATA["x"]
    # all points, like scikit-learn: max_points_per_centroid = N / k
    centroids, fit = train_kmeans(x, k, iterations, max_points_per_centroid=-(-len(x) // k), seed=0)
    labels, distances = assign(x, centroids)
    return float((distances ** 2).sum())


def sklearn_kmeans(k: int, iterations: int, threads: int):
    from sklearn.cluster import KMeans

    model = KMeans(k, n_init=1, max_iter=iterations, tol=0.0, algorithm="lloyd", random_state=0).fit(DATA["x"])
    return float(model.inertia_)


def sklearn_minibatch(k: int, iterations: int, threads: int):
    from sklearn.cluster import MiniBatchKMeans

    model = MiniBatchKMeans(k, n_init=1, batch_size=4096, max_iter=iterations, random_state=0).fit(DATA["x"])
    return float(model.inertia_)


def faiss_radius(radius: float, threads: int):
    import faiss

    from filtering.dedup import pairs_exact

    faiss.omp_set_num_threads(threads)
    x = DATA["xr"]
    pairs, _ = pairs_exact(x, np.arange(len(x)), radius, with_nearest=False)  # pairs only, like sklearn
    return int(len(pairs))


def sklearn_radius(radius: float, threads: int):
    from sklearn.neighbors import NearestNeighbors

    x = DATA["xr"]
    model = NearestNeighbors(radius=radius, algorithm="brute", n_jobs=threads).fit(x)
    total = 0
    for start in range(0, len(x), 8192):  # chunks, or the dense distance block alone is N x N
        neighbours = model.radius_neighbors(x[start:start + 8192], return_distance=False)
        total += sum(len(n) - 1 for n in neighbours)
    return total // 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=100_000)
    parser.add_argument("--dim", type=int, default=128)
    parser.add_argument("--clusters", type=int, default=100)
    parser.add_argument("--iterations", type=int, default=20)
    parser.add_argument("--radius-num", type=int, default=100_000, help="points in the radius-search comparison")
    parser.add_argument("--radius", type=float, default=0.5, help="Euclidean (faiss is given its square)")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--skip-sklearn-kmeans", action="store_true")
    parser.add_argument("--skip-radius", action="store_true")
    args = parser.parse_args()
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = str(args.threads)

    import faiss  # noqa: F401  (imported before the measuring processes fork: imports are not timed)
    import sklearn.cluster  # noqa: F401
    import sklearn.neighbors  # noqa: F401

    import filtering.cluster  # noqa: F401
    import filtering.dedup  # noqa: F401

    DATA["x"] = planted_embeddings(args.num, args.dim)
    DATA["xr"] = DATA["x"][:args.radius_num]
    print(f"{args.num:,} points x {args.dim} (float32, {DATA['x'].nbytes / 2**20:.0f} MiB), k = {args.clusters}, "
          f"{args.iterations} iterations; {machine_line(args.threads)}")
    print(f"{'task':<34}{'seconds':>10}{'peak MiB':>10}  result")
    rows = {}
    runs = [("k-means: faiss", faiss_kmeans, (args.clusters, args.iterations, args.threads))]
    if not args.skip_sklearn_kmeans:
        runs += [("k-means: sklearn KMeans (lloyd)", sklearn_kmeans, (args.clusters, args.iterations, args.threads)),
                 ("k-means: sklearn MiniBatchKMeans", sklearn_minibatch,
                  (args.clusters, args.iterations, args.threads))]
    if not args.skip_radius:
        runs += [(f"radius {args.radius} @ {args.radius_num:,}: faiss", faiss_radius, (args.radius, args.threads)),
                 (f"radius {args.radius} @ {args.radius_num:,}: sklearn", sklearn_radius,
                  (args.radius, args.threads))]
    for name, function, fargs in runs:
        seconds, peak, result = measure(function, *fargs)
        rows[name] = (seconds, peak)
        label = "inertia" if "k-means" in name else "pairs"
        print(f"{name:<34}{seconds:>10.2f}{peak:>10.0f}  {label} {result:,.6g}" if isinstance(result, float)
              else f"{name:<34}{seconds:>10.2f}{peak:>10.0f}  {label} {result:,}", flush=True)
    print()
    ours = rows["k-means: faiss"]
    for name in ("k-means: sklearn KMeans (lloyd)", "k-means: sklearn MiniBatchKMeans"):
        if name in rows:
            base = rows[name]
            print(f"baseline {name}: {base[0]:.2f} s, {base[1]:.0f} MiB; ours faiss: {ours[0]:.2f} s, "
                  f"{ours[1]:.0f} MiB; time ratio {base[0] / ours[0]:.1f}x, memory ratio "
                  f"{base[1] / max(ours[1], 1):.1f}x")
    radius_rows = [f"radius {args.radius} @ {args.radius_num:,}: {library}" for library in ("sklearn", "faiss")]
    if all(name in rows for name in radius_rows):
        base, ours = rows[radius_rows[0]], rows[radius_rows[1]]
        print(f"baseline sklearn radius_neighbors: {base[0]:.2f} s, {base[1]:.0f} MiB; ours faiss range_search: "
              f"{ours[0]:.2f} s, {ours[1]:.0f} MiB; time ratio {base[0] / ours[0]:.1f}x, memory ratio "
              f"{base[1] / max(ours[1], 1):.1f}x")
    print(machine_line(args.threads))


if __name__ == "__main__":
    main()
