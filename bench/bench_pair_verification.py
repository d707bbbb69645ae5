"""Pair verification (the ORB matches of each candidate pair that agree with one RANSAC homography), ours against the
former code in one run: CPU time a pair and the ratio, and that every pair's count is the same.

Ours: :func:`filtering.dedup.pair_features`'s verified matches (faiss's flat binary index for the two nearest
descriptors, the ratio test on its arrays, key points read a block of rows at a time). The baseline: OpenCV's
brute-force ``knnMatch(k=2)``, the ratio test over its Python match objects and the rows read one by one from the
memory-mapped signals (the code before this bench). The pairs: the candidate pairs of a finished curation run
(``bench/bench_curation_scale.py --keep-runs`` leaves them, under ``bench/_data/scale/work_nN``).

    python bench/bench_pair_verification.py [--work bench/_data/scale/work_n1000] [--stream STREAM] [--pairs 6000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))


def baseline_matches(signals: dict, first: int, second: int, ratio: float = 0.8, reprojection_px: float = 6.0) -> int:
    """The former ``filtering.signals.verified_matches``."""
    from filtering.signals import plausible_homography, ransac_seed

    count_a, count_b = int(signals["orb_count"][first]), int(signals["orb_count"][second])
    if count_a < 8 or count_b < 8:
        return 0
    points_a, points_b = signals["orb_points"][first, :count_a], signals["orb_points"][second, :count_b]
    matches = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(signals["orb_descriptors"][first, :count_a],
                                                       signals["orb_descriptors"][second, :count_b], k=2)
    good = [m[0] for m in matches if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    if len(good) < 8:
        return 0
    cv2.setRNGSeed(ransac_seed(first, second))
    homography, inliers = cv2.findHomography(points_a[[m.queryIdx for m in good]],
                                             points_b[[m.trainIdx for m in good]], cv2.RANSAC, reprojection_px)
    if homography is None or not plausible_homography(homography):
        return 0
    return int(inliers.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=str(ROOT / "bench" / "_data" / "scale" / "work_n1000"))
    parser.add_argument("--stream", default=str(ROOT / "bench" / "_data" / "stream_seed11_n1000"))
    parser.add_argument("--pairs", type=int, default=6000, help="how many of the run's candidate pairs (evenly spaced)")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import faiss

    from bench_curation_scale import _config
    from filtering import dedup as duplicates
    from filtering import pipeline
    from filtering.extract import load_embeddings

    faiss.omp_set_num_threads(1)
    cv2.setNumThreads(1)
    config = _config(Path(args.stream), Path(args.work), [])
    paths = pipeline.Paths(config.work_dir)
    embeddings, manifest = load_embeddings(paths.features)
    import json

    rows = np.array(json.loads((paths.image_review / "retained.json").read_text())["rows"], np.int64)
    record, signals = pipeline.image_signals(config)
    pairs, _ = pipeline.dedup_candidates(config, embeddings, manifest, rows, record, signals)
    pairs = pairs[np.linspace(0, len(pairs) - 1, min(args.pairs, len(pairs))).astype(int)]
    print(f"{len(pairs)} candidate pairs of {args.work}; load average {os.getloadavg()[0]:.1f}", flush=True)
    cpu = time.process_time()
    theirs = [baseline_matches(signals, int(i), int(j)) for i, j in pairs]
    baseline_s = time.process_time() - cpu
    cpu = time.process_time()
    ours = duplicates.pair_features(signals, [None] * len(manifest["entries"]), pairs)["matches"]
    ours_s = time.process_time() - cpu
    same = int(np.sum(np.asarray(theirs) == ours))
    print(f"baseline (OpenCV knnMatch, rows one by one): {baseline_s:.2f} CPU s, {baseline_s / len(pairs) * 1e3:.3f} ms a pair")
    print(f"ours (faiss binary flat, rows in blocks; the hash distances too): {ours_s:.2f} CPU s, "
          f"{ours_s / len(pairs) * 1e3:.3f} ms a pair")
    print(f"ratio baseline / ours {baseline_s / ours_s:.2f}x; the same count for {same} of {len(pairs)} pairs; "
          f"load average {os.getloadavg()[0]:.1f}")
    if same != len(pairs):
        raise SystemExit("the verified match counts differ")


if __name__ == "__main__":
    main()
