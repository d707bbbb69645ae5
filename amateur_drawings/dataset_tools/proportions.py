"""Figure proportions, joint angles, box and mask statistics of a COCO keypoint file, and two files side by side.

This is what ``amateur-drawings data compare REAL.json OTHER.json`` prints and plots: a user with the real
Amateur Drawings annotations checks (and tunes) the synthetic generator with it.

Lengths are relative to the figure's *torso*, the distance from the mid-shoulder to the mid-hip (so they do not
depend on how large the figure is drawn). A length counts only where both of its keypoints are labelled (v > 0);
left and right limbs are pooled (two values per figure). Angles are in degrees: elbow and knee are the inner angle
at the joint (180 = straight); shoulder and hip are measured from "down the torso" (mid-shoulder to mid-hip): 0 = the
arm hangs along the body or the leg points straight down, 90 = the arm is held out sideways, 180 = raised.
"""

from __future__ import annotations

import html
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from amateur_drawings.coco.dataset import CocoDataset
from amateur_drawings.coco.masks import rle_to_mask
from amateur_drawings.coco.schema import KEYPOINT_NAMES
from amateur_drawings.errors import AnnotationError
from amateur_drawings.util.fileio import atomic_write_bytes, atomic_write_json, atomic_write_text
from amateur_drawings.viz.webpage import csp_meta

_K = {name: i for i, name in enumerate(KEYPOINT_NAMES)}

#: A proportion counts as matching when the two medians differ by less than this (``ratio`` in [1/1.25, 1.25]).
MATCH_TOLERANCE = 0.25


@dataclass(frozen=True)
class Statistic:
    key: str
    label: str
    group: str  # "proportion", "angle", "box", "mask", "visibility", "image"
    unit: str = ""


def _limb_stats() -> list[Statistic]:
    return [
        Statistic("upper_arm", "upper arm / torso", "proportion"),
        Statistic("forearm", "forearm / torso", "proportion"),
        Statistic("thigh", "thigh / torso", "proportion"),
        Statistic("shin", "shin / torso", "proportion"),
        Statistic("shoulder_width", "shoulder width / torso", "proportion"),
        Statistic("hip_width", "hip width / torso", "proportion"),
        Statistic("nose_to_mid_shoulder", "nose to mid-shoulder / torso", "proportion"),
        # The real dataset's medians (issue 20) give the nose's distance to the left shoulder.
        Statistic("nose_to_left_shoulder", "nose to left shoulder / torso", "proportion"),
        Statistic("head_width_ears", "head width (ear to ear) / torso", "proportion"),
        Statistic("eye_distance", "eye to eye / torso", "proportion"),
    ]


STATISTICS: tuple[Statistic, ...] = tuple(_limb_stats() + [
    Statistic("torso_over_box_height", "torso / box height", "proportion"),
    Statistic("elbow_angle", "elbow angle", "angle", "deg"),
    Statistic("knee_angle", "knee angle", "angle", "deg"),
    Statistic("shoulder_angle", "shoulder angle (0 = arm down)", "angle", "deg"),
    Statistic("hip_angle", "hip angle (0 = leg down)", "angle", "deg"),
    Statistic("box_aspect", "box aspect w/h", "box"),
    Statistic("box_area_fraction", "box area / image area", "box"),
    Statistic("box_height_fraction", "box height / image height", "box"),
    Statistic("mask_fill", "mask area / box area", "mask"),
    Statistic("keypoints_labelled", "labelled keypoints (v>0) per figure", "visibility"),
    Statistic("keypoints_visible", "visible keypoints (v=2) per figure", "visibility"),
    Statistic("image_width", "image width", "image", "px"),
    Statistic("image_height", "image height", "image", "px"),
    Statistic("image_aspect", "image aspect w/h", "image"),
])
_BY_KEY = {s.key: s for s in STATISTICS}

#: Pairs of keypoints whose distance (over the torso) is a limb statistic; both sides pooled.
_LIMBS = {
    "upper_arm": ("shoulder", "elbow"), "forearm": ("elbow", "wrist"),
    "thigh": ("hip", "knee"), "shin": ("knee", "ankle"),
}
_WIDTHS = {
    "shoulder_width": ("left_shoulder", "right_shoulder"), "hip_width": ("left_hip", "right_hip"),
    "head_width_ears": ("left_ear", "right_ear"), "eye_distance": ("left_eye", "right_eye"),
}


def _angle_deg(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Angle between the rows of ``u`` and ``v`` in degrees (NaN where either is zero)."""
    nu, nv = np.linalg.norm(u, axis=-1), np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.sum(u * v, axis=-1) / (nu * nv)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _polygon_area(coords: np.ndarray) -> float:
    x, y = coords[0::2], coords[1::2]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def mask_areas(dataset: CocoDataset) -> np.ndarray:
    """Segmentation area of each annotation (polygons: shoelace sum; RLE: decoded pixels; none: NaN)."""
    table = dataset.annotations
    areas = np.full(len(table), np.nan)
    for row in range(len(table)):
        if row in table.rles:
            areas[row] = float(rle_to_mask(table.rles[row]).sum())
            continue
        polygons = table.polygons(row)
        if polygons:
            areas[row] = sum(_polygon_area(p) for p in polygons if len(p) >= 6)
    return areas


def measure(dataset: CocoDataset, source: str | None = None) -> dict[str, np.ndarray]:
    """Every statistic of :data:`STATISTICS` as a 1-D array of values (NaN-free; may be empty).

    Raises :class:`AnnotationError` naming the file when no annotation has keypoints."""
    source = source or dataset.source
    table, images = dataset.annotations, dataset.images
    if not len(table) or not table.has_keypoints.any():
        raise AnnotationError(f"{source}: no annotation has keypoints (data compare needs COCO keypoint "
                              f"annotations: 'keypoints' with 17 x, y, v triples)")
    row_of = {int(i): r for r, i in enumerate(images.ids)}
    image_rows = np.array([row_of[int(i)] for i in table.image_ids], dtype=np.int64)
    values = keypoint_statistics(table.keypoints[table.has_keypoints], table.bbox_xywh[table.has_keypoints, 3])
    all_boxes, all_rows = table.bbox_xywh, image_rows
    widths, heights = images.widths.astype(np.float64), images.heights.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        values["box_aspect"] = all_boxes[:, 2] / all_boxes[:, 3]
        values["box_area_fraction"] = all_boxes[:, 2] * all_boxes[:, 3] / (widths * heights)[all_rows]
        values["box_height_fraction"] = all_boxes[:, 3] / heights[all_rows]
        values["mask_fill"] = mask_areas(dataset) / (all_boxes[:, 2] * all_boxes[:, 3])
    values["image_width"], values["image_height"] = widths, heights
    values["image_aspect"] = widths / heights
    return {key: v[np.isfinite(v)] for key, v in values.items()}


def keypoint_statistics(kp: np.ndarray, box_heights: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The keypoint statistics (proportions, angles, visibility) of ``(N, 17, 3)`` keypoints; may hold NaN.
    ``box_heights`` (N,) gives ``torso_over_box_height``."""
    kp = np.asarray(kp, dtype=np.float64).reshape(-1, len(KEYPOINT_NAMES), 3)
    labelled = kp[:, :, 2] > 0
    xy = np.where(labelled[..., None], kp[:, :, :2], np.nan)

    def point(name: str) -> np.ndarray:
        return xy[:, _K[name]]

    mid_shoulder = (point("left_shoulder") + point("right_shoulder")) / 2
    mid_hip = (point("left_hip") + point("right_hip")) / 2
    torso = np.linalg.norm(mid_shoulder - mid_hip, axis=1)
    torso = np.where(torso > 1e-6, torso, np.nan)
    down = mid_hip - mid_shoulder  # the torso's "down"

    values: dict[str, np.ndarray] = {}
    for key, (a, b) in _LIMBS.items():
        values[key] = np.concatenate([np.linalg.norm(point(f"{side}_{a}") - point(f"{side}_{b}"), axis=1) / torso
                                      for side in ("left", "right")])
    for key, (a, b) in _WIDTHS.items():
        values[key] = np.linalg.norm(point(a) - point(b), axis=1) / torso
    values["nose_to_mid_shoulder"] = np.linalg.norm(point("nose") - mid_shoulder, axis=1) / torso
    values["nose_to_left_shoulder"] = np.linalg.norm(point("nose") - point("left_shoulder"), axis=1) / torso
    if box_heights is not None:
        values["torso_over_box_height"] = torso / np.asarray(box_heights, dtype=np.float64)
    elbow, knee, shoulder, hip = [], [], [], []
    for side in ("left", "right"):
        s, e, w = point(f"{side}_shoulder"), point(f"{side}_elbow"), point(f"{side}_wrist")
        h, k, a = point(f"{side}_hip"), point(f"{side}_knee"), point(f"{side}_ankle")
        elbow.append(_angle_deg(s - e, w - e))
        knee.append(_angle_deg(h - k, a - k))
        shoulder.append(_angle_deg(down, e - s))
        hip.append(_angle_deg(down, k - h))
    values["elbow_angle"], values["knee_angle"] = np.concatenate(elbow), np.concatenate(knee)
    values["shoulder_angle"], values["hip_angle"] = np.concatenate(shoulder), np.concatenate(hip)
    values["keypoints_labelled"] = labelled.sum(axis=1).astype(np.float64)
    values["keypoints_visible"] = (kp[:, :, 2] == 2).sum(axis=1).astype(np.float64)
    for k in range(len(KEYPOINT_NAMES)):
        values[f"labelled_{KEYPOINT_NAMES[k]}"] = labelled[:, k].astype(np.float64)
    return values


def _labelled_stats() -> list[Statistic]:
    return [Statistic(f"labelled_{name}", f"{name} labelled (rate)", "visibility") for name in KEYPOINT_NAMES]


def all_statistics() -> tuple[Statistic, ...]:
    return STATISTICS + tuple(_labelled_stats())


def _center(values: np.ndarray, stat: Statistic) -> float | None:
    if not values.size:
        return None
    if stat.key.startswith("labelled_"):
        return float(values.mean())  # a rate: the share of figures with that keypoint labelled
    return float(np.median(values))


def compare(real: dict[str, np.ndarray], other: dict[str, np.ndarray]) -> list[dict]:
    """One row per statistic: each side's count, median (rates: mean), p10/p90 and ``ratio`` = other / real."""
    rows = []
    for stat in all_statistics():
        a, b = real.get(stat.key, np.zeros(0)), other.get(stat.key, np.zeros(0))
        ca, cb = _center(a, stat), _center(b, stat)
        ratio = None if ca is None or cb is None or abs(ca) < 1e-12 else cb / ca
        row = {"key": stat.key, "label": stat.label, "group": stat.group, "unit": stat.unit,
               "real_count": int(a.size), "other_count": int(b.size), "real_median": ca, "other_median": cb,
               "ratio": ratio}
        for name, v in (("real", a), ("other", b)):
            row[f"{name}_p10"], row[f"{name}_p90"] = (
                (float(np.percentile(v, 10)), float(np.percentile(v, 90))) if v.size else (None, None))
        if stat.group == "proportion":
            row["within_tolerance"] = None if ratio is None else bool(abs(np.log(ratio)) <= np.log(1 + MATCH_TOLERANCE))
        rows.append(row)
    return rows


def load_medians(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], str, int | None]:
    """A table of medians (YAML: ``name``, ``count``, ``medians: {statistic key: value}``, as
    ``amateur_drawings/sample_data/real_dataset_medians.yaml``) as :func:`measure`'s values (one value per
    statistic), its name and its count. Raises :class:`AnnotationError` naming the file and the bad field."""
    from amateur_drawings.config.loader import read_yaml_file
    from amateur_drawings.errors import ConfigError

    path = Path(path)
    try:
        table = read_yaml_file(path)
    except ConfigError as error:
        raise AnnotationError(f"cannot read the table of medians: {error}") from None
    medians = table.get("medians") if isinstance(table, dict) else None
    if not isinstance(medians, dict) or not medians:
        raise AnnotationError(f"{path}: medians: expected a mapping of statistic names to numbers")
    values = {}
    for key, value in medians.items():
        if key not in _BY_KEY:
            raise AnnotationError(f"{path}: medians.{key}: not a statistic (choices: {', '.join(_BY_KEY)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise AnnotationError(f"{path}: medians.{key}: expected a finite number, got {value!r}")
        values[key] = np.array([float(value)])
    count = table.get("count")
    return values, str(table.get("name") or path.stem), count if isinstance(count, int) else None


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}g}"


def _cells(row: dict) -> tuple[str, str, str, str, bool | None]:
    """One row's cells, as both the Markdown table and the page show them: statistic (with its unit), each side's
    median (n), the ratio, and whether a proportion is within the tolerance (None: not a proportion, or no ratio)."""
    unit = f" ({row['unit']})" if row["unit"] else ""
    within = row.get("within_tolerance") if row["group"] == "proportion" else None
    return (row["label"] + unit, f"{_fmt(row['real_median'])} ({row['real_count']})",
            f"{_fmt(row['other_median'])} ({row['other_count']})", _fmt(row["ratio"]), within)


def _heading(real_name: str, other_name: str) -> tuple[str, str]:
    """The title of a comparison and the sentence on what its ratio and proportions are."""
    return (f"{other_name} against {real_name}",
            f"Ratio = {other_name} / {real_name}; proportions are relative to the torso (mid-shoulder to mid-hip); "
            f"rates are means.")


def compare_markdown(rows: list[dict], real_name: str, other_name: str, groups: tuple[str, ...] | None = None) -> str:
    """The comparison table in Markdown (``groups`` limits it to some statistic groups)."""
    lines = [f"| statistic | {real_name} median (n) | {other_name} median (n) | ratio | within 25% |",
             "|---|---|---|---|---|"]
    for row in rows:
        if groups and row["group"] not in groups:
            continue
        *cells, within = _cells(row)
        lines.append("| " + " | ".join(cells + [{True: "yes", False: "**no**", None: ""}[within]]) + " |")
    return "\n".join(lines) + "\n"


def summary_line(rows: list[dict]) -> str:
    proportions = [r for r in rows if r["group"] == "proportion" and r.get("within_tolerance") is not None]
    off = [r["label"] for r in proportions if not r["within_tolerance"]]
    text = f"{len(proportions) - len(off)}/{len(proportions)} proportions within {MATCH_TOLERANCE:.0%}"
    return text + (f"; off: {', '.join(off)}" if off else "")


def histogram_png(real: np.ndarray, other: np.ndarray, stat: Statistic, real_name: str, other_name: str,
                  size: tuple[int, int] = (420, 250)) -> bytes:
    """Two normalised histograms of one statistic on shared bins, as PNG bytes (OpenCV; no matplotlib)."""
    import cv2

    from amateur_drawings.viz.plots import BLACK, FONT, GREY

    width, height = size
    image = np.full((height, width, 3), 255, np.uint8)
    left, top, right, bottom = 40, 34, width - 12, height - 36
    # Each side's 2nd-98th percentiles, so that a long tail on one side does not squash the other; values
    # outside fall into the end bins.
    ranges = [np.percentile(v, [2, 98]) for v in (real, other) if v.size]
    low, high = (min(r[0] for r in ranges), max(r[1] for r in ranges)) if ranges else (0.0, 1.0)
    if high - low < 1e-9:
        low, high = low - 0.5, high + 0.5
    edges = np.linspace(low, high, 21)
    colours = {"real": (200, 120, 30), "other": (40, 110, 230)}  # BGR: blue-ish real, orange other
    histograms = {}
    for name, values in (("real", real), ("other", other)):
        counts, _ = np.histogram(np.clip(values, low, high), bins=edges)
        histograms[name] = counts / max(1, counts.sum())
    peak = max(0.05, max(float(h.max()) if h.size else 0.0 for h in histograms.values()))
    for tick in np.linspace(0, peak, 5):
        y = int(bottom - tick / peak * (bottom - top))
        cv2.line(image, (left, y), (right, y), GREY, 1)
        cv2.putText(image, f"{tick:.2f}", (2, y + 4), FONT, 0.33, BLACK, 1, cv2.LINE_AA)
    bin_px = (right - left) / (len(edges) - 1)
    for offset, name in ((0.1, "real"), (0.5, "other")):
        for i, share in enumerate(histograms[name]):
            x0 = int(left + (i + offset) * bin_px)
            y0 = int(bottom - share / peak * (bottom - top))
            cv2.rectangle(image, (x0, y0), (int(x0 + 0.4 * bin_px), bottom), colours[name], -1)
        median = np.median(real if name == "real" else other) if (real if name == "real" else other).size else None
        if median is not None:
            x = int(left + (np.clip(median, low, high) - low) / (high - low) * (right - left))
            cv2.line(image, (x, top), (x, bottom), colours[name], 2)
    cv2.rectangle(image, (left, top), (right, bottom), BLACK, 1)
    for i in (0, 10, 20):
        x = int(left + i * bin_px)
        cv2.putText(image, f"{edges[i]:.3g}", (max(0, x - 14), bottom + 16), FONT, 0.36, BLACK, 1, cv2.LINE_AA)
    title = stat.label + (f" ({stat.unit})" if stat.unit else "")
    cv2.putText(image, title[:48], (left, 14), FONT, 0.45, BLACK, 1, cv2.LINE_AA)
    legend = [(f"{real_name[:18]} n={real.size}", colours["real"]), (f"{other_name[:18]} n={other.size}", colours["other"])]
    for i, (text, colour) in enumerate(legend):
        x = left + i * (width - left) // 2
        cv2.rectangle(image, (x, 20), (x + 10, 30), colour, -1)
        cv2.putText(image, text, (x + 14, 29), FONT, 0.36, BLACK, 1, cv2.LINE_AA)
    cv2.putText(image, "share of values; lines: medians", (left, height - 6), FONT, 0.33, BLACK, 1, cv2.LINE_AA)
    ok, encoded = cv2.imencode(".png", image)
    return encoded.tobytes()


def compare_html(rows: list[dict], real_name: str, other_name: str, plots: dict[str, str]) -> str:
    """A self-contained page: the table and the histograms (``plots``: statistic key -> PNG file name)."""
    e = html.escape
    title, ratio_sentence = _heading(real_name, other_name)
    head = (f"<tr><th>statistic</th><th>{e(real_name)} median (n)</th><th>{e(other_name)} median (n)</th>"
            f"<th>ratio</th><th>within 25%</th></tr>")
    body = []
    for row in rows:
        *cells, within = _cells(row)
        css = ' class="off"' if within is False else ""
        cells.append({True: "yes", False: "no", None: ""}[within])
        body.append(f"<tr{css}>" + "".join(f"<td>{e(cell)}</td>" for cell in cells) + "</tr>")
    figures = "".join(f'<figure><img src="{e(name)}" alt="{e(_BY_KEY[key].label if key in _BY_KEY else key)}">'
                      f"</figure>" for key, name in plots.items())
    return (f"<!doctype html><html><head><meta charset='utf-8'>{csp_meta()}<title>data compare</title><style>"
            "body{font-family:sans-serif;margin:20px}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:3px 8px}tr.off td{background:#fde2e2}figure{display:inline-block;margin:4px}</style></head>"
            f"<body><h1>{e(title)}</h1><p>{e(summary_line(rows))}. {e(ratio_sentence)}</p><table>{head}{''.join(body)}</table><h2>Histograms</h2>{figures}</body></html>\n")


#: The report files of a comparison (with ``hist_<statistic>.png``).
COMPARE_FILES = ("compare.json", "compare.md", "compare.html")


def write_comparison(real: dict[str, np.ndarray], other: dict[str, np.ndarray], out_dir: str | os.PathLike,
                     real_name: str, other_name: str, sources: dict | None = None) -> dict[str, Path]:
    """Write ``compare.json``, ``compare.md``, ``compare.html`` and ``hist_<statistic>.png`` into ``out_dir``."""
    out_dir = Path(out_dir)
    rows = compare(real, other)
    plots = {}
    for stat in STATISTICS:
        a, b = real.get(stat.key, np.zeros(0)), other.get(stat.key, np.zeros(0))
        if not a.size and not b.size:
            continue
        name = f"hist_{stat.key}.png"
        atomic_write_bytes(out_dir / name, histogram_png(a, b, stat, real_name, other_name))
        plots[stat.key] = name
    record = {"real": real_name, "other": other_name, "sources": sources or {}, "tolerance": MATCH_TOLERANCE,
              "summary": summary_line(rows), "statistics": rows}
    title, ratio_sentence = _heading(real_name, other_name)
    markdown = f"# {title}\n\n{summary_line(rows)}. {ratio_sentence}\n\n" + compare_markdown(rows, real_name, other_name)
    return {
        "json": atomic_write_json(out_dir / COMPARE_FILES[0], record, indent=1),
        "markdown": atomic_write_text(out_dir / COMPARE_FILES[1], markdown),
        "html": atomic_write_text(out_dir / COMPARE_FILES[2], compare_html(rows, real_name, other_name, plots)),
    }
