"""Character folders (the reference project's format) and building characters from keypoints or COCO ground truth.

A folder holds ``texture.png`` (RGBA, the cropped drawing), ``mask.png`` (8-bit, nonzero on the figure) and
``char_cfg.yaml`` (``width`` and ``height`` as plain ints, ``skeleton`` as a list of ``{name, parent, loc}``, with a
``root`` whose parent is null; ``loc`` is ``[x, y]`` in texture pixels). Any joint names and count are taken: the
retarget config names the joints it drives, and retargeting checks them.
"""

from __future__ import annotations

import io
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import yaml
from PIL import Image

from amateur_drawings.animate.errors import CharacterError
from amateur_drawings.animate.rig import Skeleton, skeleton_from_keypoints, skeleton_from_table
from amateur_drawings.config.loader import read_yaml_file
from amateur_drawings.errors import ConfigError, ImageLoadError
from amateur_drawings.util.fileio import atomic_write_bytes, finish_pending_writes, write_files_together
from amateur_drawings.images.load import load_image
from amateur_drawings.safety.limits import MAX_CHARACTER_JOINTS, LimitError, check_image_size

TEXTURE_FILE = "texture.png"
MASK_FILE = "mask.png"
CONFIG_FILE = "char_cfg.yaml"
#: What the reference tool also writes: the photo (as it resized it) and where the texture lies in it; and a
#: picture of the joints over the texture, for a person to check the rig.
PHOTO_FILE, BOX_FILE = "image.png", "bounding_box.yaml"
JOINT_OVERLAY_FILE = "joint_overlay.png"


@dataclass(frozen=True, eq=False)
class Character:
    """A drawn figure ready to rig: ``texture`` ``(H, W, 4)`` uint8 RGBA, ``mask`` ``(H, W)`` bool, its skeleton."""

    texture: np.ndarray
    mask: np.ndarray
    skeleton: Skeleton
    name: str = "character"

    @property
    def width(self) -> int:
        return int(self.texture.shape[1])

    @property
    def height(self) -> int:
        return int(self.texture.shape[0])


def load_character(folder: str | os.PathLike) -> Character:
    """Read a character folder; :class:`CharacterError` names the missing file or the inconsistent field."""
    folder = Path(folder)
    if folder.is_dir():
        finish_pending_writes(folder)  # a save killed after its commit point is completed first
    if not folder.is_dir():
        raise CharacterError(f"{folder}: not a character folder (expected a directory with {TEXTURE_FILE}, "
                             f"{MASK_FILE} and {CONFIG_FILE})")
    for name in (TEXTURE_FILE, MASK_FILE, CONFIG_FILE):
        if not (folder / name).is_file():
            raise CharacterError(f"{folder}: missing {name} (a character folder needs {TEXTURE_FILE}, {MASK_FILE} "
                                 f"and {CONFIG_FILE})")
    config_path = folder / CONFIG_FILE
    try:
        config = read_yaml_file(config_path)
    except ConfigError as error:
        raise CharacterError(str(error)) from None
    if not isinstance(config, dict):
        raise CharacterError(f"{config_path}: expected a mapping with width, height and skeleton")
    for key in ("width", "height", "skeleton"):
        if key not in config:
            raise CharacterError(f"{config_path}: missing field {key!r}")
    width, height = config["width"], config["height"]
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (width, height)):
        raise CharacterError(f"{config_path}: width and height must be positive integers, got {width!r}, {height!r}")
    check_image_size(width, height, str(config_path), "character")
    skeleton = skeleton_from_config(config["skeleton"], config_path)
    check_joint_positions(skeleton.names, skeleton.positions, width, height, str(config_path))

    try:
        texture = load_image(folder / TEXTURE_FILE, mode="RGBA")
        mask = load_image(folder / MASK_FILE, mode="L")
    except ImageLoadError as error:
        raise CharacterError(str(error)) from None
    for name, array in ((TEXTURE_FILE, texture), (MASK_FILE, mask)):
        if array.shape[:2] != (height, width):
            raise CharacterError(
                f"{folder / name}: image is {array.shape[1]}x{array.shape[0]} but {CONFIG_FILE} says "
                f"width={width}, height={height}"
            )
    figure = mask > 0
    if not figure.any():
        raise CharacterError(f"{folder / MASK_FILE}: the mask is empty (no figure pixels)")
    return Character(texture=texture, mask=figure, skeleton=skeleton, name=folder.name)


#: The reference writes ``bounding_box.yaml`` in the photo's frame resized to this long side
#: (AnimatedDrawings ``image_to_annotations.py`` resizes every photo to a 1,000 px long side before detecting).
REFERENCE_FRAME_LONG_SIDE_PX = 1000
#: The photo's names in a reference character folder (``original_img.png``: the reference's char4).
PHOTO_FILES = (PHOTO_FILE, "original_img.png")
#: A texture counts as found in the photo when its gray pixels correlate at least this much with the photo's there.
MIN_TEXTURE_MATCH = 0.5


@dataclass(frozen=True)
class TexturePlace:
    """Where the texture lies in the photo: texture pixel ``(u, v)`` is at ``(x + u * scale, y + v * scale)``;
    ``frame``: how it was found (``"bounding_box.yaml in the photo's frame"``, ``"... in a 1000 px frame"`` or
    ``"template search"``); ``match``: the normalised correlation of the texture with the photo there."""

    x: float
    y: float
    scale: float
    frame: str
    match: float


def _gray(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY).astype(np.float32)


def _match_at(photo_gray: np.ndarray, texture_gray: np.ndarray, x: float, y: float, scale: float) -> float:
    """Normalised correlation of the texture with the photo's pixels where ``(x, y, scale)`` puts it (-1 outside)."""
    height, width = texture_gray.shape
    x1, y1 = x + width * scale, y + height * scale
    if x < -1 or y < -1 or x1 > photo_gray.shape[1] + 1 or y1 > photo_gray.shape[0] + 1 or scale <= 0:
        return -1.0
    affine = np.array([[scale, 0.0, x + 0.5 * scale - 0.5], [0.0, scale, y + 0.5 * scale - 0.5]])
    patch = cv2.warpAffine(photo_gray, affine, (width, height), flags=cv2.INTER_AREA | cv2.WARP_INVERSE_MAP,
                           borderMode=cv2.BORDER_REPLICATE)
    a, b = patch - patch.mean(), texture_gray - texture_gray.mean()
    denominator = float(np.sqrt((a * a).sum() * (b * b).sum()))
    return float((a * b).sum() / denominator) if denominator > 0 else -1.0


def _template_search(photo_gray: np.ndarray, texture_gray: np.ndarray) -> tuple[float, float, float, float]:
    """``(x, y, scale, match)`` of the texture in the photo by multi-scale template matching: coarse on a copy of
    at most 640 px, then the scale refined in 2% steps at that place."""
    factor = min(1.0, 640 / max(photo_gray.shape))
    small = cv2.resize(photo_gray, None, fx=factor, fy=factor, interpolation=cv2.INTER_AREA) if factor < 1 \
        else photo_gray
    height, width = texture_gray.shape
    best = (-2.0, 0.0, 0.0, 1.0)
    fit = min(small.shape[0] / height, small.shape[1] / width)
    for fraction in np.geomspace(0.08, 1.0, 40):  # the texture's size over the largest that fits
        size = fit * fraction
        tw, th = int(round(width * size)), int(round(height * size))
        if tw < 8 or th < 8 or tw > small.shape[1] or th > small.shape[0]:
            continue
        template = cv2.resize(texture_gray, (tw, th), interpolation=cv2.INTER_AREA)
        scores = cv2.matchTemplate(small, template, cv2.TM_CCOEFF_NORMED)
        _, value, _, (px, py) = cv2.minMaxLoc(scores)
        if value > best[0]:
            best = (value, px / factor, py / factor, tw / width / factor)
    _, x, y, scale = best
    # Refine the scale about the centre found, in the full photo.
    cx, cy = x + width * scale / 2, y + height * scale / 2
    refined = max(((_match_at(photo_gray, texture_gray, cx - width * s / 2, cy - height * s / 2, s), s)
                   for s in scale * np.linspace(0.9, 1.1, 11)), key=lambda pair: pair[0])
    scale = refined[1]
    return cx - width * scale / 2, cy - height * scale / 2, scale, refined[0]


def locate_texture(photo: np.ndarray, texture: np.ndarray, box_ltrb: tuple[int, int, int, int] | None,
                   source: str) -> TexturePlace:
    """Where ``texture`` lies in ``photo``. ``bounding_box.yaml`` (``box_ltrb``) may be in the photo's own frame
    or, as the reference writes it, in the photo resized to a 1,000 px long side while ``image.png`` is kept at
    another size: each frame the box fits is tried and the one where the texture matches the photo best is kept.
    Without a box (or when it matches in no frame), the texture is searched for at every scale. Raises
    :class:`CharacterError` naming ``source`` when the texture matches nowhere (below :data:`MIN_TEXTURE_MATCH`)."""
    photo_gray, texture_gray = _gray(photo), _gray(texture)
    height, width = texture_gray.shape
    long_side = max(photo.shape[:2])
    tried = []
    if box_ltrb is not None:
        left, top, right, bottom = box_ltrb
        frames = {"bounding_box.yaml in the photo's frame": 1.0}
        if long_side != REFERENCE_FRAME_LONG_SIDE_PX:
            frames[f"bounding_box.yaml in a {REFERENCE_FRAME_LONG_SIDE_PX} px frame"] = \
                long_side / REFERENCE_FRAME_LONG_SIDE_PX
        for frame, factor in frames.items():
            if right <= left or bottom <= top:
                break
            # The box holds the texture: its size gives the texture's scale in that frame (both axes agree).
            scale_x, scale_y = (right - left) * factor / width, (bottom - top) * factor / height
            if abs(scale_x / scale_y - 1) > 0.05:
                continue
            place = (left * factor, top * factor, (scale_x + scale_y) / 2)
            tried.append((_match_at(photo_gray, texture_gray, *place), frame, place))
    if not tried or max(tried)[0] < MIN_TEXTURE_MATCH:
        x, y, scale, match = _template_search(photo_gray, texture_gray)
        tried.append((match, "template search", (x, y, scale)))
    match, frame, (x, y, scale) = max(tried, key=lambda item: item[0])
    if match < MIN_TEXTURE_MATCH:
        boxes = f"box {box_ltrb} in any frame, nor" if box_ltrb is not None else "no bounding_box.yaml, and"
        raise CharacterError(f"{source}: the {width}x{height} texture is not in the {photo.shape[1]}x"
                              f"{photo.shape[0]} photo ({boxes} a search at every scale found it: best match "
                              f"{match:.2f} < {MIN_TEXTURE_MATCH})")
    return TexturePlace(float(x), float(y), float(scale), frame, float(match))


def _read_box(box_file: Path) -> tuple[int, int, int, int]:
    try:
        box = read_yaml_file(box_file)
        return tuple(int(box[key]) for key in ("left", "top", "right", "bottom"))  # type: ignore[return-value]
    except (ConfigError, TypeError, KeyError, ValueError, OverflowError) as error:
        raise CharacterError(f"{box_file}: needs integer left, top, right, bottom ({error})") from None


@dataclass(frozen=True, eq=False)
class CharacterPhoto:
    """A character folder's photo and where its texture lies in it (:class:`TexturePlace`)."""

    path: Path
    image: np.ndarray  # (H, W, 3) uint8 RGB, the photo as its file holds it (EXIF orientation applied)
    x: float
    y: float
    scale: float
    frame: str
    match: float

    def place_mask(self, mask: np.ndarray) -> np.ndarray:
        """The texture's bool mask in the photo's pixels."""
        to_photo = np.array([[self.scale, 0.0, self.x + 0.5 * self.scale - 0.5],
                             [0.0, self.scale, self.y + 0.5 * self.scale - 0.5]])
        return cv2.warpAffine(np.asarray(mask, np.uint8) * 255, to_photo, (self.image.shape[1], self.image.shape[0]),
                              flags=cv2.INTER_LINEAR) >= 128

    def place_keypoints(self, keypoints: np.ndarray) -> np.ndarray:
        """``(K, 3)`` texture keypoints moved into the photo (unlabelled rows stay zero)."""
        moved = np.array(keypoints, np.float64, copy=True)
        moved[:, :2] = np.where(moved[:, 2:] > 0, moved[:, :2] * self.scale + [self.x, self.y], 0.0)
        return moved


def load_character_photo(folder: str | os.PathLike, texture: np.ndarray) -> CharacterPhoto | None:
    """A character folder's photo (``image.png``, or the reference's ``original_img.png``) and where its
    ``texture`` lies in it (:func:`locate_texture`: ``bounding_box.yaml`` in whichever frame it was written in, or a
    search); None when the folder has no photo. :class:`CharacterError` names the file when the texture is not in it."""
    folder = Path(folder)
    photo = next((folder / name for name in PHOTO_FILES if (folder / name).is_file()), None)
    if photo is None:
        return None
    box_file = folder / BOX_FILE
    box = _read_box(box_file) if box_file.is_file() else None
    try:
        image = load_image(photo, mode="RGB")
    except ImageLoadError as error:
        raise CharacterError(str(error)) from None
    place = locate_texture(image, np.asarray(texture)[..., :3], box, str(photo))
    return CharacterPhoto(photo, image, place.x, place.y, place.scale, place.frame, place.match)



def skeleton_from_config(entries: object, source: str | os.PathLike) -> Skeleton:
    """The skeleton of a ``char_cfg.yaml``'s ``skeleton`` list (``{name, parent, loc}`` rows, any order, one
    ``root``); :class:`CharacterError` naming ``source`` and the row otherwise."""
    if not isinstance(entries, list) or not entries:
        raise CharacterError(f"{source}: skeleton must be a non-empty list of {{name, parent, loc}}")
    if len(entries) > MAX_CHARACTER_JOINTS:
        raise LimitError(f"{source}: skeleton has {len(entries):,} joints, above the limit of {MAX_CHARACTER_JOINTS:,}")
    rows = []
    for index, entry in enumerate(entries):
        if not isinstance(entry, dict) or not {"name", "parent", "loc"} <= set(entry):
            raise CharacterError(f"{source}: skeleton[{index}] must have name, parent and loc")
        loc = entry["loc"]
        if not (isinstance(loc, (list, tuple)) and len(loc) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in loc)):
            raise CharacterError(f"{source}: skeleton[{index}] ({entry['name']}): loc must be [x, y], got {loc!r}")
        rows.append((str(entry["name"]), None if entry["parent"] is None else str(entry["parent"]), tuple(loc)))
    roots = [name for name, parent, _ in rows if parent is None]
    if roots != ["root"]:
        raise CharacterError(f"{source}: skeleton needs one joint named 'root' with parent null, found {roots}")
    try:
        return skeleton_from_table(_parents_first(rows, source))
    except CharacterError as error:
        raise CharacterError(f"{source}: {error}") from None


def check_joint_positions(names: Sequence[str], positions: np.ndarray, width: int, height: int, where: str) -> None:
    """Joints may lie outside the texture (a pose model's joints often do, a little), but not further than the
    texture's own size: anything beyond is a broken file (1e6 px in a 168x199 texture), refused naming the joint
    rather than moved."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    far = ~np.isfinite(positions).all(axis=1) | (positions[:, 0] < -width) | (positions[:, 0] > 2 * width) \
        | (positions[:, 1] < -height) | (positions[:, 1] > 2 * height)
    if far.any():
        k = int(np.flatnonzero(far)[0])
        x, y = positions[k]
        raise CharacterError(f"{where}: joint {names[k]!r} at ({x:g}, {y:g}) lies more than the texture's own size "
                             f"outside the {width}x{height} texture")


def _parents_first(rows: list, source: Path) -> list:
    """The joints reordered so that every parent precedes its children (the reference accepts any order), keeping
    the file's order otherwise; :class:`CharacterError` naming a parent that is not a joint, or a cycle."""
    names = [name for name, _, _ in rows]
    for index, (name, parent, _) in enumerate(rows):
        if parent is not None and parent not in names:
            raise CharacterError(f"{source}: skeleton[{index}] ({name}): parent {parent!r} is not a joint of the "
                                 "skeleton")
    placed: set[str] = set()
    ordered: list = []
    while len(ordered) < len(rows):
        before = len(ordered)
        for row in rows:  # in file order: a file listing parents first keeps its order
            if row[0] not in placed and (row[1] is None or row[1] in placed):
                ordered.append(row)
                placed.add(row[0])
        if len(ordered) == before:
            stuck = [name for name, _, _ in rows if name not in placed]
            raise CharacterError(f"{source}: skeleton: the parents of {', '.join(stuck)} form a cycle")
    return ordered


def save_character(character: Character, folder: str | os.PathLike,
                   extra_files: dict[str, bytes] | None = None) -> Path:
    """Write ``character`` as a reference-compatible folder and return the folder. The three files (and
    ``extra_files``, name -> bytes, such as the editor's record) are replaced together (:func:`write_files_together`):
    after a ``kill -9`` at any point the folder holds the old character or the new one."""
    folder = Path(folder)
    skeleton = character.skeleton
    entries = [
        {
            "loc": [int(round(float(x))) for x in skeleton.positions[index]],
            "name": name,
            "parent": None if skeleton.parents[index] < 0 else skeleton.names[int(skeleton.parents[index])],
        }
        for index, name in enumerate(skeleton.names)
    ]
    config = {"height": character.height, "skeleton": entries, "width": character.width}
    contents = {TEXTURE_FILE: _png(Image.fromarray(np.ascontiguousarray(character.texture), mode="RGBA")),
                MASK_FILE: _png(Image.fromarray(np.where(character.mask, 255, 0).astype(np.uint8), mode="L")),
                CONFIG_FILE: yaml.safe_dump(config, sort_keys=True).encode("utf-8"), **(extra_files or {})}
    return write_files_together(folder, contents)


def _png(image: Image.Image) -> bytes:
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


def joint_overlay(character: Character) -> np.ndarray:
    """The texture on white with each bone and joint drawn (``(H, W, 3)`` uint8 RGB), as the reference tool's
    ``joint_overlay.png`` shows a rig: black bones, a dot per joint, its name beside it."""
    alpha = character.texture[..., 3:].astype(np.float32) / 255.0
    canvas = np.ascontiguousarray(np.round(character.texture[..., :3] * alpha + 255.0 * (1.0 - alpha))
                                  .astype(np.uint8))
    points = [tuple(int(round(float(v))) for v in position) for position in character.skeleton.positions]
    for parent, child in character.skeleton.bones():
        cv2.line(canvas, points[parent], points[child], (0, 0, 0), 2, cv2.LINE_AA)
    for (x, y), name in zip(points, character.skeleton.names):
        cv2.circle(canvas, (x, y), 5, (220, 30, 30), -1, cv2.LINE_AA)
        cv2.putText(canvas, name, (x + 7, y + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    return canvas


def joint_overlay_png(character: Character) -> bytes:
    """:func:`joint_overlay` as the bytes of ``joint_overlay.png``."""
    return _png(Image.fromarray(joint_overlay(character), mode="RGB"))


def save_joint_overlay(character: Character, folder: str | os.PathLike) -> Path:
    """``folder/joint_overlay.png`` of :func:`joint_overlay`, written atomically."""
    return atomic_write_bytes(Path(folder) / JOINT_OVERLAY_FILE, joint_overlay_png(character))


def character_from_keypoints(
    image: np.ndarray,
    mask: np.ndarray,
    keypoints: np.ndarray,
    crop_xywh: Sequence[float] | None = None,
    name: str = "character",
) -> Character:
    """Build a character from an image, its figure mask and COCO keypoints ``(17, 3)``, all in image pixels.

    ``crop_xywh`` (``[x, y, w, h]``) crops all three first, as the reference crops to the detected box; the
    mask's largest connected region is kept. Raises :class:`CharacterError` when the mask has no figure.
    """
    image = np.asarray(image)
    mask = np.asarray(mask) > 0
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        raise CharacterError(f"image must be uint8 (H, W, 3) or (H, W, 4), got {image.dtype} {image.shape}")
    if mask.shape != image.shape[:2]:
        raise CharacterError(
            f"mask is {mask.shape[1]}x{mask.shape[0]} but the image is {image.shape[1]}x{image.shape[0]}"
        )
    keypoints = np.array(keypoints, dtype=np.float64)
    if crop_xywh is not None:
        x, y, w, h = (float(v) for v in crop_xywh)
        x0, y0 = max(0, int(np.floor(x))), max(0, int(np.floor(y)))
        x1, y1 = min(image.shape[1], int(np.ceil(x + w))), min(image.shape[0], int(np.ceil(y + h)))
        if x1 - x0 < 2 or y1 - y0 < 2:
            raise CharacterError(
                f"crop {tuple(crop_xywh)} leaves no image (image is {image.shape[1]}x{image.shape[0]})"
            )
        image, mask = image[y0:y1, x0:x1], mask[y0:y1, x0:x1]
        keypoints[:, :2] -= (x0, y0)
    mask = largest_region(mask)
    if mask is None:
        raise CharacterError("the mask has no figure pixels: nothing to animate")
    if image.shape[2] == 3:
        image = np.concatenate([image, np.full(image.shape[:2] + (1,), 255, np.uint8)], axis=2)
    return Character(texture=np.ascontiguousarray(image), mask=mask, skeleton=skeleton_from_keypoints(keypoints),
                     name=name)


def largest_region(mask: np.ndarray) -> np.ndarray | None:
    """The largest 8-connected region of a bool mask, holes filled; ``None`` when the mask is empty."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return None
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    region = (labels == largest).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(region)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled.astype(bool)


def character_from_coco(
    dataset,
    annotation_id: int,
    images_dir: str | os.PathLike,
    padding: float = 0.05,
) -> Character:
    """A character straight from COCO ground truth: the annotation's box (grown by ``padding`` of its size), its
    polygon or RLE mask (the image-processing segmentation when it has none) and its 17 keypoints."""
    from amateur_drawings.segment.image_processing import segment

    rows = np.flatnonzero(dataset.annotations.ids == annotation_id)
    if rows.size == 0:
        raise CharacterError(f"{getattr(dataset, 'source', 'dataset')}: no annotation id {annotation_id}")
    annotation = dataset.annotation_at(int(rows[0]))
    if annotation.keypoints is None:
        raise CharacterError(f"annotation {annotation_id}: has no keypoints; a rig needs the 17 COCO keypoints")
    record = dataset.image(annotation.image_id)
    image = load_image(Path(images_dir) / record.file_name, mode="RGB")
    x, y, w, h = annotation.bbox_xywh
    crop = (x - padding * w, y - padding * h, w * (1 + 2 * padding), h * (1 + 2 * padding))
    if annotation.has_mask:
        mask = annotation.mask(image.shape[0], image.shape[1])
    else:
        mask = segment(image, bbox_xywh=annotation.bbox_xywh).mask
    return character_from_keypoints(image, mask, annotation.keypoints, crop_xywh=crop,
                                    name=f"{Path(record.file_name).stem}_{annotation_id}")
