"""A synthetic upload stream with ground truth, so the curation funnel can be scored.

The paper's raw collection was 1.7M uploads to the public demo: drawings, but also photographs, pages of text,
logos, faces, and the same drawing uploaded again and again (Amateur Drawing Dataset section). This module writes
such a collection at small scale:

- in-domain drawings: :func:`amateur_drawings.synth.generate_sample`;
- out-of-domain images: photo-like textures, pages of text, logos and faces (drawn here with OpenCV);
- near-duplicates: a drawing "photographed again": another perspective, light, crop and JPEG compression;
- a few unreadable files (truncated JPEGs), which every stage must report and skip.

Layout: ``OUT/images/NNNNNN.jpg``, ``OUT/annotations.json`` (COCO: the box each uploader drew, as the demo asked
for one; the paper embeds these box crops) and ``OUT/truth.json`` (one record per file, see :func:`plan_stream`). The file
order is shuffled so duplicates are not neighbours. Deterministic per seed; an interrupted call resumes.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from amateur_drawings.fileio import atomic_write_bytes, atomic_write_json
from amateur_drawings.synth import SynthConfig, generate_sample
from amateur_drawings.synth.photo import table_texture

logger = logging.getLogger(__name__)

TRUTH_FILE = "truth.json"
ANNOTATIONS_FILE = "annotations.json"  # COCO, one uploader-drawn box per image (the paper embeds box crops)
IMAGE_DIR = "images"
OUT_OF_DOMAIN_KINDS = ("photo_texture", "text_page", "logo", "face")
KINDS = ("drawing", "near_duplicate", *OUT_OF_DOMAIN_KINDS, "unreadable")

_WORDS = ("the", "and", "drawing", "school", "homework", "page", "figure", "monday", "name", "class", "lesson",
          "picture", "story", "animal", "garden", "family", "happy", "colour", "paper", "reading")


def plan_stream(num_images: int, seed: int, out_of_domain_fraction: float = 0.25,
                near_duplicate_fraction: float = 0.15, num_unreadable: int = 3) -> list[dict]:
    """The truth records of a stream of ``num_images`` files, in file order.

    Each record: ``file_name``, ``kind`` (one of :data:`KINDS`), ``in_domain`` (drawings and their re-photos),
    ``drawing_index`` (generator index of the drawing shown, or None) and ``duplicate_group`` (the drawing index
    shared by an original and its re-photos; None for images without duplicates).
    """
    if not 0 <= out_of_domain_fraction + near_duplicate_fraction < 1:
        raise ValueError("out_of_domain_fraction + near_duplicate_fraction must be in [0, 1)")
    rng = np.random.default_rng([seed, 7919])
    num_unreadable = min(num_unreadable, num_images)
    rest = num_images - num_unreadable
    num_ood = int(round(rest * out_of_domain_fraction))
    num_dup = int(round(rest * near_duplicate_fraction))
    num_drawings = rest - num_ood - num_dup
    if num_dup and not num_drawings:
        raise ValueError("near-duplicates need at least one original drawing")
    records: list[dict] = [{"kind": "drawing", "drawing_index": i} for i in range(num_drawings)]
    # Some drawings are uploaded several times (a skewed count, like repeat uploads in a demo).
    sources = rng.choice(num_drawings, size=num_dup, replace=True) if num_dup else np.zeros(0, int)
    records += [{"kind": "near_duplicate", "drawing_index": int(s)} for s in sources]
    records += [{"kind": OUT_OF_DOMAIN_KINDS[i % len(OUT_OF_DOMAIN_KINDS)], "drawing_index": None}
                for i in range(num_ood)]
    records += [{"kind": "unreadable", "drawing_index": None} for _ in range(num_unreadable)]
    order = rng.permutation(len(records))
    duplicated = set(int(s) for s in sources)
    planned = []
    for position, index in enumerate(order):
        record = dict(records[index])
        drawing = record["drawing_index"]
        record.update(
            file_name=f"{IMAGE_DIR}/{position:06d}.jpg",
            in_domain=record["kind"] in ("drawing", "near_duplicate"),
            duplicate_group=drawing if drawing is not None and drawing in duplicated else None,
            variant=int(index),  # seeds the re-photo / out-of-domain image
        )
        planned.append(record)
    return planned


# --- out-of-domain images ---------------------------------------------------------------------------------------
def _size(rng: np.random.Generator, long_side_px: int) -> tuple[int, int]:
    aspect = float(rng.choice([4 / 3, 3 / 2, 1.0]))
    short = int(round(long_side_px / aspect))
    return (long_side_px, short) if rng.random() < 0.5 else (short, long_side_px)  # (width, height)


def photo_texture(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A photograph-like image: wood, a plain table, or blurred coloured blobs (a room, a landscape)."""
    width, height = _size(rng, long_side_px)
    choice = rng.integers(3)
    if choice < 2:
        image = table_texture(rng, "wood" if choice == 0 else "plain", (width, height))
        image = (image * 255).astype(np.uint8)
    else:
        image = np.zeros((height, width, 3), np.uint8)
        image[:] = rng.integers(30, 220, 3)
        for _ in range(int(rng.integers(4, 10))):
            center = (int(rng.integers(width)), int(rng.integers(height)))
            axes = (int(rng.integers(width // 8, width // 2)), int(rng.integers(height // 8, height // 2)))
            cv2.ellipse(image, center, axes, float(rng.uniform(0, 180)), 0, 360, rng.integers(0, 255, 3).tolist(), -1)
        image = cv2.GaussianBlur(image, (0, 0), long_side_px / 30)
    noise = rng.normal(0, 6, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def text_page(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A photographed page of printed or handwritten-looking text."""
    width, height = _size(rng, long_side_px)
    image = np.full((height, width, 3), rng.integers(215, 250), np.uint8)
    scale = long_side_px / 500 * rng.uniform(0.6, 1.0)
    line_px = max(6, int(30 * scale))
    font = int(rng.choice([cv2.FONT_HERSHEY_SIMPLEX, cv2.FONT_HERSHEY_COMPLEX, cv2.FONT_HERSHEY_SCRIPT_SIMPLEX]))
    ink = rng.integers(0, 90, 3).tolist()
    for y in range(line_px, height - line_px // 2, line_px):
        x = int(width * 0.06)
        while x < width * 0.9:
            word = str(rng.choice(_WORDS))
            cv2.putText(image, word, (x, y), font, scale, ink, max(1, int(round(scale * 1.5))), cv2.LINE_AA)
            x += int(cv2.getTextSize(word + " ", font, scale, 1)[0][0])
    return image


def logo(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A flat-coloured logo: bold geometric shapes and a brand word on a plain background."""
    width, height = _size(rng, long_side_px)
    image = np.zeros((height, width, 3), np.uint8)
    image[:] = rng.integers(0, 255, 3)
    cx, cy, r = width // 2, int(height * 0.42), int(min(width, height) * rng.uniform(0.2, 0.32))
    colour = rng.integers(0, 255, 3).tolist()
    shape = rng.integers(3)
    if shape == 0:
        cv2.circle(image, (cx, cy), r, colour, -1, cv2.LINE_AA)
    elif shape == 1:
        cv2.rectangle(image, (cx - r, cy - r), (cx + r, cy + r), colour, -1)
    else:
        pts = np.array([[cx, cy - r], [cx + r, cy + r], [cx - r, cy + r]], np.int32)
        cv2.fillPoly(image, [pts], colour, cv2.LINE_AA)
    cv2.circle(image, (cx, cy), max(2, r // 2), image[0, 0].tolist(), -1, cv2.LINE_AA)
    word = "".join(rng.choice(list("ABCDEFGHKLMNPRSTXZ"), size=int(rng.integers(3, 7))))
    scale = width / 300
    text_w = cv2.getTextSize(word, cv2.FONT_HERSHEY_DUPLEX, scale, 2)[0][0]
    cv2.putText(image, word, (max(2, cx - text_w // 2), int(height * 0.88)), cv2.FONT_HERSHEY_DUPLEX, scale,
                colour, max(1, int(scale * 2)), cv2.LINE_AA)
    return image


def face(rng: np.random.Generator, long_side_px: int) -> np.ndarray:
    """A face filling the frame (a selfie): shaded skin, hair, eyes, mouth, blurred background."""
    width, height = _size(rng, long_side_px)
    image = np.zeros((height, width, 3), np.uint8)
    image[:] = rng.integers(40, 200, 3)
    skin = np.array([rng.uniform(150, 240), rng.uniform(100, 190), rng.uniform(70, 160)])
    cx, cy = width // 2 + int(rng.normal(0, width * 0.04)), height // 2 + int(rng.normal(0, height * 0.04))
    ax, ay = int(min(width, height) * rng.uniform(0.28, 0.36)), int(min(width, height) * rng.uniform(0.36, 0.45))
    hair = rng.integers(10, 120, 3).tolist()
    cv2.ellipse(image, (cx, cy - ay // 6), (int(ax * 1.1), int(ay * 1.05)), 0, 0, 360, hair, -1, cv2.LINE_AA)
    cv2.ellipse(image, (cx, cy), (ax, ay), 0, 0, 360, skin.tolist(), -1, cv2.LINE_AA)
    for side in (-1, 1):
        eye = (cx + side * ax // 2 - 1, cy - ay // 6)
        cv2.ellipse(image, eye, (ax // 5, ay // 10), 0, 0, 360, (245, 245, 245), -1, cv2.LINE_AA)
        cv2.circle(image, eye, max(1, ay // 14), rng.integers(20, 120, 3).tolist(), -1, cv2.LINE_AA)
    cv2.ellipse(image, (cx, cy + ay // 2), (ax // 3, ay // 9), 0, 0, 180, (150, 60, 70), -1, cv2.LINE_AA)
    cv2.line(image, (cx, cy), (cx - ax // 10, cy + ay // 4), (skin * 0.8).tolist(), 2, cv2.LINE_AA)
    shading = np.linspace(rng.uniform(0.7, 1.0), rng.uniform(1.0, 1.2), width)[None, :, None]
    image = cv2.GaussianBlur(np.clip(image * shading, 0, 255).astype(np.uint8), (0, 0), 1.2)
    return np.clip(image + rng.normal(0, 4, image.shape), 0, 255).astype(np.uint8)


_OUT_OF_DOMAIN = {"photo_texture": photo_texture, "text_page": text_page, "logo": logo, "face": face}


# --- near-duplicates --------------------------------------------------------------------------------------------
def rephotograph(rng: np.random.Generator, image: np.ndarray, strength: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The same drawing photographed again: perspective, light (gain, gamma, colour cast, gradient), crop, JPEG.

    ``strength`` scales every nuisance (1.0 is a casual second photo of the same sheet). Returns the new image
    and the ``(3, 3)`` homography from the old image's pixels to the new one's.
    """
    height, width = image.shape[:2]
    corners = np.float32([[0, 0], [width, 0], [width, height], [0, height]])
    jitter = rng.uniform(-0.06, 0.06, (4, 2)) * strength * np.array([width, height])
    warp = cv2.getPerspectiveTransform(corners, (corners + jitter).astype(np.float32))
    out = cv2.warpPerspective(image, warp, (width, height), borderMode=cv2.BORDER_REPLICATE)
    crop = rng.uniform(0, 0.08 * strength, 4)
    x0, x1 = int(crop[0] * width), int(width - crop[1] * width)
    y0, y1 = int(crop[2] * height), int(height - crop[3] * height)
    out = out[y0:y1, x0:x1]
    scale = rng.uniform(0.8, 1.2)
    crop_h, crop_w = out.shape[:2]
    new_w, new_h = max(16, int(crop_w * scale)), max(16, int(crop_h * scale))
    out = cv2.resize(out, (new_w, new_h), interpolation=cv2.INTER_AREA)
    homography = np.diag([new_w / crop_w, new_h / crop_h, 1.0]) @ np.array(
        [[1, 0, -x0], [0, 1, -y0], [0, 0, 1]], np.float64) @ warp
    light = out.astype(np.float32) / 255.0
    light = light ** rng.uniform(1 - 0.3 * strength, 1 + 0.3 * strength)
    light *= rng.uniform(1 - 0.2 * strength, 1 + 0.1 * strength) * rng.uniform(1 - 0.08 * strength,
                                                                               1 + 0.08 * strength, 3)
    gradient = np.linspace(1 - 0.15 * strength * rng.random(), 1.0, light.shape[1], dtype=np.float32)
    light *= gradient[None, :, None] if rng.random() < 0.5 else gradient[::-1][None, :, None]
    out = np.clip(light * 255, 0, 255).astype(np.uint8)
    quality = int(rng.integers(40, 86))
    _, encoded = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
    return cv2.imdecode(encoded, cv2.IMREAD_COLOR)[..., ::-1].copy(), homography


def _box_through(homography: np.ndarray, bbox_xywh: np.ndarray, width: int, height: int) -> np.ndarray:
    x, y, w, h = bbox_xywh
    corners = np.array([[x, y, 1], [x + w, y, 1], [x + w, y + h, 1], [x, y + h, 1]], np.float64) @ homography.T
    corners = corners[:, :2] / corners[:, 2:]
    x0, y0 = np.clip(corners.min(0), 0, [width, height])
    x1, y1 = np.clip(corners.max(0), 0, [width, height])
    return np.array([x0, y0, x1 - x0, y1 - y0])


def user_box(rng: np.random.Generator, bbox_xywh: np.ndarray | None, width: int, height: int) -> list[float]:
    """The box an uploader draws (the demo asks for one around the figure): the figure's box grown by a loose
    5-15% margin per side, clipped; for an image without a figure, a box around most of the frame."""
    if bbox_xywh is None:
        w, h = width * rng.uniform(0.5, 0.95), height * rng.uniform(0.5, 0.95)
        x, y = rng.uniform(0, width - w), rng.uniform(0, height - h)
        return [round(float(v), 2) for v in (x, y, w, h)]
    x, y, w, h = bbox_xywh
    margins = rng.uniform(0.05, 0.15, 4)
    x0, y0 = max(0.0, x - margins[0] * w), max(0.0, y - margins[1] * h)
    x1, y1 = min(float(width), x + w + margins[2] * w), min(float(height), y + h + margins[3] * h)
    return [round(float(v), 2) for v in (x0, y0, x1 - x0, y1 - y0)]


def _jpeg(image: np.ndarray, quality: int = 92) -> bytes:
    ok, encoded = cv2.imencode(".jpg", np.ascontiguousarray(image[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise OSError("OpenCV could not encode a JPEG")
    return encoded.tobytes()


def render_record(record: dict, seed: int, synth_config: SynthConfig) -> tuple[bytes, dict]:
    """The file bytes of one planned record and its image entry (``width``, ``height``, the uploader's
    ``bbox_xywh``)."""
    rng = np.random.default_rng([seed, 104729, record["variant"]])
    long_side = synth_config.photo.image_long_side_px
    kind = record["kind"]
    figure_box = None
    if kind in ("drawing", "near_duplicate"):
        sample = generate_sample(record["drawing_index"], seed, synth_config)
        image, figure_box = sample.image, np.asarray(sample.figures[0].bbox_xywh, np.float64)
        if kind == "near_duplicate":
            image, homography = rephotograph(rng, image)
            figure_box = _box_through(homography, figure_box, image.shape[1], image.shape[0])
    else:
        image = photo_texture(rng, long_side) if kind == "unreadable" else _OUT_OF_DOMAIN[kind](rng, long_side)
    height, width = image.shape[:2]
    entry = {"width": int(width), "height": int(height), "bbox_xywh": user_box(rng, figure_box, width, height)}
    data = _jpeg(image)
    return (data[:400] if kind == "unreadable" else data), entry  # unreadable: a truncated upload


def write_upload_stream(out_dir: str | os.PathLike, num_images: int, seed: int = 0,
                        synth_config: SynthConfig | None = None, out_of_domain_fraction: float = 0.25,
                        near_duplicate_fraction: float = 0.15, num_unreadable: int = 3,
                        progress: bool = True) -> Path:
    """Write the stream into ``out_dir`` (``images/`` and ``truth.json``); returns the truth file's path.

    Files already on disk are kept (they are deterministic), so an interrupted call can simply be repeated.
    """
    synth_config = synth_config or SynthConfig.model_validate({"photo": {"image_long_side_px": 192}})
    out = Path(out_dir)
    (out / IMAGE_DIR).mkdir(parents=True, exist_ok=True)
    records = plan_stream(num_images, seed, out_of_domain_fraction, near_duplicate_fraction, num_unreadable)
    entries = []
    for record in tqdm(records, desc="upload stream", unit="img", disable=not progress):
        path = out / record["file_name"]
        sidecar = path.with_suffix(".box.json")
        if not sidecar.exists():
            data, entry = render_record(record, seed, synth_config)
            atomic_write_bytes(path, data)
            atomic_write_json(sidecar, entry)  # written last: marks the file complete
        with open(sidecar, encoding="utf-8") as handle:
            entries.append(json.load(handle))
    coco = {"info": {"description": "synthetic upload stream (filtering.upload_stream)", "seed": seed},
            "images": [{"id": i + 1, "file_name": r["file_name"], "width": e["width"], "height": e["height"]}
                       for i, (r, e) in enumerate(zip(records, entries))],
            "annotations": [{"id": i + 1, "image_id": i + 1, "category_id": 1, "bbox": e["bbox_xywh"],
                             "area": round(e["bbox_xywh"][2] * e["bbox_xywh"][3], 2), "iscrowd": 0}
                            for i, e in enumerate(entries)],
            "categories": [{"id": 1, "name": "human", "supercategory": "human"}]}
    atomic_write_json(out / ANNOTATIONS_FILE, coco)
    truth = {
        "seed": seed, "num_images": num_images, "out_of_domain_fraction": out_of_domain_fraction,
        "near_duplicate_fraction": near_duplicate_fraction, "num_unreadable": num_unreadable,
        "image_long_side_px": synth_config.photo.image_long_side_px,
        "counts": {kind: sum(r["kind"] == kind for r in records) for kind in KINDS},
        "images": records,
    }
    return atomic_write_json(out / TRUTH_FILE, truth, indent=1)


def load_truth(stream_dir: str | os.PathLike) -> dict[str, dict]:
    """``file_name -> truth record`` of a stream written by :func:`write_upload_stream`."""
    with open(Path(stream_dir) / TRUTH_FILE, encoding="utf-8") as handle:
        return {record["file_name"]: record for record in json.load(handle)["images"]}
