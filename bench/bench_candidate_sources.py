"""Which of the candidate search's sources the near-duplicate rule's true pairs need: does each hash variant (small
rotations, the tight crop, the right-angle turns) have to bring each row's ``candidate_neighbours`` nearest, or would
fewer neighbours or a distance bound on the right-angle variants find the same duplicates with fewer pairs to verify?

On a finished run (``filter run`` or ``bench/bench_curator_view.py``) of a stream with a truth file: every candidate
source searched exactly among the rows kept as drawings (each query's ``candidate_neighbours + 1`` nearest, with its
rank and distance), the pairs' features and the rule's decisions; then, for each way of cutting the sources, how many
candidate pairs are left and how many of the pairs the rule accepts (true and false, by the truth file) are lost.

    python bench/bench_candidate_sources.py --stream runs/bench_curator_view/folder --work runs/bench_curator_view/work
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def sources(stream: Path, work: Path) -> tuple[np.ndarray, list[dict], np.ndarray, np.ndarray, np.ndarray]:
    """Candidate pairs, each pair's sources (``name -> (best rank, smallest distance)``), the rule's decision, the
    truth (same duplicate group) and whether the files are identical."""
    from amateur_drawings.config import load_config
    from amateur_drawings.synth.uploads import load_truth
    from filtering import dedup as duplicates
    from filtering import pipeline
    from filtering.config import FilterRunConfig
    from filtering.extract import load_embeddings
    from filtering.layout import Paths, read_json
    from filtering.signals import QUARTER_TURNS, ROTATIONS_DEG

    coco = stream / "annotations.json"
    overrides = [f"input.images_dir={stream}", f"input.truth_file={stream / 'truth.json'}", f"work_dir={work}",
                 f"input.coco_file={coco}" if coco.exists() else "input.coco_file=null"]
    config = load_config(ROOT / "configs" / "filter" / "stream_cpu.yaml", FilterRunConfig, overrides).model
    paths = Paths(work)
    embeddings, manifest = load_embeddings(paths.features)
    rows = np.array(read_json(paths.image_review / "retained.json", "image review")["rows"], np.int64)
    record, signals = pipeline.image_signals(config)
    whole = pipeline.whole_image_embeddings(config, embeddings, manifest)
    truth = load_truth(stream / "truth.json")
    group = [truth[e["file_name"]]["duplicate_group"] for e in manifest["entries"]]
    k = config.dedup.candidate_neighbours + 1
    variant_names = [f"rotated {a:+g}" for a in ROTATIONS_DEG] + ["tight crop"] + [f"turned {90 * t}" for t in QUARTER_TURNS]
    found: dict[tuple[int, int], dict[str, tuple[int, float]]] = {}

    def add(name: str, ids: np.ndarray, distances: np.ndarray) -> None:
        for owner, row_ids, row_distances in zip(rows, ids, distances):
            for rank, (other, distance) in enumerate(zip(row_ids, row_distances)):
                if other < 0 or rows[other] == owner:
                    continue
                pair = (int(min(owner, rows[other])), int(max(owner, rows[other])))
                best = found.setdefault(pair, {}).get(name, (rank, float(distance)))
                found[pair][name] = (min(best[0], rank), min(best[1], float(distance)))

    for base, variants in (("phash", "phash_variants"), ("ink_phash", "ink_variants")):
        codes = np.asarray(signals[base][rows])
        index = duplicates.build_index(codes, {"method": "exact"}, binary=True)
        turned = np.asarray(signals[variants][rows])
        for number, name in enumerate(["hash", *variant_names]):
            queries = codes if number == 0 else turned[:, number - 1]
            distances, ids = duplicates.search_index(index, queries, k, binary=True)
            add(f"{base} {name}", ids, distances)
    for name, space in (("box embedding", embeddings), ("whole embedding", whole)):
        points = np.asarray(space[rows])
        distances, ids = duplicates.nearest(points, points, k, {"method": "exact"}, binary=False)
        add(name, ids, distances)
    same = {}
    for row in rows:
        if record["sha256"][row] is not None:
            same.setdefault(record["sha256"][row], []).append(int(row))
    identical = {(a, b) for members in same.values() for i, a in enumerate(members) for b in members[i + 1:]}
    pairs = np.array(sorted(set(found) | identical), np.int64)
    scale = {name: pipeline.relative_scale(space, rows) for name, space in (("box", embeddings), ("whole", whole))}
    features = duplicates.pair_features(signals, record["sha256"], pairs, embeddings, scale["box"], whole,
                                        scale["whole"])
    accepted = duplicates.rule_matches(config.dedup.rule, features)
    true = np.array([group[i] is not None and group[i] == group[j] for i, j in pairs])
    return pairs, [found.get(tuple(p), {}) for p in pairs.tolist()], accepted, true, \
        np.array([tuple(p) in identical for p in pairs.tolist()])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stream", required=True, help="the stream (or folder) with its truth.json")
    parser.add_argument("--work", required=True, help="the finished run's work folder")
    args = parser.parse_args()
    pairs, found, accepted, true, identical = sources(Path(args.stream), Path(args.work))
    turned = lambda name: "turned" in name  # noqa: E731
    cuts = {"every source, k = neighbours + 1 (the shipped search)": lambda n, r, d: True,
            "no right-angle variants": lambda n, r, d: not turned(n),
            "right-angle variants: k = neighbours (2)": lambda n, r, d: not turned(n) or r < 2,
            "right-angle variants: k = 1": lambda n, r, d: not turned(n) or r < 1,
            **{f"right-angle variants within {b} bits": (lambda b: lambda n, r, d: not turned(n) or d <= b)(b)
               for b in (8, 12, 16, 20)},
            "every variant (not the hash itself): k = neighbours (2)": lambda n, r, d: n.endswith(" hash") or "embedding" in n or r < 2}
    print(f"{len(pairs)} candidate pairs; the rule accepts {int(accepted.sum())} ({int((accepted & true).sum())} true "
          f"of {int(true.sum())} true candidate pairs)")
    for label, keep in cuts.items():
        kept = identical | np.array([any(keep(n, r, d) for n, (r, d) in f.items()) for f in found])
        print(f"  {label}: {int(kept.sum())} candidates; accepted true pairs lost {int((accepted & true & ~kept).sum())}, "
              f"accepted false pairs lost {int((accepted & ~true & ~kept).sum())}")
    alone = [f for f, a in zip(found, accepted & true & ~identical) if a and f and all(turned(n) for n in f)]
    print(f"accepted true pairs that only a right-angle variant finds: {len(alone)}; their rank among the variant's "
          f"neighbours: {np.bincount([min(r for r, _ in f.values()) for f in alone]).tolist() if alone else []}")


if __name__ == "__main__":
    main()
