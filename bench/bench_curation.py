"""The curation pipeline beside a plain perceptual-hash baseline on the same upload stream with truth.

Baseline: pHash (OpenCV's ``img_hash.PHash`` of the whole image) with Hamming distance <= 10 joined by connected
components (the largest image kept), and k-means on colour histograms (HSV 8 x 4 x 4, Hellinger) with the same
number of clusters, gallery and simulated reviewer as the pipeline (discard a cluster when most of its shown
members are out of domain; no mixed mark, no image page). Both are scored by
:func:`filtering.scoring.selection_scores`: distinct drawings lost, out-of-domain and near-duplicate precision
and recall, and wall time (the pipeline's includes embedding training, extraction and the image signals).

    python bench/bench_curation.py --stream runs/bench_stream --num 1500 --seed 101 [--long-side-px 224]
        [--profile default|held_out] [--characters amateur_drawings/sample_data/characters]
        [--config configs/filter/stream_cpu.yaml] [--set KEY=VALUE ...] [--work runs/bench_curation]

The stream is written first when its folder has none (a seed and size the pipeline was not tuned on: the rule
was calibrated on seed 0, 1,000 images at 192 px).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

from _filter_common import add_stream_arguments, ensure_stream, machine_line, stream_run_config  # noqa: E402


def phash_baseline(images_dir: str, entries: list[dict], labels: list[dict], num_clusters: int, nearest: int,
                   median: int, farthest: int, max_hamming: int = 10, seed: int = 0) -> tuple[set, set, dict]:
    """Rows kept as drawings, rows removed as duplicates, and facts, by pHash + colour-histogram k-means."""
    import cv2
    import faiss

    from amateur_drawings.errors import ImageLoadError
    from amateur_drawings.images.load import load_image
    from filtering import dedup as duplicates
    from filtering.cluster import assign, gallery_members, train_kmeans

    phash = cv2.img_hash.PHash.create()
    hashes = np.zeros((len(entries), 8), np.uint8)
    histograms = np.zeros((len(entries), 128), np.float32)
    sizes = np.zeros((len(entries), 2), np.int64)
    for row, entry in enumerate(entries):
        try:
            rgb = load_image(Path(images_dir) / entry["file_name"])
        except ImageLoadError:
            continue
        bgr = np.ascontiguousarray(rgb[..., ::-1])
        hashes[row] = phash.compute(bgr)[0]
        hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)
        histogram = cv2.calcHist([hsv], [0, 1, 2], None, [8, 4, 4], [0, 180, 0, 256, 0, 256]).reshape(-1)
        histograms[row] = np.sqrt(histogram / max(1.0, float(histogram.sum())))
        sizes[row] = rgb.shape[1], rgb.shape[0]
    centroids, _ = train_kmeans(histograms, num_clusters, seed=seed)
    assignments, distances = assign(histograms, centroids)
    discarded = set()
    for cluster in range(num_clusters):
        shown = [r for group in gallery_members(assignments, distances, cluster, nearest, median, farthest).values()
                 for r in group]
        if shown and np.mean([not labels[r]["in_domain"] for r in shown]) > 0.5:
            discarded.add(cluster)
    kept = np.array([r for r in range(len(entries)) if int(assignments[r]) not in discarded], np.int64)
    index = faiss.IndexBinaryFlat(64)
    index.add(np.ascontiguousarray(hashes[kept]))
    limits, _, ids = index.range_search(np.ascontiguousarray(hashes[kept]), max_hamming + 1)  # Hamming < radius
    first = kept[np.repeat(np.arange(len(kept)), np.diff(limits.astype(np.int64)))]
    pairs = np.stack([first, kept[ids.astype(np.int64)]], axis=1)
    pairs = pairs[pairs[:, 0] < pairs[:, 1]]
    groups = duplicates.group_pairs(np.concatenate([pairs, np.zeros((len(pairs), 1))], axis=1).astype(np.float64))
    removed = set()
    for group in groups:
        keep = duplicates.choose_kept(group, sizes, "largest_resolution")
        removed.update(int(r) for r in group if r != keep)
    return set(kept.tolist()), removed, {"discarded_clusters": len(discarded), "pairs": pairs, "groups": len(groups)}


def previous_keep_rule(config, labels: list[dict], kept_as_drawings: set[int]) -> dict:
    """The pipeline's own duplicate groups with the kept copy chosen as before issue 15's best-copy change
    (resolution and sharpness alone: :func:`filtering.signals.image_statistics`'s quality), scored like ours."""
    from amateur_drawings.images.load import load_image
    from filtering.extract import load_embeddings
    from filtering.layout import Paths
    from filtering.scoring import selection_scores
    from filtering.signals import analysis_size, image_statistics

    paths = Paths(config.work_dir)
    groups = json.loads((paths.dedup / "groups.json").read_text())["groups"]
    _, manifest = load_embeddings(paths.features)
    removed = set()
    for group in groups:
        quality = []
        for row in group["members"]:
            rgb = load_image(Path(config.input.images_dir) / manifest["entries"][row]["file_name"])
            quality.append(image_statistics(analysis_size(rgb), rgb.shape[1], rgb.shape[0])[1])
        keep = group["members"][int(np.argmax(quality))]
        removed.update(r for r in group["members"] if r != keep)
    return selection_scores(labels, kept_as_drawings, removed)["kept_copies"]


def _line(name: str, scores: dict, seconds: float) -> str:
    lost = scores["distinct_drawings"]
    ood, dup = scores["out_of_domain"], scores["near_duplicates"]
    return (f"{name:<34}{lost['lost']:>5} of {lost['total']:<5}{lost['lost_fraction']:>8.2%}"
            f"{ood['precision'] or 0:>9.3f}{ood['recall'] or 0:>8.3f}{dup['precision'] or 0:>9.3f}"
            f"{dup['recall'] or 0:>8.3f}{seconds:>10.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_stream_arguments(parser, stream="runs/bench_stream", num=1500, seed=101, long_side_px=224,
                         work="runs/bench_curation")
    parser.add_argument("--out", default=None, help="write both scores as JSON here")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from amateur_drawings.synth.uploads import load_truth
    from filtering import pipeline
    from filtering.extract import load_embeddings
    from filtering.layout import Paths
    from filtering.scoring import selection_scores

    stream = ensure_stream(args)
    config = stream_run_config(args, stream, Path(args.work))
    start = time.perf_counter()
    report = pipeline.run_all(config, progress=False)
    ours_s = time.perf_counter() - start
    ours = report["scores"]
    truth = load_truth(config.input.truth_file)
    _, manifest = load_embeddings(Paths(config.work_dir).features)
    entries = manifest["entries"]
    labels = [truth[e["file_name"]] for e in entries]
    num_clusters = json.loads((Paths(config.work_dir).cluster / "clustering.json").read_text())["num_clusters"]
    gallery = config.cluster.gallery
    start = time.perf_counter()
    kept, removed, facts = phash_baseline(config.input.images_dir, entries, labels, num_clusters, gallery.nearest,
                                          gallery.median, gallery.farthest)
    baseline_s = time.perf_counter() - start
    baseline = selection_scores(labels, kept, removed, facts.pop("pairs"))
    counts = json.loads((stream / "truth.json").read_text())["counts"]
    print(f"stream {stream}: {len(truth)} uploads, {json.dumps(counts)}")
    print(f"{'method':<34}{'distinct drawings lost':<22}{'OOD P':>6}{'OOD R':>8}{'dup P':>9}{'dup R':>8}"
          f"{'wall s':>10}")
    print(_line("pHash <= 10 + colour k-means", baseline, baseline_s))
    print(_line("this pipeline (stream_cpu.yaml)", ours, ours_s))
    print(f"wall time ratio ours / baseline: {ours_s / max(baseline_s, 1e-9):.1f}x; "
          f"image page: {ours.get('image_review')}")
    print("re-uploads found by transform, baseline: " + ", ".join(
        f"{k} {v['found']}/{v['uploads']}" for k, v in sorted(baseline["near_duplicates_by_transform"].items())))
    print("re-uploads found by transform, ours:     " + ", ".join(
        f"{k} {v['found']}/{v['uploads']}" for k, v in sorted(ours["near_duplicates_by_transform"].items())))
    domain = Paths(config.work_dir).image_review / "retained.json"
    if not config.image_review.enabled:
        domain = Paths(config.work_dir).cluster / "retained.json"
    previous = previous_keep_rule(config, labels, set(json.loads(domain.read_text())["rows"]))
    for name, kept in (("baseline", baseline["kept_copies"]), ("ours", ours["kept_copies"]),
                       ("ours' groups, kept by resolution and sharpness alone (the previous rule)", previous)):
        print(f"kept copy of the duplicate groups reduced to one, {name}: the original (or an exact copy) in "
              f"{kept['original_or_exact_copy']} of {kept['groups_reduced_to_one']} ({kept['share']}); "
              f"{json.dumps(kept['by_kept'], sort_keys=True)}")
    print(machine_line(int(os.environ.get("OMP_NUM_THREADS", "1"))))
    if args.out:
        Path(args.out).write_text(json.dumps({"ours": ours, "ours_s": ours_s, "baseline": baseline,
                                              "baseline_s": baseline_s, "baseline_facts": facts,
                                              "kept_copies_previous_rule": previous}, indent=1))


if __name__ == "__main__":
    main()
