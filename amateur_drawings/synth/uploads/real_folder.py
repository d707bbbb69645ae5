"""A folder like one a curator is handed: real drawings, copies of each and non-drawings, with the truth of each file
in the upload stream's format (:func:`amateur_drawings.synth.uploads.load_truth`), so that what the curation shows
and keeps can be scored on real drawings rather than on the generator's alone.

The originals are the package's three real drawings (the ``texture.png`` of ``sample_data/characters/char1..3``)
at ``long_side_px`` and, to have more groups than three, ``num_synthetic`` drawings of the generator (photos of
synthetic drawings at the same size; the truth's ``kind`` tells them apart: ``real_drawing`` / ``drawing``). Each
original is uploaded again by every transform of ``copies``
(:data:`amateur_drawings.synth.uploads.DUPLICATE_TRANSFORMS`: right-angle turns, a few degrees, a crop, a second
photo, a photo of a screen). The two reference characters (``sample_data/reference_configs/characters/four_legs``,
``six_arms``) are edited copies of char1 (extra legs, extra arms: ``tests/data/make_reference_characters.py``),
uploaded as they are: copies of char1 whose transform is ``edited``. The non-drawings are
``out_of_domain_per_kind`` images of every out-of-domain kind of the upload stream. The file order is shuffled
(seeded) so that copies are not neighbours.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from amateur_drawings.util.fileio import atomic_write_bytes, atomic_write_json
from amateur_drawings.synth.uploads.out_of_domain import OUT_OF_DOMAIN_IMAGES, OUT_OF_DOMAIN_KINDS
from amateur_drawings.images.jpeg import encode_jpeg
from amateur_drawings.synth.uploads.reupload import box_through, reupload
from amateur_drawings.synth.uploads.stream import (ANNOTATIONS_FILE, IMAGE_DIR, TRUTH_FILE, real_drawing,
                                                   user_box)

#: The copies of every original in :func:`write_real_folder`'s default folder.
REAL_FOLDER_COPIES = ("rotate_90", "rotate_180", "rotate_270", "rotate", "crop", "rephotograph", "screen_photo")


def shipped_character_dirs() -> tuple[list[Path], list[Path]]:
    """The package's real drawings (``sample_data/characters/*``) and its edited copies of char1
    (``sample_data/reference_configs/characters/*``), as character folders."""
    root = Path(__file__).resolve().parents[2] / "sample_data"
    return ([p.parent for p in sorted((root / "characters").glob("*/texture.png"))],
            [p.parent for p in sorted((root / "reference_configs" / "characters").glob("*/texture.png"))])


def write_real_folder(out_dir: str | os.PathLike, copies: tuple[str, ...] = REAL_FOLDER_COPIES,
                      num_synthetic: int = 7, out_of_domain_per_kind: int = 3, long_side_px: int = 384,
                      seed: int = 0) -> Path:
    """Write the folder (``images/NNNNNN.jpg``, ``annotations.json`` with a loose box per image, ``truth.json``);
    returns the truth file's path."""
    from amateur_drawings.synth import SynthConfig, generate_sample

    out = Path(out_dir)
    (out / IMAGE_DIR).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, 4243])
    real, edited = shipped_character_dirs()
    originals = [("real_drawing", folder.name, f"real/{folder.name}", *real_drawing(folder / "texture.png",
                                                                                   long_side_px))
                 for folder in real]
    synth_config = SynthConfig.model_validate({"photo": {"image_long_side_px": long_side_px}})
    for index in range(num_synthetic):
        sample = generate_sample(index, seed, synth_config)
        originals.append(("drawing", None, f"synth/{index}", sample.image,
                          np.asarray(sample.figures[0].bbox_xywh, np.float64)))
    planned: list[tuple[dict, np.ndarray, np.ndarray | None]] = []
    for kind, character, drawing, original, figure_box in originals:
        base = {"drawing_index": None, "character": character, "drawing": drawing, "duplicate_group": drawing}
        planned.append(({**base, "kind": kind, "transform": None}, original, figure_box))
        for transform in copies:
            copy, homography = reupload(rng, original, transform)
            planned.append(({**base, "kind": "near_duplicate", "source_kind": kind, "transform": transform}, copy,
                            box_through(homography, figure_box, copy.shape[1], copy.shape[0])))
        if character == "char1":
            for folder in edited:
                image, box = real_drawing(folder / "texture.png", long_side_px)
                planned.append(({**base, "kind": "near_duplicate", "source_kind": kind, "transform": "edited",
                                 "edited_as": folder.name}, image, box))
    for kind in OUT_OF_DOMAIN_KINDS:
        for _ in range(out_of_domain_per_kind):
            planned.append(({"kind": kind, "drawing_index": None, "character": None, "drawing": None,
                             "duplicate_group": None, "transform": None},
                            OUT_OF_DOMAIN_IMAGES[kind](rng, long_side_px), None))
    records, images, annotations = [], [], []
    for position, index in enumerate(rng.permutation(len(planned))):
        record, image, figure_box = planned[int(index)]
        file_name = f"{IMAGE_DIR}/{position:06d}.jpg"
        record = {**record, "file_name": file_name, "in_domain": record["drawing"] is not None,
                  "variant": int(index)}
        height, width = image.shape[:2]
        atomic_write_bytes(out / file_name, encode_jpeg(np.ascontiguousarray(image)))
        box = user_box(rng, figure_box, width, height)
        records.append(record)
        images.append({"id": position + 1, "file_name": file_name, "width": int(width), "height": int(height)})
        annotations.append({"id": position + 1, "image_id": position + 1, "category_id": 1, "bbox": box,
                            "area": round(box[2] * box[3], 2), "iscrowd": 0})
    atomic_write_json(out / ANNOTATIONS_FILE, {
        "info": {"description": "real drawings, copies and non-drawings (amateur_drawings.synth.uploads.real_folder)",
                 "seed": seed}, "images": images, "annotations": annotations,
        "categories": [{"id": 1, "name": "human", "supercategory": "human"}]})
    kinds = sorted({r["kind"] for r in records})
    return atomic_write_json(out / TRUTH_FILE, {
        "seed": seed, "num_images": len(records), "recipe": {"copies": list(copies), "num_synthetic": num_synthetic,
                                                             "out_of_domain_per_kind": out_of_domain_per_kind,
                                                             "long_side_px": long_side_px},
        "counts": {kind: sum(r["kind"] == kind for r in records) for kind in kinds},
        "transforms": {name: sum(r["transform"] == name for r in records) for name in (*copies, "edited")},
        "images": records}, indent=1)


__all__ = ["REAL_FOLDER_COPIES", "shipped_character_dirs", "write_real_folder"]
