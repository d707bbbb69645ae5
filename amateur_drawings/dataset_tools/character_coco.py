"""AnimatedDrawings character folders (``char_cfg.yaml``, ``mask.png``, ``texture.png``) as one COCO keypoint file.

So that ``data compare`` (and everything else that reads COCO) can take real characters. Each folder becomes one
image (its ``texture.png``, or in the photo setting its ``image.png`` placed by ``bounding_box.yaml``; file name
relative to the folders' common parent) with one annotation: the box and RLE
mask of ``mask.png`` and the 17 COCO keypoints mapped from the rig joints (``neck`` is the reference's name for the
nose keypoint, ``*_hand`` the wrists, ``*_foot`` the ankles; see :mod:`amateur_drawings.animate.rig`).
Joints that only one skeleton has are skipped and listed in ``info.skipped_joints``: the rig's ``root``, ``hip``
and ``torso`` (mid-hip and mid-shoulder, recomputed from the hips and shoulders) and any joint of its own (a third
arm, a tail), and COCO's eyes and ears (v = 0, not labelled). A character whose skeleton lacks one of the mapped
joints gets that keypoint unlabelled (v = 0), listed per character in ``info.missing_joints``. ``info.ground_truth``
says where the masks come from: the reference pipeline's image-processing segmentation, so scoring that baseline on
them measures it against its own output.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from amateur_drawings.coco.masks import mask_bbox_xywh, mask_to_rle
from amateur_drawings.coco.schema import CATEGORY_ID, category_dict
from amateur_drawings.errors import AnnotationError

#: COCO keypoints without a rig joint, and rig joints without a COCO keypoint.
COCO_ONLY = ("left_eye", "right_eye", "left_ear", "right_ear")


def character_folders(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """Each path is a character folder or a folder of character folders (``*/char_cfg.yaml``)."""
    from amateur_drawings.animate.character import CONFIG_FILE

    folders: list[Path] = []
    for path in map(Path, paths):
        if (path / CONFIG_FILE).is_file():
            folders.append(path)
            continue
        found = sorted(p.parent for p in path.glob(f"*/{CONFIG_FILE}")) if path.is_dir() else []
        if not found:
            raise AnnotationError(f"{path}: not a character folder (no {CONFIG_FILE}) nor a folder of them")
        folders.extend(found)
    return folders


#: Where a character folder's ground truth comes from, for whoever scores a method on it (``eval segmentation``).
GROUND_TRUTH = {
    "description": "mask.png of AnimatedDrawings character folders, the reference pipeline's image-processing "
                   "segmentation of the drawing as its tool made it",
    "mask_made_by": "image processing",
}
SETTINGS = ("texture", "photo")


def characters_to_coco(paths: Sequence[str | os.PathLike], setting: str = "texture") -> dict:
    """A COCO dict of the character folders in ``paths`` (see :func:`character_folders`).

    ``setting``: ``texture`` (the image is ``texture.png``, the drawing cropped to the figure) or ``photo`` (the
    image is ``image.png``, the whole photo the reference tool resized, with the mask and joints moved to where
    ``bounding_box.yaml`` puts the texture: the setting of a detector, which sees the sheet around the figure)."""
    from amateur_drawings.animate.character import (BOX_FILE, PHOTO_FILE, TEXTURE_FILE, load_character,
                                                    load_character_photo)
    from amateur_drawings.animate.errors import CharacterError
    from amateur_drawings.animate.rig import _FROM_KEYPOINT, keypoints_from_skeleton

    if setting not in SETTINGS:
        raise AnnotationError(f"characters_to_coco: setting must be one of {', '.join(SETTINGS)}, got {setting!r}")

    folders = character_folders(paths)
    parent = Path(os.path.commonpath([str(f.resolve()) for f in folders]))
    if len(folders) == 1:
        parent = parent.parent
    images, annotations, skipped_rig = [], [], set()
    missing: dict[str, list[str]] = {}
    for number, folder in enumerate(folders, start=1):
        try:
            character = load_character(folder)
        except CharacterError as error:
            raise AnnotationError(str(error)) from None
        skeleton = character.skeleton
        keypoints = keypoints_from_skeleton(skeleton)  # joints the skeleton lacks: v = 0
        lacking = [joint for joint in _FROM_KEYPOINT if joint not in skeleton.names]
        if lacking:
            missing[folder.name] = lacking
        skipped_rig.update(set(skeleton.names) - set(_FROM_KEYPOINT))
        mask, image_file, (height, width) = character.mask, TEXTURE_FILE, (character.height, character.width)
        if setting == "photo":
            try:
                photo = load_character_photo(folder, character.texture)
            except CharacterError as error:
                raise AnnotationError(str(error)) from None
            if photo is None:
                raise AnnotationError(f"{folder}: no {PHOTO_FILE}: the photo setting needs {PHOTO_FILE} and "
                                      f"{BOX_FILE} (the reference tool writes both; the shipped characters have "
                                      f"only {TEXTURE_FILE}: use the texture setting)")
            (height, width) = photo.image.shape[:2]
            # The texture's place in the photo, in whichever frame bounding_box.yaml was written (issue 20).
            mask, image_file = photo.place_mask(mask), photo.path.name
            keypoints = photo.place_keypoints(keypoints)
        file_name = (folder.resolve() / image_file).relative_to(parent).as_posix()
        images.append({"id": number, "file_name": file_name, "width": width, "height": height,
                       "attributes": {"character": folder.name}})
        annotations.append({
            "id": number, "image_id": number, "category_id": CATEGORY_ID, "iscrowd": 0,
            "bbox": [float(v) for v in mask_bbox_xywh(mask)], "area": float(mask.sum()),
            "segmentation": mask_to_rle(mask),
            "keypoints": [round(float(v), 2) for v in keypoints.ravel()],
            "num_keypoints": int((keypoints[:, 2] > 0).sum()),
        })
    return {
        "info": {"description": f"AnimatedDrawings character folders under {parent.name or parent}",
                 "setting": setting, "ground_truth": GROUND_TRUTH,
                 "skipped_joints": {"rig_only": sorted(skipped_rig), "coco_only": list(COCO_ONLY)},
                 "missing_joints": missing},
        "licenses": [], "categories": [category_dict()], "images": images, "annotations": annotations,
    }
