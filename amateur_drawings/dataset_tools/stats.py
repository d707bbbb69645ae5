"""Dataset statistics: what ``amateur-drawings data stats`` and the quickstart report print."""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import numpy as np

from amateur_drawings.annotate.records import edit_counts
from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text


def _summary(values: np.ndarray) -> dict:
    if values.size == 0:
        return {"count": 0}
    q = np.percentile(values, [0, 5, 50, 95, 100])
    return {
        "count": int(values.size),
        "mean": float(values.mean()),
        "min": float(q[0]),
        "p5": float(q[1]),
        "median": float(q[2]),
        "p95": float(q[3]),
        "max": float(q[4]),
    }


def dataset_stats(dataset: CocoDataset) -> dict:
    """Counts and distributions over images, boxes, masks, keypoints and (synthetic) attributes."""
    images, annotations = dataset.images, dataset.annotations
    per_image = np.bincount(
        np.searchsorted(np.sort(images.ids), annotations.image_ids), minlength=len(images)
    ) if len(images) else np.zeros(0, dtype=np.int64)
    row_of = {int(i): r for r, i in enumerate(images.ids)}
    ann_image_rows = np.array([row_of.get(int(i), -1) for i in annotations.image_ids], dtype=np.int64)
    image_area = (images.widths * images.heights).astype(np.float64)
    boxes = annotations.bbox_xywh
    box_area = boxes[:, 2] * boxes[:, 3]
    box_fraction = box_area / image_area[ann_image_rows] if len(annotations) else np.zeros(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        aspect = boxes[:, 2] / boxes[:, 3]
    polygon_counts = np.diff(annotations.annotation_polygon_starts)
    vertices = np.diff(annotations.polygon_starts) // 2
    visibility = annotations.keypoints[annotations.has_keypoints][:, :, 2]
    keypoints = {
        name: {f"v{v}": int((visibility[:, k] == v).sum()) for v in (0, 1, 2)} for k, name in enumerate(KEYPOINT_NAMES)
    }
    attributes: dict[str, Counter] = {}
    for extra in images.extras:
        for key, value in ((extra or {}).get("attributes") or {}).items():
            if isinstance(value, dict):  # e.g. nuisances: {"blur": true, ...}
                for sub_key, sub_value in value.items():
                    attributes.setdefault(f"{key}.{sub_key}", Counter())[str(sub_value)] += 1
            elif isinstance(value, (str, bool, int)) and key not in ("seed", "index"):
                attributes.setdefault(key, Counter())[str(value)] += 1
    return {
        "source": dataset.source,
        "num_images": len(images),
        "num_annotations": len(annotations),
        "images_without_annotations": int((per_image == 0).sum()),
        "annotations_per_image": {str(k): int(v) for k, v in sorted(Counter(per_image.tolist()).items())},
        "image_width_px": _summary(images.widths.astype(np.float64)),
        "image_height_px": _summary(images.heights.astype(np.float64)),
        "bbox_area_fraction_of_image": _summary(box_fraction),
        "bbox_aspect_w_over_h": _summary(aspect[np.isfinite(aspect)]),
        "segmentation": {
            "polygon": int((polygon_counts > 0).sum()),
            "rle": len(annotations.rles),
            "none": int(((polygon_counts == 0) & ~np.isin(np.arange(len(annotations)), list(annotations.rles))).sum()),
            "multi_polygon": int((polygon_counts > 1).sum()),
        },
        "polygon_vertices": _summary(vertices.astype(np.float64)),
        "annotations_with_keypoints": int(annotations.has_keypoints.sum()),
        "keypoint_visibility": keypoints,
        "attributes": {key: dict(sorted(counter.items())) for key, counter in sorted(attributes.items())},
        # The paper's "how often were user annotations edited": `annotate` records, and the synthetic noise's.
        "edited": {key: edit_counts(annotations.extras.values(), key) for key in ("edits", "noise")},
    }


def stats_markdown(stats: dict) -> str:
    """A human-readable report of :func:`dataset_stats`."""

    def row(name: str, summary: dict) -> str:
        if not summary.get("count"):
            return f"| {name} | 0 | | | | |"
        return (
            f"| {name} | {summary['count']} | {summary['min']:.3g} | {summary['median']:.3g} | "
            f"{summary['p95']:.3g} | {summary['max']:.3g} |"
        )

    lines = [
        f"# Dataset statistics: {stats['source']}",
        "",
        f"- images: {stats['num_images']} ({stats['images_without_annotations']} without annotations)",
        f"- annotations: {stats['num_annotations']} ({stats['annotations_with_keypoints']} with keypoints)",
        "- annotations per image: " + ", ".join(f"{k}: {v}" for k, v in stats["annotations_per_image"].items()),
        "- segmentation: " + ", ".join(f"{k} {v}" for k, v in stats["segmentation"].items()),
        "",
        "| quantity | count | min | median | p95 | max |",
        "|---|---|---|---|---|---|",
        row("image width (px)", stats["image_width_px"]),
        row("image height (px)", stats["image_height_px"]),
        row("box area / image area", stats["bbox_area_fraction_of_image"]),
        row("box aspect w/h", stats["bbox_aspect_w_over_h"]),
        row("polygon vertices", stats["polygon_vertices"]),
        "",
        "## Keypoint visibility (v0 unlabelled, v1 hidden, v2 visible)",
        "",
        "| keypoint | v0 | v1 | v2 |",
        "|---|---|---|---|",
    ]
    lines += [f"| {name} | {c['v0']} | {c['v1']} | {c['v2']} |" for name, c in stats["keypoint_visibility"].items()]
    for key, what in (("edits", "corrected in `annotate`"), ("noise", "synthetic label noise")):
        counts = stats.get("edited", {}).get(key, {})
        if counts.get("reviewed"):
            lines.insert(5, f"- {what}: {counts['reviewed']} annotations, changed: " + ", ".join(
                f"{part} {counts[part]} ({100 * counts[part] / counts['reviewed']:.0f}%)"
                for part in ("bbox", "mask", "keypoints", "any")))
    if stats["attributes"]:
        lines += ["", "## Attributes", "", "| attribute | value counts |", "|---|---|"]
        for key, counts in stats["attributes"].items():
            lines.append(f"| {key} | " + ", ".join(f"{value}: {count}" for value, count in counts.items()) + " |")
    return "\n".join(lines) + "\n"


#: What :func:`write_stats` writes into its folder.
STATS_FILES = ("stats.json", "stats.md")


def write_stats(dataset: CocoDataset, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``stats.json`` and ``stats.md`` into ``out_dir``."""
    stats = dataset_stats(dataset)
    out_dir = Path(out_dir)
    return (
        atomic_write_json(out_dir / STATS_FILES[0], stats, indent=1),
        atomic_write_text(out_dir / STATS_FILES[1], stats_markdown(stats)),
    )
