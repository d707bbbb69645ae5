"""What the editor edits: a COCO file with its images, or one character folder.

Both sources answer the same few questions for the server (:mod:`amateur_drawings.annotate.server`): the list of
items to step through, one item's figures (box ``[x, y, w, h]``, mask, joints) as JSON, its image as bytes, the
image-processing segmentation inside a box, and a save. Every item has a revision number; a save names the
revision its page loaded and is refused (:class:`StaleSaveError`) when the item, or the output on disk, changed
since. Writes are atomic; the COCO source file is never written, a character folder's original files are kept in
``annotate_backup/`` before its first correction.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import threading
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from amateur_drawings.annotate.records import (EDIT_PARTS, EDITS_KEY, AnnotateError, StaleSaveError, mask_to_runs,
                                               runs_to_mask)
from amateur_drawings.coco import CocoDataset, load_coco
from amateur_drawings.coco.masks import mask_to_rle, polygons_to_mask, rle_to_mask
from amateur_drawings.coco.schema import KEYPOINT_FLIP_PAIRS, KEYPOINT_NAMES, SKELETON
from amateur_drawings.errors import AmateurDrawingsError, ImageLoadError
from amateur_drawings.util.fileio import atomic_path, read_json_file
from amateur_drawings.images.load import link_problem, load_image

logger = logging.getLogger(__name__)

#: Saved coordinates are rounded to this many decimals (a hundredth of a pixel).
DIGITS = 2
BACKUP_DIR = "annotate_backup"
CHARACTER_EDITS_FILE = "annotate_edits.json"


def _number(value: float) -> int | float:
    value = round(float(value), DIGITS)
    return int(value) if value.is_integer() else value


def _finite_list(value: object, length: int, where: str) -> list[float]:
    if not (isinstance(value, list) and len(value) == length
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) < 1e300 and math.isfinite(v)
                    for v in value)):
        raise AnnotateError(f"{where}: expected {length} finite numbers, got {str(value)[:80]}")
    return [float(v) for v in value]


def _checked_box(value: object, width: int, height: int, where: str) -> list[float]:
    """A saved box ``[x, y, w, h]``, rounded, inside the image and at least one pixel wide and high."""
    x, y, w, h = (round(v, DIGITS) for v in _finite_list(value, 4, f"{where}.bbox"))
    if w < 1 or h < 1:
        raise AnnotateError(f"{where}.bbox: the box is {w}x{h} px; at least 1x1 is needed")
    if x < 0 or y < 0 or x + w > width + 1e-6 or y + h > height + 1e-6:
        raise AnnotateError(f"{where}.bbox: [{x}, {y}, {w}, {h}] leaves the {width}x{height} image")
    return [x, y, w, h]


def _checked_keypoints(value: object, count: int, width: int, height: int, where: str,
                       inside: bool = True) -> np.ndarray:
    if not isinstance(value, list) or len(value) != count:
        raise AnnotateError(f"{where}.keypoints: expected {count} joints as [x, y, visibility]")
    rows = [_finite_list(row, 3, f"{where}.keypoints[{k}]") for k, row in enumerate(value)]
    keypoints = np.round(np.asarray(rows, dtype=np.float64), DIGITS)
    for k, (x, y, v) in enumerate(keypoints):
        if v not in (0, 1, 2):
            raise AnnotateError(f"{where}.keypoints[{k}]: visibility must be 0, 1 or 2, got {v}")
        if inside and v > 0 and not (0 <= x <= width and 0 <= y <= height):
            raise AnnotateError(f"{where}.keypoints[{k}]: ({x}, {y}) is outside the {width}x{height} image")
    keypoints[keypoints[:, 2] == 0, :2] = 0.0
    return keypoints


def _segmentation_mask(segmentation: object, height: int, width: int) -> np.ndarray:
    if isinstance(segmentation, dict):
        return rle_to_mask(segmentation)
    if isinstance(segmentation, list) and segmentation:
        return polygons_to_mask(segmentation, height, width)
    return np.zeros((height, width), dtype=bool)


def _segment(image: np.ndarray, box: list[float], where: str) -> np.ndarray:
    from amateur_drawings.segment.image_processing import segment

    try:
        return segment(image, bbox_xywh=box).mask
    except AmateurDrawingsError as error:
        raise AnnotateError(f"{where}: {error}") from None
    except ValueError as error:  # a crop under 3x3 px
        raise AnnotateError(f"{where}: {error}") from None


def _encode(image: np.ndarray, extension: str) -> bytes:
    order = cv2.COLOR_RGBA2BGRA if image.ndim == 3 and image.shape[2] == 4 else cv2.COLOR_RGB2BGR
    ok, encoded = cv2.imencode(extension, cv2.cvtColor(np.ascontiguousarray(image), order),
                               [cv2.IMWRITE_JPEG_QUALITY, 92] if extension == ".jpg" else [])
    if not ok:
        raise AnnotateError(f"cannot encode the image as {extension}")
    return encoded.tobytes()


def _file_state(path: Path) -> tuple[int, int] | None:
    try:
        stat = path.stat()
    except FileNotFoundError:
        return None
    return stat.st_mtime_ns, stat.st_size


class _CorrectedWriter:
    """Writes ``dataset`` with some annotation records replaced, byte for byte as :func:`save_coco` writes it
    (the tests check), keeping each record's JSON text from one save to the next: a save encodes only the records
    it changed, so it costs the file's I/O rather than a re-encoding of every record (memory: the file's size)."""

    def __init__(self, dataset: CocoDataset):
        self.dataset = dataset
        self._dumps = json.JSONEncoder(ensure_ascii=False, allow_nan=False, separators=(",", ":")).encode
        self._images: list[str] | None = None
        self._annotations: list[str] | None = None

    def _encode(self, record: object, where: str) -> str:
        try:
            return self._dumps(record)
        except ValueError as error:  # NaN or a lone surrogate in a key the checks do not look at
            raise AnnotateError(f"cannot write {where} as JSON: {error}") from None

    def write(self, path: Path, replaced: dict[int, dict]) -> None:
        dataset = self.dataset
        if self._images is None:
            self._images = [self._encode(dataset.image_dict(r), f"images[{r}]") for r in range(len(dataset.images))]
            self._annotations = [self._encode(dataset.annotation_dict(r), f"annotations[{r}]")
                                 for r in range(len(dataset.annotations))]
            self._row_of = {int(i): r for r, i in enumerate(dataset.annotations.ids)}
        annotations = list(self._annotations)
        for annotation_id, record in replaced.items():
            annotations[self._row_of[annotation_id]] = self._encode(record, f"annotation {annotation_id}")
        with atomic_path(path) as tmp:
            with open(tmp, "w", encoding="utf-8") as handle:
                handle.write('{"info":' + self._encode(dataset.info, "info"))
                handle.write(',"licenses":' + self._encode(dataset.licenses, "licenses"))
                handle.write(',"categories":' + self._encode(dataset.categories, "categories"))
                for key, texts in (("images", self._images), ("annotations", annotations)):
                    handle.write(f',"{key}":[')
                    for number, text in enumerate(texts):
                        handle.write(",\n" + text if number else text)
                    handle.write("]")
                handle.write("}\n")
                handle.flush()
                os.fsync(handle.fileno())
        self._annotations = annotations


class CocoSource:
    """A COCO file and its images folder; corrections go to ``out_path`` (the whole dataset, corrected).

    When ``out_path`` already exists (an earlier session's corrections) editing resumes from it; the ``edits``
    record is always measured against ``annotations_path``, the file as it came.
    """

    kind = "coco"

    def __init__(self, annotations_path: str | os.PathLike, images_dir: str | os.PathLike,
                 out_path: str | os.PathLike, image_ids: Sequence[int] | None = None):
        self.source_path, self.out_path = Path(annotations_path), Path(out_path)
        self.images_dir = Path(images_dir)
        if self.out_path.resolve() == self.source_path.resolve():
            raise AnnotateError(f"{self.out_path}: --out must be a new file; the source annotations are never written")
        self.original = load_coco(self.source_path)
        if not self.images_dir.is_dir():
            raise AnnotateError(f"{self.images_dir}: images folder not found (for {self.source_path})")
        self._images_root = self.images_dir.resolve()
        if self.out_path.exists():
            self.base = load_coco(self.out_path)
            if set(self.base.image_ids) != set(self.original.image_ids):
                raise AnnotateError(f"{self.out_path}: exists but holds other images than {self.source_path}; "
                                    f"give another --out (or move that file away) to start afresh")
            logger.info("%s: resuming from the corrections saved there", self.out_path)
        else:
            self.base = self.original
        queue = list(self.original.image_ids) if image_ids is None else [int(i) for i in image_ids]
        unknown = [i for i in queue if not self.original.has_image(i)]
        if unknown:
            raise AnnotateError(f"{self.source_path}: no image with id {', '.join(map(str, unknown[:10]))} (--ids)")
        if not queue:
            raise AnnotateError(f"{self.source_path}: no images to edit")
        self.queue = queue
        #: image id -> why it cannot be shown (not found, or its path leaves the images folder)
        self.missing = {i: why for i in queue if (why := self._unavailable(i))}
        if len(self.missing) == len(queue):
            first = self.original.image(queue[0]).file_name
            raise AnnotateError(f"{self.images_dir}: none of the {len(queue)} images of {self.source_path} is there "
                                f"(first: {first!r}); is --images the right folder?")
        if self.missing:
            logger.warning("%s: %d of %d images are missing (they are shown as errors and cannot be saved)",
                           self.images_dir, len(self.missing), len(queue))
        self.revisions = {i: 0 for i in queue}
        self.saved: set[int] = set()
        self._replaced: dict[int, dict] = {}
        self._writer = _CorrectedWriter(self.base)
        self._out_state = _file_state(self.out_path)
        self.lock = threading.Lock()

    # --- items ---------------------------------------------------------------------------------------------
    def items(self) -> list[dict]:
        return [{"key": str(i), "label": self.original.image(i).file_name, "saved": i in self.saved,
                 "missing": i in self.missing} for i in self.queue]

    def _image_id(self, key: str) -> int:
        try:
            image_id = int(key)
        except (TypeError, ValueError):
            raise AnnotateError(f"no image {key!r} in this session") from None
        if image_id not in self.revisions:
            raise AnnotateError(f"image id {image_id} is not one of this session's images")
        return image_id

    def _image_path(self, image_id: int, check: bool = True) -> Path:
        """The image file, confined to the images folder (a ``file_name`` with ``..`` or an absolute path that
        leaves it is refused)."""
        file_name = self.original.image(image_id).file_name
        problem = link_problem(self._images_root, self._images_root / file_name)  # the one image-folder rule
        try:
            path = Path(os.path.realpath(self._images_root / file_name))
        except (OSError, RuntimeError, ValueError):
            problem = problem or "cannot be followed"
        if problem is None and self._images_root not in path.parents:
            problem = "leaves the images folder"
        if problem is not None:
            raise AnnotateError(f"{self.source_path}: image {image_id}: file_name {file_name!r} {problem} "
                                f"{self.images_dir}")
        if check and not path.is_file():
            raise AnnotateError(f"{self.images_dir}: image {image_id}: {file_name!r} not found")
        return path

    def _unavailable(self, image_id: int) -> str | None:
        try:
            path = self._image_path(image_id, check=False)
        except AnnotateError as error:
            return str(error)
        if not path.is_file():
            return f"{self.original.image(image_id).file_name}: image file not found in {self.images_dir}"
        return None

    def _record(self, annotation_id: int, row: int) -> dict:
        return self._replaced.get(annotation_id) or self.base.annotation_dict(row)

    def _rows(self, image_id: int) -> list[int]:
        return [int(r) for r in self.base.annotation_rows(image_id) if not self.base.annotations.iscrowd[r]]

    def item(self, key: str) -> dict:
        image_id = self._image_id(key)
        image = self.original.image(image_id)
        figures = []
        for row in self._rows(image_id):
            annotation_id = int(self.base.annotations.ids[row])
            record = self._record(annotation_id, row)
            keypoints = record.get("keypoints")
            figures.append({
                "id": annotation_id,
                "bbox": [float(v) for v in record["bbox"]],
                "mask": mask_to_runs(_segmentation_mask(record.get("segmentation"), image.height, image.width)),
                "keypoints": None if keypoints is None else np.asarray(keypoints, float).reshape(-1, 3).tolist(),
                "edits": record.get(EDITS_KEY),
            })
        error = self.missing.get(image_id)
        return {"key": key, "kind": self.kind, "label": image.file_name, "width": image.width,
                "height": image.height, "revision": self.revisions[image_id], "figures": figures, "error": error,
                "joint_names": list(KEYPOINT_NAMES), "bones": [list(b) for b in SKELETON],
                "flip_pairs": [list(p) for p in KEYPOINT_FLIP_PAIRS], "visibility": True}

    def _pixels(self, image_id: int) -> np.ndarray:
        record = self.original.image(image_id)
        path = self._image_path(image_id)
        try:
            image = load_image(path, mode="RGB")
        except ImageLoadError as error:
            raise AnnotateError(str(error)) from None
        if image.shape[:2] != (record.height, record.width):
            raise AnnotateError(f"{path}: image is {image.shape[1]}x{image.shape[0]} but {self.source_path} says "
                                f"width={record.width}, height={record.height} (see `amateur-drawings data "
                                f"check-images`)")
        return image

    def image_bytes(self, key: str) -> tuple[bytes, str]:
        return _encode(self._pixels(self._image_id(key)), ".jpg"), "image/jpeg"

    def segment(self, key: str, box: object) -> list[int]:
        image_id = self._image_id(key)
        image = self._pixels(image_id)
        box_xywh = _checked_box(box, image.shape[1], image.shape[0], f"image {image_id}")
        return mask_to_runs(_segment(image, box_xywh, f"image {image_id}"))

    # --- saving ----------------------------------------------------------------------------------------------
    def save(self, key: str, revision: object, figures: object) -> dict:
        image_id = self._image_id(key)
        image = self.original.image(image_id)
        where = f"image {image_id} ({image.file_name})"
        if image_id in self.missing:
            raise AnnotateError(f"{where}: {self.missing[image_id]}, so it cannot be saved")
        if revision != self.revisions[image_id]:
            raise StaleSaveError(f"{where} was saved by another page (now revision {self.revisions[image_id]}, this "
                                 f"page loaded revision {revision}): reload the image to see the newer work")
        if _file_state(self.out_path) != self._out_state:
            raise StaleSaveError(f"{self.out_path} changed on disk since this editor read it (another editor or "
                                 f"program); nothing was saved: restart the editor to continue from it")
        rows = {int(self.base.annotations.ids[r]): r for r in self._rows(image_id)}
        if not isinstance(figures, list) or sorted(f.get("id") if isinstance(f, dict) else None
                                                   for f in figures) != sorted(rows):
            raise AnnotateError(f"{where}: the save must hold annotations {sorted(rows)}")
        original_rows = {int(self.original.annotations.ids[r]): int(r)
                         for r in self.original.annotation_rows(image_id)}
        replaced = {}
        for figure in figures:
            annotation_id = int(figure["id"])
            fig_where = f"{where}, annotation {annotation_id}"
            current = self._record(annotation_id, rows[annotation_id])
            original = self.original.annotation_dict(original_rows[annotation_id])
            replaced[annotation_id] = self._corrected(current, original, figure, image.width, image.height, fig_where)
        self._writer.write(self.out_path, replaced)  # on failure the file and the session stay as they were
        self._replaced.update(replaced)
        self._out_state = _file_state(self.out_path)
        self.revisions[image_id] += 1
        self.saved.add(image_id)
        edits = {str(i): record[EDITS_KEY] for i, record in replaced.items()}
        return {"revision": self.revisions[image_id], "edits": edits,
                "message": f"saved {image.file_name} to {self.out_path}"}

    @staticmethod
    def _corrected(current: dict, original: dict, figure: dict, width: int, height: int, where: str) -> dict:
        """The annotation record after a save: changed parts rewritten (an edited mask as compressed RLE, exact),
        untouched parts kept as they were, and the ``edits`` record measured against the source file."""
        record = dict(current)
        box = _checked_box(figure.get("bbox"), width, height, where)
        if not np.allclose(box, current["bbox"], rtol=0, atol=1e-9):
            record["bbox"] = [_number(v) for v in box]
        mask = runs_to_mask(figure.get("mask"), height, width, f"{where}.mask")
        if not np.array_equal(mask, _segmentation_mask(current.get("segmentation"), height, width)):
            if not mask.any():
                raise AnnotateError(f"{where}.mask: the mask is empty; a figure needs at least one pixel")
            record["segmentation"] = mask_to_rle(mask)
            record["area"] = int(mask.sum())
        if current.get("keypoints") is not None:
            keypoints = _checked_keypoints(figure.get("keypoints"), len(KEYPOINT_NAMES), width, height, where)
            if not np.allclose(keypoints, np.reshape(current["keypoints"], (-1, 3)), rtol=0, atol=1e-9):
                record["keypoints"] = [_number(v) for v in keypoints.reshape(-1)]
                record["num_keypoints"] = int((keypoints[:, 2] > 0).sum())
        elif figure.get("keypoints") is not None:
            raise AnnotateError(f"{where}: this annotation has no keypoints to edit")
        record[EDITS_KEY] = {
            "bbox": not np.allclose(record["bbox"], original["bbox"], rtol=0, atol=1e-6),
            "mask": not np.array_equal(_segmentation_mask(record.get("segmentation"), height, width),
                                       _segmentation_mask(original.get("segmentation"), height, width)),
            "keypoints": (record.get("keypoints") is not None and original.get("keypoints") is not None
                          and not np.allclose(record["keypoints"], original["keypoints"], rtol=0, atol=1e-6)),
        }
        return record


class CharacterSource:
    """One character folder (``texture.png``, ``mask.png``, ``char_cfg.yaml``), edited in place.

    The box is a crop of the texture (initially all of it): a smaller box crops the texture and the mask and
    shifts the joints. Before the first save the three original files (and ``joint_overlay.png``, when the
    reference tool wrote one) are copied to ``annotate_backup/``; a save then replaces the files together (all or
    none), and ``annotate_edits.json`` records which parts a person changed. A ``joint_overlay.png`` (the reference's picture
    of the rig, for a person to check it) is redrawn from the saved joints, so it never shows the old rig; a folder
    without one gets none.
    """

    kind = "character"

    def __init__(self, folder: str | os.PathLike):
        from amateur_drawings.animate.character import CONFIG_FILE

        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise AnnotateError(f"{self.folder}: not a folder (annotate takes a COCO .json file with --images and "
                                f"--out, or a character folder)")
        if not (self.folder / CONFIG_FILE).is_file():
            raise AnnotateError(f"{self.folder}: no {CONFIG_FILE}, so not a character folder (one holds "
                                f"texture.png, mask.png and {CONFIG_FILE}, as `animate --save-character` writes)")
        from amateur_drawings.sample_data import SAMPLE_DATA_DIR

        if SAMPLE_DATA_DIR in self.folder.resolve().parents:
            raise AnnotateError(f"{self.folder}: a character shipped with the toolkit; copy it first (cp -r "
                                f"{self.folder} my_char) and annotate the copy")
        self.revision = 0
        self.saved = False
        self.lock = threading.Lock()
        self._load()

    def _files(self) -> list[Path]:
        """The files a save writes: the three of a character, the edits record, then the joint overlay."""
        from amateur_drawings.animate.character import CONFIG_FILE, JOINT_OVERLAY_FILE, MASK_FILE, TEXTURE_FILE

        return [self.folder / name for name in (TEXTURE_FILE, MASK_FILE, CONFIG_FILE, CHARACTER_EDITS_FILE,
                                                JOINT_OVERLAY_FILE)]

    def _load(self) -> None:
        from amateur_drawings.animate.character import load_character

        self.character = load_character(self.folder)
        self._state = [_file_state(path) for path in self._files()]

    def items(self) -> list[dict]:
        return [{"key": "character", "label": self.folder.name, "saved": self.saved, "missing": False}]

    def _check_key(self, key: str) -> None:
        if key != "character":
            raise AnnotateError(f"no item {key!r} in this session (a character folder has one: 'character')")

    def _edits(self) -> dict | None:
        path = self.folder / CHARACTER_EDITS_FILE
        if not path.is_file():
            return None
        try:
            return read_json_file(path, "character edits").get(EDITS_KEY)
        except (AmateurDrawingsError, AttributeError):
            return None

    def item(self, key: str) -> dict:
        self._check_key(key)
        character = self.character
        skeleton = character.skeleton
        return {"key": key, "kind": self.kind, "label": self.folder.name, "width": character.width,
                "height": character.height,
                "revision": self.revision, "error": None,
                "figures": [{"id": 0, "bbox": [0.0, 0.0, float(character.width), float(character.height)],
                             "mask": mask_to_runs(character.mask),
                             "keypoints": [[float(x), float(y), 2.0] for x, y in skeleton.positions],
                             "edits": self._edits()}],
                "joint_names": list(skeleton.names), "bones": [list(b) for b in skeleton.bones()],
                "flip_pairs": _name_flip_pairs(skeleton.names), "visibility": False}

    def image_bytes(self, key: str) -> tuple[bytes, str]:
        self._check_key(key)
        return _encode(self.character.texture, ".png"), "image/png"

    def segment(self, key: str, box: object) -> list[int]:
        self._check_key(key)
        texture = self.character.texture
        box_xywh = _checked_box(box, texture.shape[1], texture.shape[0], str(self.folder))
        return mask_to_runs(_segment(texture, box_xywh, str(self.folder)))

    def save(self, key: str, revision: object, figures: object) -> dict:
        from amateur_drawings.animate.character import (JOINT_OVERLAY_FILE, Character, check_joint_positions,
                                                        joint_overlay_png, save_character)

        self._check_key(key)
        where = str(self.folder)
        if revision != self.revision:
            raise StaleSaveError(f"{where} was saved by another page (now revision {self.revision}, this page loaded "
                                 f"revision {revision}): reload to see the newer work")
        if [_file_state(path) for path in self._files()] != self._state:
            raise StaleSaveError(f"{where}: its files changed on disk since this editor read them; nothing was "
                                 f"saved: reload the page to edit the newer files")
        if not (isinstance(figures, list) and len(figures) == 1 and isinstance(figures[0], dict)):
            raise AnnotateError(f"{where}: the save must hold the one figure of the character")
        figure, character = figures[0], self.character
        width, height = character.width, character.height
        x, y, w, h = _checked_box(figure.get("bbox"), width, height, where)
        x0, y0 = int(round(x)), int(round(y))
        x1, y1 = min(width, int(round(x + w))), min(height, int(round(y + h)))
        if x1 - x0 < 2 or y1 - y0 < 2:
            raise AnnotateError(f"{where}: the box [{x}, {y}, {w}, {h}] crops the texture to under 2x2 px")
        mask = runs_to_mask(figure.get("mask"), height, width, f"{where}.mask")
        keypoints = _checked_keypoints(figure.get("keypoints"), len(character.skeleton.names), width, height, where,
                                       inside=False)
        cropped_mask = mask[y0:y1, x0:x1]
        if not cropped_mask.any():
            raise AnnotateError(f"{where}: the mask is empty inside the box; a character needs figure pixels")
        positions = keypoints[:, :2] - (x0, y0)
        check_joint_positions(character.skeleton.names, positions, x1 - x0, y1 - y0, f"{where}.keypoints")
        changed = {"bbox": (x0, y0, x1, y1) != (0, 0, width, height),
                   "mask": not np.array_equal(mask, character.mask),
                   "keypoints": not np.allclose(positions + (x0, y0), character.skeleton.positions, rtol=0,
                                                atol=1e-6)}
        previous = self._edits() or {}
        edits = {part: bool(changed[part] or previous.get(part)) for part in EDIT_PARTS}
        self._backup()
        corrected = Character(texture=np.ascontiguousarray(character.texture[y0:y1, x0:x1]),
                              mask=np.ascontiguousarray(cropped_mask),
                              skeleton=character.skeleton.with_positions(positions), name=character.name)
        record = json.dumps({EDITS_KEY: edits, "backup": BACKUP_DIR}, indent=1, ensure_ascii=False)
        extra = {CHARACTER_EDITS_FILE: record.encode("utf-8")}
        if self._files()[4].is_file():  # the reference's picture of the rig: redrawn, never left showing the old one
            extra[JOINT_OVERLAY_FILE] = joint_overlay_png(corrected)
        save_character(corrected, self.folder, extra)  # all files or none
        self._load()
        self.revision += 1
        self.saved = True
        return {"revision": self.revision, "edits": {"0": edits}, "reload": True,
                "message": f"saved {self.folder} (originals in {BACKUP_DIR}/)"}

    def _backup(self) -> None:
        """Copy the original files (the three of a character and a joint overlay) to ``annotate_backup/`` once,
        complete or not at all."""
        backup = self.folder / BACKUP_DIR
        if backup.is_dir():
            return
        partial = self.folder / f".{BACKUP_DIR}.partial"
        shutil.rmtree(partial, ignore_errors=True)
        partial.mkdir()
        files = self._files()
        for path in files[:3] + [path for path in files[4:] if path.is_file()]:
            shutil.copy2(path, partial / path.name)
        os.replace(partial, backup)


def _name_flip_pairs(names: Sequence[str]) -> list[list[int]]:
    """Index pairs of joints named ``left_*`` / ``right_*``."""
    pairs = []
    for index, name in enumerate(names):
        if name.startswith("left_") and f"right_{name[5:]}" in names:
            pairs.append([index, list(names).index(f"right_{name[5:]}")])
    return pairs


def open_source(path: str | os.PathLike, images_dir: str | os.PathLike | None = None,
                out_path: str | os.PathLike | None = None, image_ids: Sequence[int] | None = None):
    """A :class:`CocoSource` for a ``.json`` file (needs ``images_dir`` and ``out_path``), else a
    :class:`CharacterSource` for a folder."""
    path = Path(path)
    if path.is_dir():
        if images_dir is not None or out_path is not None or image_ids:
            raise AnnotateError(f"{path}: a character folder is edited in place; --images, --out and --ids are for "
                                f"a COCO file")
        return CharacterSource(path)
    if not path.exists():
        raise AnnotateError(f"{path}: no such file or folder")
    if images_dir is None or out_path is None:
        raise AnnotateError(f"{path}: a COCO file needs --images DIR (its images) and --out FILE (the corrected "
                            f"copy; the source is never written)")
    return CocoSource(path, images_dir, out_path, image_ids)


