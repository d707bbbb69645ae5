"""What a curator sees on a folder of REAL drawings, their copies and non-drawings (issue 22, "what a curator sees").

The folder (:func:`amateur_drawings.synth.uploads.real_folder.write_real_folder`): the three shipped real drawings
(``sample_data/characters/char1..3``) and 7 photos of synthetic drawings (10 originals at 384 px), each uploaded
again turned by 90, 180 and 270 degrees, by 2-10 degrees, cropped, photographed again and photographed on a screen
(70 copies), the two reference characters (``sample_data/reference_configs/characters/four_legs, six_arms``: edited
copies of char1), and 3 images of each of the upload stream's 11 out-of-domain kinds (33): 115 files. The curation
is the README's CPU config (``configs/filter/stream_cpu.yaml``) with its simulated reviewer (it sees what the pages
show, and decides by the folder's truth).

Prints, per copy transform, how many copies were found (paired with another upload of their drawing); in how many
of the 10 groups the original is the copy kept; the image page's budget, what it showed and what it left unshown;
how many non-drawings reach the manual review pages; drawings lost; and the wall time. The figures are the
quality of this tree's code: run it on two trees (or before and after a change) to compare.

    python bench/bench_curator_view.py --out runs/bench_curator_view
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def curator_figures(work: Path, truth_file: Path) -> dict:
    """The figures of a finished run in ``work`` on the folder whose truth is ``truth_file``."""
    from amateur_drawings.synth.uploads import load_truth

    truth = load_truth(truth_file)
    report = json.loads((work / "report.json").read_text())
    scores = report["scores"]
    manifest = json.loads((work / "embed" / "features" / "manifest.json").read_text())
    entries = manifest["entries"]
    label = {int(e["index"]): truth[e["file_name"]] for e in entries}
    dedup = json.loads((work / "dedup" / "retained.json").read_text())
    retained = {int(r) for r in dedup["rows"]}
    originals = {r: label[r]["drawing"] for r in label if label[r]["kind"] in ("real_drawing", "drawing")}
    kept_original = sum(1 for r in originals if r in retained)
    real = [r for r in originals if label[r]["kind"] == "real_drawing"]
    kept_as: dict[str, int] = {}
    for drawing in sorted(set(originals.values())):
        left = [r for r in retained if label[r]["drawing"] == drawing]
        for r in left:
            name = label[r]["transform"] or "original"
            kept_as[name] = kept_as.get(name, 0) + 1
    page = json.loads((work / "image_review" / "page.json").read_text())
    image_review = json.loads((work / "image_review" / "retained.json").read_text())
    review_rows = {row for batch in json.loads((work / "review" / "review.json").read_text())["batches"]
                   for row in batch["rows"]}
    non_drawings = [r for r in label if not label[r]["in_domain"]]
    return {
        "copies_found_by_transform": {k: f"{v['found']}/{v['uploads']}"
                                      for k, v in sorted(scores.get("near_duplicates_by_transform", {}).items())},
        "original_kept": f"{kept_original} of {len(originals)} groups ({sum(1 for r in real if r in retained)} of "
                         f"the {len(real)} real drawings' groups)",
        "uploads_left_per_drawing": kept_as,
        "image_page": {"shown": len(page["rows"]), "budget": page.get("max_count"),
                       "mixed_rows": page.get("num_mixed_rows"),
                       "not_shown": image_review.get("not_shown", "(not recorded)")},
        "non_drawings_in_review_pages": f"{sum(1 for r in non_drawings if r in review_rows)} of {len(non_drawings)}",
        "out_of_domain": scores.get("out_of_domain"), "near_duplicates": scores.get("near_duplicates"),
        "distinct_drawings": scores.get("distinct_drawings"),
        "funnel": [f"{s['stage']}: {s['count']}" for s in report["funnel"]["stages"]],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/bench_curator_view", help="folder for the images and the run")
    parser.add_argument("--config", default=None, help="filter config (default: configs/filter/stream_cpu.yaml)")
    parser.add_argument("--fresh", action="store_true", help="delete an earlier run's work folder first")
    args = parser.parse_args(argv)

    from amateur_drawings.config import load_config
    from amateur_drawings.synth.uploads.real_folder import write_real_folder
    from filtering import pipeline
    from filtering.config import FilterRunConfig

    out = Path(args.out)
    folder, work = out / "folder", out / "work"
    truth_file = folder / "truth.json"
    if not truth_file.exists():
        write_real_folder(folder)
    if args.fresh and work.exists():
        shutil.rmtree(work)
    config_path = args.config or str(Path(__file__).resolve().parents[1] / "configs" / "filter" / "stream_cpu.yaml")
    overrides = [f"input.images_dir={folder}", f"input.coco_file={folder / 'annotations.json'}",
                 f"input.truth_file={truth_file}", f"work_dir={work}"]
    config = load_config(config_path, FilterRunConfig, overrides).model
    start, cpu_start = time.perf_counter(), time.process_time()
    pipeline.run_all(config, progress=False)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    figures = curator_figures(work, truth_file)
    figures["seconds"] = {"wall": round(wall, 1), "cpu_this_process": round(cpu, 1)}
    figures["load_average"] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(figures, indent=1))
    (out / "figures.json").write_text(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
