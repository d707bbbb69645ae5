"""Does the photo path take the page or a drawn object for the figure? Exported models on generator pages of a seed
no build trains on (issue 20, hard negatives).

    python bench/figure_on_generator_pages.py --detector OUT/detector.onnx --pose OUT/pose.onnx \
        [--seed 1] [--num 120] [--long-side 768] [--negatives 0.25] [--score-thresholds 0.5,0.8]

Makes ``--num`` generator photos (seed ``--seed``; ``models build`` trains on seed 0) with the default generator
plus hard negatives on ``--negatives`` of the pages (a third blank, two thirds scenery only), and runs each through
the photo path (:func:`amateur_drawings.animate.pipeline.character_from_photo`: detect, choose the figure, refine its
box from its mask, pose). Prints, per page kind:

- pages without a figure (blank, scenery): the share where the path still made a figure (the page, the table or a
  drawn object taken for one; wanted: 0);
- pages with figures: the share where the figure's box meets a true figure (box IoU >= 0.5 with one), the share
  where it lies on no figure (IoU < 0.1 with every one: a drawn object, the sheet), the mean box IoU with the best
  matching figure and PCK@0.1 of the 17 joints on it (within 0.1 of the true box's longer side), and the share of
  pages the path refused ("found no figure" on a page that has one);

and beside them, from the same detections, the box before issue 20 (one box round every detection, the whole photo
when nothing was detected, so a page without a figure always got one). With ``--score-thresholds``, for each value:
what a figure threshold on the chosen detection's score would do on these pages (pages without a figure still
given one; pages with figures whose figure lies on one, kept and lost). Synthetic pages only: a check of the rule and
the training on the generator's own pages, not a real-photo figure.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np


def _iou_xywh(a, b) -> float:
    from eval.criteria import box_iou

    return box_iou(np.array([a[0], a[1], a[0] + a[2], a[1] + a[3]]), np.array([b[0], b[1], b[0] + b[2], b[1] + b[3]]))


def score_page(sample, detector, pose) -> dict:
    """One page through the photo path: what it made of it, against the page's true figures."""
    from amateur_drawings.animate.pipeline import character_from_photo, enclosing_box_xywh
    from amateur_drawings.errors import AmateurDrawingsError

    kind = sample.attributes["page_kind"]
    height, width = sample.image.shape[:2]
    detections = detector(sample.image)
    old_box = enclosing_box_xywh(detections, width, height)  # the whole photo when nothing was detected
    row = {"kind": kind, "detections": len(detections), "old_box_made_a_figure": True}
    truth = [figure.bbox_xywh for figure in sample.figures]
    row["old_box_iou"] = max((_iou_xywh(old_box, box) for box in truth), default=0.0)
    try:
        result = character_from_photo(sample.image, detector, pose)
    except AmateurDrawingsError as error:
        return {**row, "figure_made": False, "error": str(error).splitlines()[0]}
    row["figure_made"] = True
    row["score"] = next(float(c["score"]) for c in result.candidates if c["chosen"])
    if not truth:
        return row
    ious = [_iou_xywh(result.bbox_xywh, box) for box in truth]
    best = int(np.argmax(ious))
    figure = sample.figures[best]
    _, _, w, h = figure.bbox_xywh
    distance = np.linalg.norm(result.keypoints[:, :2] - figure.keypoints[:, :2], axis=1)
    return {**row, "box_iou": ious[best], "pck_0.1": float(np.mean(distance <= 0.1 * max(w, h)))}


def summarize(rows: list[dict]) -> dict[str, dict]:
    out = {}
    for kind in ("figure", "blank", "scenery"):
        group = [row for row in rows if row["kind"] == kind]
        if not group:
            continue
        if kind != "figure":
            out[kind] = {"pages": len(group), "figure_made": float(np.mean([r["figure_made"] for r in group])),
                         "old_rule_figure_made": 1.0}
            continue
        made = [r for r in group if r["figure_made"]]
        out[kind] = {
            "pages": len(group), "refused": 1.0 - len(made) / len(group),
            "on_a_figure": float(np.mean([r.get("box_iou", 0.0) >= 0.5 for r in group])),
            "on_no_figure": float(np.mean([r.get("box_iou", 0.0) < 0.1 for r in made])) if made else 0.0,
            "box_iou": float(np.mean([r.get("box_iou", 0.0) for r in group])),
            "pck_0.1": float(np.mean([r.get("pck_0.1", 0.0) for r in group])),
            "old_box_iou": float(np.mean([r["old_box_iou"] for r in group])),
            "old_on_a_figure": float(np.mean([r["old_box_iou"] >= 0.5 for r in group])),
        }
    return out


def threshold_rows(rows: list[dict], thresholds) -> list[str]:
    """What a threshold on the chosen detection's score would do to ``rows``, one line per value."""
    negatives = [r for r in rows if r["kind"] != "figure"]
    hits = [r for r in rows if r["kind"] == "figure" and r.get("box_iou", 0.0) >= 0.5]
    lines = []
    for value in thresholds:
        boxed = sum(r["figure_made"] and r["score"] >= value for r in negatives)
        kept = sum(r["score"] >= value for r in hits)
        lines.append(f"score >= {value:g}: pages without a figure given one {boxed} of {len(negatives)}; "
                     f"pages whose figure was found kept {kept} of {len(hits)}")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--detector", required=True)
    parser.add_argument("--pose", required=True)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--num", type=int, default=120)
    parser.add_argument("--long-side", type=int, default=768, help="photo long side in pixels (default 768)")
    parser.add_argument("--negatives", type=float, default=0.25, help="share of pages without a figure")
    parser.add_argument("--score-thresholds", type=lambda text: [float(v) for v in text.split(",")], default=[],
                        help="comma-separated figure thresholds on the chosen detection's score to try")
    args = parser.parse_args()
    from amateur_drawings.animate.pipeline import load_detector, load_pose
    from amateur_drawings.synth import SynthConfig, generate_sample

    config = SynthConfig.model_validate({
        "photo": {"image_long_side_px": args.long_side},
        "page": {"blank_page_prob": args.negatives / 3, "scenery_page_prob": 2 * args.negatives / 3}})
    detector, pose = load_detector(args.detector), load_pose(args.pose)
    print(f"seed {args.seed}, {args.num} pages at {args.long_side} px, negatives {args.negatives:.2f}; "
          f"detector {args.detector}; load {os.getloadavg()}")
    start = time.process_time()
    rows = [score_page(generate_sample(index, args.seed, config), detector, pose) for index in range(args.num)]
    for kind, values in summarize(rows).items():
        print(kind + ": " + ", ".join(f"{name} {value:.3f}" if isinstance(value, float) else f"{name} {value}"
                                      for name, value in values.items()))
    for line in threshold_rows(rows, args.score_thresholds):
        print(line)
    print(f"CPU {time.process_time() - start:.0f} s; load {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
