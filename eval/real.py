"""The sim-to-real benchmark (issue 11, item 4): exported models on real drawings in AnimatedDrawings character folders.

A character folder holds ``char_cfg.yaml`` (the joints, texture pixels), ``mask.png`` and ``texture.png`` (the crop
of the drawing); the reference tool also writes ``image.png`` (the photo, as it resized it) and
``bounding_box.yaml`` (``left``, ``top``, ``right``, ``bottom``: where the texture lies in ``image.png``). Each
character is evaluated on up to three inputs ("views"), each through the animation path itself
(:func:`amateur_drawings.animate.pipeline.character_from_photo`: detect, one enclosing box, segment, pose):

* ``drawing``: the texture alone (the drawing cropped to the figure) as the detector's input;
* ``synthetic photo``: the texture on a larger sheet of paper (its own paper colour, feathered edges), photographed
  by the synthetic generator's camera (:mod:`amateur_drawings.synth.photo`: framing, perspective, rotation, table,
  uneven light, colour cast, shadow, blur, noise; seeded per character), so a detected box has something to be wrong
  about. The paper around the texture is synthetic; the drawing, its mask and joints are real (mapped through the
  same homography);
* ``photo``: ``image.png`` with ``bounding_box.yaml``, when the folder has them.

Per view: box IoU (the enclosing detected box against the mask's box), mask IoU (the character's mask, the one that
gets animated, against ``mask.png``), PCK@0.05 and @0.1 (a joint is correct within that fraction of max(box w, h) of
the ground-truth figure box) and the mean joint error (pixels and as that fraction) over the joints both skeletons
name: the 13 of :func:`amateur_drawings.animate.rig.keypoints_from_skeleton` (shoulders, elbows, wrists = hands,
hips, knees, ankles = feet, nose = the reference's neck). A view whose pipeline raises (no figure segmented) scores 0
on every metric and keeps the error. Outputs: ``summary.json``, ``summary.md`` and ``overlays/<character>.png``.
"""

from __future__ import annotations

import logging
import os
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from amateur_drawings.animate.character import load_character, load_character_photo
from amateur_drawings.animate.errors import CharacterError
from amateur_drawings.animate.rig import keypoints_from_skeleton
from amateur_drawings.coco.masks import mask_bbox_xywh
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.util.fileio import atomic_write_json, atomic_write_text
from amateur_drawings.synth.config import PhotoConfig
from amateur_drawings.viz.overlays import draw_figures, make_gallery, save_png
from amateur_drawings.coco.evaluation import EvaluationError
from eval.criteria import box_iou, mask_iou

logger = logging.getLogger(__name__)

DRAWING, SYNTHETIC_PHOTO, PHOTO = "drawing", "synthetic photo", "photo"
VIEWS = (DRAWING, SYNTHETIC_PHOTO, PHOTO)
PCK_FRACTIONS = (0.05, 0.1)
METRICS = ("box_iou", "mask_iou", "pck_0.05", "pck_0.1", "joint_error_px", "joint_error_fraction")
#: Measured beside them in the same run: the chosen detection's own box, and the enclosing box of every detection
#: (the pipeline's box before issue 20) with the pose model run on it.
BASELINE_METRICS = ("detected_box_iou", "enclosing_box_iou", "enclosing_pck_0.05", "enclosing_pck_0.1")
LEGEND = ("Overlays (`overlays/<character>.png`): the true figure box in purple, the predicted box and mask in teal, "
          "the predicted skeleton in colour, the true joints as white dots with a yellow line to each predicted one.")
#: The synthetic photo's long side: about a phone photo resized to the reference's 1,000 px.
SYNTHETIC_PHOTO_LONG_SIDE_PX = 1024


@dataclass(frozen=True, eq=False)
class View:
    """One input image of a character with its ground truth in that image's pixels."""

    character: str
    name: str
    image: np.ndarray  # (H, W, 3) uint8 RGB
    mask: np.ndarray  # (H, W) bool
    keypoints: np.ndarray  # (17, 3) x, y, visibility (2 where a rig joint names the keypoint)
    source: str = ""  # the image it is (a file, or how it was made)

    @property
    def box_xyxy(self) -> np.ndarray:
        return mask_box_xyxy(self.mask)


def mask_box_xyxy(mask: np.ndarray) -> np.ndarray:
    x, y, w, h = mask_bbox_xywh(mask)
    return np.array([x, y, x + w, y + h], np.float64)


def keypoint_scores(predicted_xy: np.ndarray, truth: np.ndarray, box_xyxy: np.ndarray) -> dict[str, float]:
    """PCK at :data:`PCK_FRACTIONS` of max(box w, h) and the mean error over the labelled joints of ``truth``."""
    labelled = truth[:, 2] > 0
    size = float(max(box_xyxy[2] - box_xyxy[0], box_xyxy[3] - box_xyxy[1]))
    errors = np.linalg.norm(np.asarray(predicted_xy, np.float64)[labelled] - truth[labelled, :2], axis=1)
    out = {f"pck_{fraction:g}": float(np.mean(errors <= fraction * size)) for fraction in PCK_FRACTIONS}
    out.update(joint_error_px=float(errors.mean()), joint_error_fraction=float(errors.mean() / size),
               joints=int(labelled.sum()))
    return out


# --- views --------------------------------------------------------------------------------------------------------


def _page_with_drawing(rng: np.random.Generator, texture_rgb: np.ndarray, mask: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """The texture on a sheet ``1.5-2.3`` times its size (A4-ish aspect), float32 RGB in [0, 1], and its offset."""
    height, width = mask.shape
    paper = np.median(texture_rgb[~cv2.dilate(mask.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool)],
                      axis=0) if (~mask).any() else np.full(3, 235.0)
    long_side = rng.uniform(1.5, 2.3) * max(height, width)
    page_h, page_w = (long_side, long_side / 1.414) if height >= width else (long_side / 1.414, long_side)
    page_h, page_w = int(max(page_h, height * 1.2)), int(max(page_w, width * 1.2))
    x0 = int(rng.integers(int(0.1 * (page_w - width)), int(0.9 * (page_w - width)) + 1))
    y0 = int(rng.integers(int(0.1 * (page_h - height)), int(0.9 * (page_h - height)) + 1))
    page = np.empty((page_h, page_w, 3), np.float32)
    page[:] = paper / 255.0
    # Feather the texture's rectangle into the sheet (never the figure), so its edge is not a box to find.
    ramp = max(4.0, 0.06 * min(height, width))
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    edge = np.minimum.reduce([xs + 0.5, ys + 0.5, width - 0.5 - xs, height - 0.5 - ys])
    alpha = np.clip(edge / ramp, 0.0, 1.0)
    alpha[mask] = 1.0
    window = page[y0:y0 + height, x0:x0 + width]
    window[:] = window * (1 - alpha[..., None]) + texture_rgb.astype(np.float32) / 255.0 * alpha[..., None]
    return page, np.array([x0, y0], np.float64)


def synthetic_photo(texture_rgb: np.ndarray, mask: np.ndarray, keypoints: np.ndarray, seed: int,
                    config: PhotoConfig | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A phone photo of the drawing on a sheet (see the module docstring): image, mask and keypoints in its pixels."""
    from amateur_drawings.synth.photo import choose_homography, output_size, photograph

    config = config or PhotoConfig(image_long_side_px=SYNTHETIC_PHOTO_LONG_SIDE_PX, rotation_90_prob=0.0)
    rng = np.random.default_rng(seed)
    page, offset = _page_with_drawing(rng, texture_rgb, mask)
    page_h, page_w = page.shape[:2]
    out_size = output_size(rng, config, portrait=page_h >= page_w)
    box = mask_box_xyxy(mask) + np.tile(offset, 2)
    framing = config.framing_weights.sample(rng)
    homography, _ = choose_homography(rng, config, (page_w, page_h), out_size, framing, box)
    image, _ = photograph(rng, config, page, homography, out_size)
    page_mask = np.zeros((page_h, page_w), np.uint8)
    page_mask[int(offset[1]):int(offset[1]) + mask.shape[0], int(offset[0]):int(offset[0]) + mask.shape[1]] = mask
    warped = cv2.warpPerspective(page_mask * 255, homography, out_size, flags=cv2.INTER_LINEAR) >= 128
    points = cv2.perspectiveTransform((keypoints[:, :2] + offset).reshape(-1, 1, 2), homography).reshape(-1, 2)
    moved = keypoints.copy()
    moved[:, :2] = np.where(keypoints[:, 2:] > 0, points, 0.0)
    return np.round(image * 255).astype(np.uint8), warped, moved


def _photo_view(folder: Path, texture: np.ndarray, mask: np.ndarray, keypoints: np.ndarray) -> View | None:
    try:
        photo = load_character_photo(folder, texture)
    except CharacterError as error:
        raise EvaluationError(str(error)) from None
    if photo is None:
        return None
    full, moved = photo.place_mask(mask), photo.place_keypoints(keypoints)
    logger.info("%s: texture at (%.0f, %.0f) x%.3f in %s (%s, match %.2f)", folder.name, photo.x, photo.y,
                photo.scale, photo.path.name, photo.frame, photo.match)
    return View(folder.name, PHOTO, photo.image, full, moved, source=f"{photo.path.name} ({photo.frame})")


def character_views(folder: str | os.PathLike, views: Sequence[str] = VIEWS, seed: int = 0,
                    failures: list[dict] | None = None) -> list[View]:
    """The views of one character folder (``photo`` only when the folder has ``image.png`` or
    ``original_img.png``). A photo whose texture cannot be placed raises :class:`EvaluationError`, or, with
    ``failures`` given, is appended there (``character``, ``view``, ``error``) so the other views still count."""
    folder = Path(folder)
    unknown = sorted(set(views) - set(VIEWS))
    if unknown:
        raise EvaluationError(f"unknown views {unknown} (choices: {', '.join(VIEWS)})")
    character = load_character(folder)
    # A texture with transparency is seen as printed on white paper (the shipped ones are opaque).
    alpha = character.texture[..., 3:].astype(np.float32) / 255.0
    texture = np.round(character.texture[..., :3] * alpha + 255.0 * (1.0 - alpha)).astype(np.uint8)
    keypoints = keypoints_from_skeleton(character.skeleton)
    out = []
    if DRAWING in views:
        out.append(View(folder.name, DRAWING, texture, character.mask, keypoints, source="texture.png"))
    if SYNTHETIC_PHOTO in views:
        image, mask, moved = synthetic_photo(texture, character.mask, keypoints,
                                             seed=zlib.crc32(f"{seed}:{folder.name}".encode()))
        out.append(View(folder.name, SYNTHETIC_PHOTO, image, mask, moved,
                        source=f"texture.png on a synthetic sheet and camera (seed {seed})"))
    if PHOTO in views:
        try:
            photo = _photo_view(folder, texture, character.mask, keypoints)
        except EvaluationError as error:
            if failures is None:
                raise
            failures.append({"character": folder.name, "view": PHOTO, "error": str(error)})
            photo = None
        if photo is not None:
            out.append(photo)
    return out


# --- models and scoring -----------------------------------------------------------------------------------------------


def load_models(detector_path: str | os.PathLike, pose_path: str | os.PathLike, flip_test: bool | None = None):
    """The animation path's predictors (the one place this module builds them); ``flip_test`` None: as the pose
    model's metadata says (what ``animate`` does), else on or off."""
    from amateur_drawings.animate.pipeline import load_detector, load_pose

    detector, pose = load_detector(detector_path), load_pose(pose_path)
    if flip_test is not None:
        pose.flip_test = bool(flip_test)
    return detector, pose


def predict_character(image: np.ndarray, models, segmentation: str):
    """What ``amateur-drawings animate PHOTO`` computes before rigging: a ``PhotoResult``."""
    from amateur_drawings.animate.pipeline import character_from_photo

    detector, pose = models
    return character_from_photo(image, detector, pose, segmentation=segmentation)  # type: ignore[arg-type]


def _mask_in_image(result, shape: tuple[int, int]) -> np.ndarray:
    """The character's mask (crop pixels) back in the image: the crop starts at the floor of the box's corner."""
    full = np.zeros(shape, bool)
    x0, y0 = (max(0, int(np.floor(v))) for v in result.bbox_xywh[:2])
    mask = result.character.mask
    full[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]] = mask[:shape[0] - y0, :shape[1] - x0]
    return full


@dataclass(frozen=True, eq=False)
class ViewScore:
    view: View
    metrics: dict
    box_xyxy: np.ndarray | None = None
    mask: np.ndarray | None = None
    keypoints: np.ndarray | None = None


def _box_xyxy(box_xywh) -> np.ndarray:
    x, y, w, h = (float(v) for v in box_xywh)
    return np.array([x, y, x + w, y + h])


def score_view(view: View, models, segmentation: str = "image") -> ViewScore:
    """The animation path on one view. ``box_iou`` and the joints are those of the box the pipeline uses (the figure
    mask's, issue 20); ``detected_box_iou`` is the chosen detection's box, and ``enclosing_*`` the one box round every
    detection that the pipeline used before (its pose run again on that box), measured in the same run."""
    record = {"character": view.character, "view": view.name, "source": view.source,
              "size_wh": [view.image.shape[1], view.image.shape[0]]}
    truth_box = view.box_xyxy
    try:
        result = predict_character(view.image, models, segmentation)
    except AmateurDrawingsError as error:
        record.update({name: 0.0 for name in METRICS if not name.startswith("joint_error")},
                      joint_error_px=None, joint_error_fraction=None, error=str(error))
        return ViewScore(view, record)
    box = _box_xyxy(result.bbox_xywh)
    mask = _mask_in_image(result, view.mask.shape)
    record.update(box_iou=box_iou(box, truth_box), mask_iou=mask_iou(mask, view.mask),
                  detections=int(result.num_detections), box_source=result.box_source,
                  detector_score=next(float(c["score"]) for c in result.candidates if c["chosen"]),
                  box_xywh=[round(float(v), 1) for v in result.bbox_xywh])
    record.update(keypoint_scores(result.keypoints[:, :2], view.keypoints, truth_box))
    if result.detected_box_xywh is not None:
        record["detected_box_iou"] = box_iou(_box_xyxy(result.detected_box_xywh), truth_box)
    if result.enclosing_box_xywh is not None:
        _, pose = models
        enclosing = keypoint_scores(pose(view.image, result.enclosing_box_xywh)[:, :2], view.keypoints, truth_box)
        record.update(enclosing_box_iou=box_iou(_box_xyxy(result.enclosing_box_xywh), truth_box),
                      **{f"enclosing_{name}": enclosing[name] for name in ("pck_0.05", "pck_0.1")})
    return ViewScore(view, record, box, mask, result.keypoints)


def overlay(score: ViewScore) -> np.ndarray:
    """The view with the prediction (mask, box, skeleton) and the ground truth (box and white joints, a yellow line
    from each to its predicted joint)."""
    view = score.view
    boxes = [view.box_xyxy] + ([score.box_xyxy] if score.box_xyxy is not None else [])
    masks = np.stack([np.zeros_like(view.mask)] + ([score.mask] if score.mask is not None else []))
    keypoints = None if score.keypoints is None else score.keypoints[None].copy()
    if keypoints is not None:
        keypoints[0, :, 2] = view.keypoints[:, 2]  # draw the joints that are scored
    canvas = draw_figures(view.image, np.stack(boxes), masks, keypoints)
    line = max(1, round(2 * max(canvas.shape[:2]) / 512))
    for index in np.flatnonzero(view.keypoints[:, 2] > 0):
        truth = tuple(int(round(v)) for v in view.keypoints[index, :2])
        if score.keypoints is not None:
            predicted = tuple(int(round(v)) for v in score.keypoints[index, :2])
            cv2.line(canvas, truth, predicted, (255, 220, 0), line, cv2.LINE_AA)
        cv2.circle(canvas, truth, 2 * line + 1, (0, 0, 0), -1, cv2.LINE_AA)
        cv2.circle(canvas, truth, 2 * line, (255, 255, 255), -1, cv2.LINE_AA)
    return canvas


def _caption(record: dict) -> str:
    text = f"{record['character']} {record['view']}: box IoU {record['box_iou']:.2f}, mask IoU " \
           f"{record['mask_iou']:.2f}, PCK@0.1 {record['pck_0.1']:.2f}"
    return text + (f"\nfailed: {record['error']}" if "error" in record else "")


# --- the benchmark ----------------------------------------------------------------------------------------------------


def _means(records: list[dict]) -> dict[str, dict]:
    out = {}
    for view in VIEWS:
        rows = [r for r in records if r["view"] == view]
        if not rows:
            continue
        means = {}
        for name in METRICS + BASELINE_METRICS:
            values = [r[name] for r in rows if r.get(name) is not None]
            means[name] = float(np.mean(values)) if values else None
        out[view] = {"characters": len(rows), "failed": sum("error" in r for r in rows), **means}
    return out


def _cell(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def summary_markdown(summary: dict) -> str:
    """The per-character table and the per-view means; then, measured in the same run, the boxes before the
    mask refined them (the chosen detection's, and the enclosing box of every detection with its PCK)."""
    header = "| character | input | box IoU | mask IoU | PCK@0.05 | PCK@0.1 | joint error (px) | joint error / size |"
    lines = [header, "|" + "---|" * 8]
    for record in summary["records"]:
        note = " (failed)" if "error" in record else ""
        lines.append(f"| {record['character']} | {record['view']}{note} | "
                     + " | ".join(_cell(record.get(name)) for name in METRICS) + " |")
    for view, means in summary["means"].items():
        lines.append(f"| **mean** ({means['characters']}) | {view} | "
                     + " | ".join(_cell(means.get(name)) for name in METRICS) + " |")
    lines += ["", "Boxes (same run): the pipeline's (the figure mask's), the chosen detection's, and the enclosing "
              "box of every detection (the pipeline's box before issue 20) with the pose model run on it; and the "
              "image each row was measured on.", "",
              "| character | input | box IoU (used) | detected box IoU | enclosing box IoU | enclosing PCK@0.1 | "
              "PCK@0.1 (used) | image |", "|" + "---|" * 8]
    for record in summary["records"]:
        lines.append(f"| {record['character']} | {record['view']} | {_cell(record.get('box_iou'))} | "
                     f"{_cell(record.get('detected_box_iou'))} | {_cell(record.get('enclosing_box_iou'))} | "
                     f"{_cell(record.get('enclosing_pck_0.1'))} | {_cell(record.get('pck_0.1'))} | "
                     f"{record.get('source') or record.get('error', '')} |")
    for view, means in summary["means"].items():
        lines.append(f"| **mean** ({means['characters']}) | {view} | {_cell(means.get('box_iou'))} | "
                     f"{_cell(means.get('detected_box_iou'))} | {_cell(means.get('enclosing_box_iou'))} | "
                     f"{_cell(means.get('enclosing_pck_0.1'))} | {_cell(means.get('pck_0.1'))} | |")
    return "\n".join(lines) + "\n"


def evaluate_real(
    character_dirs: Sequence[str | os.PathLike],
    detector: str | os.PathLike,
    pose: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    *,
    segmentation: str = "image",
    views: Sequence[str] = VIEWS,
    seed: int = 0,
    flip_test: bool | None = None,
) -> dict:
    """Score ``detector`` + ``pose`` on every character folder; writes the outputs under ``out_dir`` when given and
    returns the summary (``records``: one dict per character and view; ``means``: per view). ``flip_test``: see
    :func:`load_models`."""
    if not character_dirs:
        raise EvaluationError("eval real: give at least one character folder")
    models = load_models(detector, pose, flip_test)
    records, overlays = [], []
    for folder in character_dirs:
        tiles, captions, failures = [], [], []
        for view in character_views(folder, views, seed, failures):
            score = score_view(view, models, segmentation)
            records.append(score.metrics)
            tiles.append(overlay(score))
            captions.append(_caption(score.metrics))
        for failure in failures:  # a view that could not be built counts as failed, the run goes on
            logger.warning("eval real: %s", failure["error"])
            records.append({**failure, **{name: 0.0 for name in METRICS if not name.startswith("joint_error")},
                            "joint_error_px": None, "joint_error_fraction": None})
        if tiles:
            overlays.append((Path(folder).name, tiles, captions))
    summary = {"detector": str(detector), "pose": str(pose), "segmentation": segmentation, "seed": seed,
               "flip_test": models[1].flip_test,
               "views": list(views), "joints": "the 13 COCO keypoints a reference rig names "
               "(nose = neck, wrists = hands, ankles = feet)", "records": records, "means": _means(records)}
    if out_dir is not None:
        out = Path(out_dir)
        (out / "overlays").mkdir(parents=True, exist_ok=True)
        for name, tiles, captions in overlays:
            save_png(out / "overlays" / f"{name}.png", make_gallery(tiles, captions, columns=len(tiles), tile_size=384))
        atomic_write_json(out / "summary.json", summary, indent=1)
        atomic_write_text(out / "summary.md", f"# eval real: {Path(detector).name} + {Path(pose).name} "
                          f"(segmentation: {segmentation})\n\n" + summary_markdown(summary) + f"\n{LEGEND}\n")
    return summary
