"""The stream itself: its mix (:class:`StreamMix`, :data:`PROFILES`), the plan of its truth records (:func:`plan_stream`),
the rendering of one record and the writer and reader of its folder (:func:`write_upload_stream`, :func:`load_truth`)."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
from pydantic import Field, model_validator

from amateur_drawings.config.base import StrictModel
from amateur_drawings.errors import ConfigError
from amateur_drawings.util.fileio import atomic_write_bytes, atomic_write_json, read_json_file
from amateur_drawings.images.load import load_image
from amateur_drawings.util.progress import progress_bar
from amateur_drawings.synth import SynthConfig, generate_sample
from amateur_drawings.synth.uploads.out_of_domain import OUT_OF_DOMAIN_KINDS, OUT_OF_DOMAIN_IMAGES, photo_texture
from amateur_drawings.images.jpeg import encode_jpeg
from amateur_drawings.synth.uploads.reupload import DUPLICATE_TRANSFORMS, RIGHT_ANGLE_TRANSFORMS, box_through, reupload

TRUTH_FILE = "truth.json"
ANNOTATIONS_FILE = "annotations.json"  # COCO, one uploader-drawn box per image (the paper embeds box crops)
IMAGE_DIR = "images"
KINDS = ("drawing", "real_drawing", "near_duplicate", *OUT_OF_DOMAIN_KINDS, "unreadable")
IN_DOMAIN_KINDS = ("drawing", "real_drawing", "near_duplicate")


class StreamMix(StrictModel):
    """What a stream is made of. Weights are relative (normalised over the kinds or transforms given)."""

    out_of_domain_fraction: float = Field(default=0.25, ge=0.0, lt=1.0)
    near_duplicate_fraction: float = Field(default=0.15, ge=0.0, lt=1.0)
    num_unreadable: int = Field(default=3, ge=0)
    out_of_domain_weights: dict[str, float] = {kind: 1.0 for kind in OUT_OF_DOMAIN_KINDS}
    duplicate_weights: dict[str, float] = {name: 0.0 if name in RIGHT_ANGLE_TRANSFORMS else 1.0
                                           for name in DUPLICATE_TRANSFORMS}
    #: A folder of character folders (``*/texture.png``): real drawings, each uploaded once as an original.
    characters_dir: str | None = None
    #: How much more often a real drawing is re-uploaded than a synthetic one (a favourite drawing, uploaded
    #: again and again).
    real_upload_weight: float = Field(default=8.0, ge=0.0)

    @model_validator(mode="after")
    def _check(self):
        if self.out_of_domain_fraction + self.near_duplicate_fraction >= 1:
            raise ValueError("out_of_domain_fraction + near_duplicate_fraction must be below 1")
        for field, names in (("out_of_domain_weights", OUT_OF_DOMAIN_KINDS),
                             ("duplicate_weights", DUPLICATE_TRANSFORMS)):
            weights = getattr(self, field)
            unknown = sorted(set(weights) - set(names))
            if unknown:
                raise ValueError(f"{field}: unknown {unknown}; choose from {list(names)}")
            if any(w < 0 for w in weights.values()) or not sum(weights.values()) > 0:
                raise ValueError(f"{field}: weights must be >= 0 with a positive sum")
        return self


#: ``default``: every kind and transform equally often. ``held_out``: another mix (more screen photos,
#: rotations, exact copies, printed cartoons, screenshots and grey natural photos; more re-uploads), for scoring
#: on a stream unlike the one a method was tuned on; pass ``characters_dir`` to add real drawings.
PROFILES: dict[str, dict] = {
    "default": {},
    "held_out": {
        "out_of_domain_fraction": 0.22, "near_duplicate_fraction": 0.24,
        "out_of_domain_weights": {"photo_texture": 1, "natural_photo": 2, "text_page": 1, "document": 1, "logo": 1,
                                  "face": 1, "printed_cartoon": 2, "ui_screenshot": 2, "noise": 0.5,
                                  "plain_colour": 0.5, "pattern": 1},
        "duplicate_weights": {"exact": 1.5, "jpeg": 1, "resize": 1, "rotate": 1.5, "light": 1, "crop": 1,
                              "rephotograph": 1, "screen_photo": 1.5},
    },
}


def stream_mix(profile: str = "default", **changes) -> StreamMix:
    """The named :data:`PROFILES` entry with ``changes`` on top (``characters_dir=...``)."""
    if profile not in PROFILES:
        raise ConfigError(f"unknown upload-stream profile {profile!r}; choose one of {sorted(PROFILES)}")
    import pydantic

    try:
        return StreamMix.model_validate({**PROFILES[profile], **{k: v for k, v in changes.items() if v is not None}})
    except pydantic.ValidationError as error:
        first = error.errors()[0]
        raise ConfigError(f"upload-stream profile {profile!r}: {'.'.join(str(p) for p in first['loc'])}: "
                          f"{first['msg']} (got {first.get('input')!r})") from None


def character_textures(characters_dir: str | os.PathLike | None) -> list[Path]:
    """The ``texture.png`` of every character folder under ``characters_dir``, sorted (none when None)."""
    if characters_dir is None:
        return []
    root = Path(characters_dir)
    if not root.is_dir():
        raise ConfigError(f"{root}: characters_dir is not a folder")
    textures = sorted(root.glob("*/texture.png"))
    if not textures:
        raise ConfigError(f"{root}: no */texture.png in characters_dir")
    return textures


def _pick(rng: np.random.Generator, weights: dict[str, float], names: tuple[str, ...], count: int) -> list[str]:
    names = tuple(n for n in names if weights.get(n, 0) > 0)
    p = np.array([weights[n] for n in names], np.float64)
    # Stratified: each name gets its share (rounded), the rest drawn, so small streams still hold every kind.
    share = np.floor(p / p.sum() * count).astype(int)
    rest = rng.choice(len(names), size=count - int(share.sum()), p=p / p.sum()) if count > share.sum() else []
    picked = [names[i] for i, s in enumerate(share) for _ in range(s)] + [names[int(i)] for i in rest]
    return [picked[i] for i in rng.permutation(len(picked))]


def plan_stream(num_images: int, seed: int, out_of_domain_fraction: float | None = None,
                near_duplicate_fraction: float | None = None, num_unreadable: int | None = None,
                mix: StreamMix | None = None, num_real: int | None = None) -> list[dict]:
    """The truth records of a stream of ``num_images`` files, in file order.

    Each record: ``file_name``, ``kind`` (one of :data:`KINDS`), ``in_domain`` (drawings and their re-uploads),
    ``drawing`` (the identity of the drawing shown: ``synth/N`` or ``real/NAME``; None for out-of-domain images),
    ``drawing_index`` (generator index of a synthetic drawing, else None), ``character`` (the real drawing's
    folder name, else None), ``transform`` (a re-upload's, from :data:`DUPLICATE_TRANSFORMS`) and
    ``duplicate_group`` (the ``drawing`` shared by an original and its re-uploads; None for images without
    re-uploads). The fraction arguments override ``mix``'s. ``num_real``: how many real drawings (default: the
    number of characters under ``mix.characters_dir``).
    """
    mix = mix or StreamMix()
    changes = {k: v for k, v in (("out_of_domain_fraction", out_of_domain_fraction),
                                 ("near_duplicate_fraction", near_duplicate_fraction),
                                 ("num_unreadable", num_unreadable)) if v is not None}
    if changes:
        try:
            mix = StreamMix.model_validate({**mix.model_dump(), **changes})
        except ValueError as error:
            raise ValueError(str(error).splitlines()[-1]) from None
    textures = character_textures(mix.characters_dir)
    num_real = len(textures) if num_real is None else min(num_real, len(textures))
    rng = np.random.default_rng([seed, 7919])
    num_unreadable = min(mix.num_unreadable, num_images)
    rest = num_images - num_unreadable
    num_ood = int(round(rest * mix.out_of_domain_fraction))
    num_dup = int(round(rest * mix.near_duplicate_fraction))
    num_real = min(num_real, max(0, rest - num_ood - num_dup))
    num_drawings = rest - num_ood - num_dup - num_real
    if num_dup and not num_drawings + num_real:
        raise ValueError("near-duplicates need at least one original drawing")
    records: list[dict] = [{"kind": "drawing", "drawing_index": i, "character": None, "drawing": f"synth/{i}"}
                           for i in range(num_drawings)]
    names = [t.parent.name for t in textures]
    records += [{"kind": "real_drawing", "drawing_index": None, "character": names[i],
                 "drawing": f"real/{names[i]}"} for i in range(num_real)]
    originals = records[:]
    # Some drawings are uploaded several times (a skewed count, like repeat uploads in a demo); real drawings more.
    weights = np.array([mix.real_upload_weight if r["kind"] == "real_drawing" else 1.0 for r in originals])
    sources = rng.choice(len(originals), size=num_dup, replace=True, p=weights / weights.sum()) if num_dup \
        else np.zeros(0, int)
    transforms = _pick(rng, mix.duplicate_weights, DUPLICATE_TRANSFORMS, num_dup)
    records += [{**{k: originals[s][k] for k in ("drawing_index", "character", "drawing")},
                 "kind": "near_duplicate", "source_kind": originals[s]["kind"], "transform": t}
                for s, t in zip(sources, transforms)]
    records += [{"kind": kind, "drawing_index": None, "character": None, "drawing": None}
                for kind in _pick(rng, mix.out_of_domain_weights, OUT_OF_DOMAIN_KINDS, num_ood)]
    records += [{"kind": "unreadable", "drawing_index": None, "character": None, "drawing": None}
                for _ in range(num_unreadable)]
    order = rng.permutation(len(records))
    duplicated = {originals[int(s)]["drawing"] for s in sources}
    planned = []
    for position, index in enumerate(order):
        record = dict(records[index])
        record.setdefault("transform", None)
        record.update(
            file_name=f"{IMAGE_DIR}/{position:06d}.jpg",
            in_domain=record["kind"] in IN_DOMAIN_KINDS,
            duplicate_group=record["drawing"] if record["drawing"] in duplicated else None,
            variant=int(index),  # seeds the re-upload / out-of-domain image
        )
        planned.append(record)
    return planned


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


def real_drawing(texture_path: Path, long_side_px: int) -> tuple[np.ndarray, np.ndarray]:
    """A real drawing's photo (a character's ``texture.png``) at ``long_side_px`` and the box of its figure
    (``mask.png`` beside it, when there is one; else the whole frame)."""
    texture = load_image(texture_path)
    height, width = texture.shape[:2]
    scale = long_side_px / max(height, width)
    size = (max(8, int(round(width * scale))), max(8, int(round(height * scale))))
    image = cv2.resize(texture, size, interpolation=cv2.INTER_AREA)
    box = np.array([0.0, 0.0, size[0], size[1]])
    mask_path = texture_path.with_name("mask.png")
    if mask_path.exists():
        ys, xs = np.nonzero(load_image(mask_path, mode="L") > 127)
        if len(xs):
            box = np.array([xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]) * scale
    return image, box


def _original(record: dict, seed: int, synth_config: SynthConfig,
              textures: dict[str, Path]) -> tuple[np.ndarray, np.ndarray]:
    if record["character"] is not None:
        if record["character"] not in textures:
            raise ConfigError(f"real drawing {record['character']!r} of the plan is not under characters_dir")
        return real_drawing(textures[record["character"]], synth_config.photo.image_long_side_px)
    sample = generate_sample(record["drawing_index"], seed, synth_config)
    return sample.image, np.asarray(sample.figures[0].bbox_xywh, np.float64)


def render_record(record: dict, seed: int, synth_config: SynthConfig,
                  textures: dict[str, Path] | None = None, last_original: dict | None = None) -> tuple[bytes, dict]:
    """The file bytes of one planned record and its image entry (``width``, ``height``, the uploader's
    ``bbox_xywh``). ``textures``: character name -> ``texture.png`` for real drawings. ``last_original``: a dict
    that keeps the last drawing rendered (``drawing`` -> its image and box), so that a writer rendering a drawing's
    uploads one after another renders the drawing once."""
    rng = np.random.default_rng([seed, 104729, record["variant"]])
    long_side = synth_config.photo.image_long_side_px
    kind = record["kind"]
    figure_box = None
    if kind in IN_DOMAIN_KINDS:
        if last_original is not None and record["drawing"] in last_original:
            image, figure_box = last_original[record["drawing"]]
        else:
            image, figure_box = _original(record, seed, synth_config, textures or {})
            if last_original is not None:
                last_original.clear()
                last_original[record["drawing"]] = (image, figure_box)
        image, figure_box = image.copy(), figure_box.copy()
        transform = record.get("transform") or ("rephotograph" if kind == "near_duplicate" else None)
        if kind == "near_duplicate" and transform != "exact":
            image, homography = reupload(rng, image, transform)
            figure_box = box_through(homography, figure_box, image.shape[1], image.shape[0])
    else:
        image = photo_texture(rng, long_side) if kind == "unreadable" else OUT_OF_DOMAIN_IMAGES[kind](rng, long_side)
    height, width = image.shape[:2]
    entry = {"width": int(width), "height": int(height), "bbox_xywh": user_box(rng, figure_box, width, height)}
    data = encode_jpeg(image)
    return (data[:400] if kind == "unreadable" else data), entry  # unreadable: a truncated upload


def write_upload_stream(out_dir: str | os.PathLike, num_images: int, seed: int = 0,
                        synth_config: SynthConfig | None = None, out_of_domain_fraction: float | None = None,
                        near_duplicate_fraction: float | None = None, num_unreadable: int | None = None,
                        progress: bool = True, mix: StreamMix | None = None) -> Path:
    """Write the stream into ``out_dir`` (``images/`` and ``truth.json``); returns the truth file's path.

    Files already on disk are kept (they are deterministic), so an interrupted call can simply be repeated.
    """
    synth_config = synth_config or SynthConfig.model_validate({"photo": {"image_long_side_px": 192}})
    mix = mix or StreamMix()
    out = Path(out_dir)
    (out / IMAGE_DIR).mkdir(parents=True, exist_ok=True)
    records = plan_stream(num_images, seed, out_of_domain_fraction, near_duplicate_fraction, num_unreadable, mix)
    textures = {path.parent.name: path for path in character_textures(mix.characters_dir)}
    entries: list[dict | None] = [None] * len(records)
    # A drawing's uploads (the original and its re-uploads) one after another, so that it is drawn once for all.
    by_drawing = sorted(range(len(records)), key=lambda i: (records[i]["drawing"] or "", i))
    last_original: dict = {}
    for position in progress_bar(by_drawing, desc="upload stream", unit="img", disable=not progress):
        record = records[position]
        path = out / record["file_name"]
        sidecar = path.with_suffix(".box.json")
        if not sidecar.exists():
            data, entry = render_record(record, seed, synth_config, textures, last_original)
            atomic_write_bytes(path, data)
            atomic_write_json(sidecar, entry)  # written last: marks the file complete
        entries[position] = read_json_file(sidecar, "upload box record", ConfigError)
    coco = {"info": {"description": "synthetic upload stream (amateur_drawings.synth.uploads)", "seed": seed},
            "images": [{"id": i + 1, "file_name": r["file_name"], "width": e["width"], "height": e["height"]}
                       for i, (r, e) in enumerate(zip(records, entries))],
            "annotations": [{"id": i + 1, "image_id": i + 1, "category_id": 1, "bbox": e["bbox_xywh"],
                             "area": round(e["bbox_xywh"][2] * e["bbox_xywh"][3], 2), "iscrowd": 0}
                            for i, e in enumerate(entries)],
            "categories": [{"id": 1, "name": "human", "supercategory": "human"}]}
    atomic_write_json(out / ANNOTATIONS_FILE, coco)
    truth = {
        "seed": seed, "num_images": num_images, "mix": mix.model_dump(mode="json"),
        "image_long_side_px": synth_config.photo.image_long_side_px,
        "counts": {kind: sum(r["kind"] == kind for r in records) for kind in KINDS},
        "transforms": {name: sum(r["transform"] == name for r in records) for name in DUPLICATE_TRANSFORMS},
        "images": records,
    }
    return atomic_write_json(out / TRUTH_FILE, truth, indent=1)


def load_truth(path: str | os.PathLike) -> dict[str, dict]:
    """``file_name -> truth record`` of a stream written by :func:`write_upload_stream`: ``path`` is the truth
    file itself, or a stream folder (its ``truth.json``)."""
    path = Path(path)
    if path.is_dir():
        path = path / TRUTH_FILE
    if not path.exists():
        raise ConfigError(f"{path}: no upload-stream truth file")
    try:
        images = read_json_file(path, "upload-stream truth file", ConfigError)["images"]
    except (KeyError, TypeError) as error:
        raise ConfigError(f"{path}: not an upload-stream truth file (no {error})") from None
    return {record["file_name"]: record for record in images}
