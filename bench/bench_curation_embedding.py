"""What training the curation embedding on the stream itself adds (the paper trains it on the uploads, no labels):
the README's CPU curation (``configs/filter/stream_cpu.yaml``, whose embedding is untrained: ``embed.steps: 0``)
run on one synthetic upload stream with truth, once per ``--steps`` value, in one work folder each.

The image signals (hashes, ORB, statistics) do not depend on the embedding: the first run's are copied into the
others. Each run goes through the image page (``--through image_page``: what the embedding decides about out of
domain, the k-means clusters and the per-image classifier) or to the end (``--through all``: near-duplicates too:
the embeddings propose candidate pairs). Prints per run: the embedding's training and extraction CPU seconds (this
process, torch at one thread), its label-free ``view_top1`` (the share of crops whose second augmented view is the
nearest to the first), the clusters discarded and mixed, out-of-domain precision and recall with clusters alone and
after the image page, and with ``--through all`` near-duplicate precision and recall and drawings lost.

    python bench/bench_curation_embedding.py --stream runs/stream_seed0 --num 1000 --seed 0 --steps 0,300 \\
        --work runs/bench_embedding_seed0 [--through all] [--profile held_out] [--characters DIR] [--set KEY=VALUE ...]

The stream is written first when its folder has none.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _filter_common import add_stream_arguments, ensure_stream, machine_line, stream_run_config  # noqa: E402


def run_one(config, through: str) -> dict:
    """The stages of ``config`` through ``through``; the scores against the truth and the embed stage's CPU."""
    import torch

    from filtering import pipeline
    from filtering.layout import Paths
    from filtering.scoring import score_against_truth

    torch.set_num_threads(1)
    cpu = time.process_time()
    pipeline.stage_embed(config, progress=False)
    embed_cpu = time.process_time() - cpu
    if through == "all":
        pipeline.run_all(config, progress=False)
    else:
        pipeline.stage_signals(config, progress=False)
        pipeline.stage_cluster(config, progress=False)
        pipeline.stage_apply_clusters(config)
        pipeline.stage_image_review(config)
    scores = score_against_truth(config)
    paths = Paths(config.work_dir)
    retained = json.loads((paths.cluster / "retained.json").read_text())
    record = json.loads((paths.cluster / "clustering.json").read_text())
    metrics = paths.train / "metrics.jsonl"  # the trainer's log: the last validation's view_top1
    validations = [json.loads(line) for line in metrics.read_text().splitlines() if '"val"' in line] \
        if metrics.exists() else []
    top1 = round(validations[-1]["view_top1"], 3) if validations else None
    return {"steps": config.embed.steps, "embed_cpu_s": round(embed_cpu, 1), "view_top1": top1,
            "clusters": record["num_clusters"], "discarded": len(retained["discarded_clusters"]),
            "mixed": len(retained.get("mixed_clusters", [])), "scores": scores}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_stream_arguments(parser, num=1000, seed=0, long_side_px=192, work="runs/bench_curation_embedding")
    parser.add_argument("--steps", default="0,300", help="embedding training steps, one run each (0: untrained)")
    parser.add_argument("--through", choices=("image_page", "all"), default="image_page")
    args = parser.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from filtering.layout import Paths

    stream = ensure_stream(args)
    rows, first_signals = [], None
    for steps in (int(s) for s in args.steps.split(",")):
        config = stream_run_config(args, stream, Path(args.work) / f"steps_{steps}", [f"embed.steps={steps}"])
        signals = Paths(config.work_dir).signals
        if first_signals is not None and not signals.exists():
            shutil.copytree(first_signals, signals)  # the signals do not depend on the embedding
        start = time.perf_counter()
        row = run_one(config, args.through)
        row["wall_s"] = round(time.perf_counter() - start, 1)
        first_signals = first_signals or signals
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(f"stream {stream}: {json.dumps(json.loads((stream / 'truth.json').read_text())['counts'])}")
    print(f"{'steps':>6}{'embed CPU s':>12}{'view_top1':>10}{'clusters':>9}{'disc.':>6}{'mixed':>6}"
          f"{'OOD P/R clusters':>18}{'OOD P/R':>14}{'dup P/R':>14}{'lost':>9}")
    for row in rows:
        s = row["scores"]
        c, o = s["out_of_domain_clusters_only"], s["out_of_domain"]
        d, lost = s.get("near_duplicates"), s.get("distinct_drawings")
        print(f"{row['steps']:>6}{row['embed_cpu_s']:>12}{row['view_top1'] if row['view_top1'] is not None else '-':>10}"
              f"{row['clusters']:>9}{row['discarded']:>6}{row['mixed']:>6}"
              f"{c['precision']:>9.3f}/{c['recall']:.3f}{o['precision']:>7.3f}/{o['recall']:.3f}"
              + (f"{d['precision']:>7.3f}/{d['recall']:.3f}{lost['lost']:>4} of {lost['total']}" if d else ""))
    print(machine_line(int(os.environ.get("OMP_NUM_THREADS", "1"))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
