"""Near-duplicate search within k-means clusters (and their m nearest clusters), and with an IVF index, against
exact all-pairs search: time and recall of the exact pairs under the threshold.

The paper searched 1.7M embeddings; exact all-pairs is quadratic (about 50 h for 1.7M on these 2 cores). The
projection lines scale the measured times to 1.7M: every method by (1.7M / N)^2, since with k fixed (the paper's
100) the per-cluster blocks grow with N too: the cluster method saves a constant factor ~ k / (1 + m), not the
quadratic growth (raise k for millions, or use IVF).

    python bench/bench_dedup.py [--num 100000] [--dim 128] [--clusters 100] [--neighbours 0 1 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _filter_common import machine_line, planted_embeddings  # noqa: E402

PAPER_N = 1_700_000


def pair_set(pairs: np.ndarray) -> set[tuple[int, int]]:
    return set(map(tuple, pairs[:, :2].astype(np.int64).tolist()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=100_000)
    parser.add_argument("--dim", type=int, default=128)
    parser.add_argument("--clusters", type=int, default=100)
    parser.add_argument("--neighbours", type=int, nargs="+", default=[0, 1, 3])
    parser.add_argument("--threshold", type=float, default=0.5)
    parser.add_argument("--ivf-lists", type=int, default=1024)
    parser.add_argument("--ivf-probes", type=int, default=8)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    import faiss

    from filtering.cluster import assign, neighbour_clusters, train_kmeans
    from filtering.dedup import pairs_exact, pairs_ivf, pairs_within_clusters

    faiss.omp_set_num_threads(args.threads)
    x = planted_embeddings(args.num, args.dim)
    rows = np.arange(len(x))
    print(f"{args.num:,} points x {args.dim}, threshold {args.threshold} (Euclidean; faiss gets its square); "
          f"{machine_line(args.threads)}")
    start = time.perf_counter()
    exact, _ = pairs_exact(x, rows, args.threshold, with_nearest=False)
    exact_s = time.perf_counter() - start
    truth = pair_set(exact)
    start = time.perf_counter()
    centroids, _ = train_kmeans(x, args.clusters, 20, max_points_per_centroid=256, seed=0)
    labels, _ = assign(x, centroids)
    kmeans_s = time.perf_counter() - start
    sizes = np.bincount(labels, minlength=args.clusters).astype(np.float64)
    print(f"{'method':<34}{'seconds':>9}{'pairs':>9}{'recall':>8}{'comparisons':>14}")
    print(f"{'exact all pairs (baseline)':<34}{exact_s:>9.2f}{len(truth):>9,}{1.0:>8.3f}{float(args.num) ** 2:>14.3g}")
    results = []
    for m in args.neighbours:
        neighbours = neighbour_clusters(centroids, m)
        start = time.perf_counter()
        found, _ = pairs_within_clusters(x, rows, labels, neighbours, args.threshold, with_nearest=False)
        seconds = time.perf_counter() - start
        comparisons = float(sum(sizes[c] * (sizes[c] + sizes[neighbours[c]].sum()) for c in range(args.clusters)))
        recall = len(pair_set(found) & truth) / max(1, len(truth))
        results.append((f"clusters k={args.clusters}, m={m}", seconds, len(found), recall, comparisons))
    start = time.perf_counter()
    found, _ = pairs_ivf(x, rows, args.threshold, args.ivf_lists, args.ivf_probes, with_nearest=False)
    seconds = time.perf_counter() - start
    results.append((f"IVF lists={args.ivf_lists}, probes={args.ivf_probes}", seconds, len(found),
                    len(pair_set(found) & truth) / max(1, len(truth)), float("nan")))
    for name, seconds, count, recall, comparisons in results:
        print(f"{name:<34}{seconds:>9.2f}{count:>9,}{recall:>8.3f}{comparisons:>14.3g}")
    print(f"(k-means fit + assignment for the cluster methods: {kmeans_s:.2f} s, not included above)")
    print()
    scale = (PAPER_N / args.num) ** 2
    print(f"projection to {PAPER_N:,} points at this load: exact {exact_s * scale / 3600:.1f} h")
    for name, seconds, count, recall, comparisons in results:
        ratio = exact_s / seconds
        print(f"baseline exact {exact_s:.2f} s; ours {name} {seconds:.2f} s; ratio {exact_s / seconds:.1f}x; "
              f"recall {recall:.3f}; projected {seconds * scale / 3600:.1f} h for {PAPER_N:,} (same k)")
    print(machine_line(args.threads))


if __name__ == "__main__":
    main()
