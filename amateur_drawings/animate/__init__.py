"""Animate a drawn figure (paper, Animation): character folder or photo -> rig, mesh, ARAP, BVH retargeting with
twisted perspective -> GIF / MP4. numpy, SciPy, OpenCV and onnxruntime only: importing this package imports no torch.

Model: :mod:`character` (folders), :mod:`rig`, :mod:`mesh`, :mod:`bvh`. Controller: :mod:`arap`, :mod:`retarget`,
:mod:`animation`. View: :mod:`render`. Photo path: :mod:`pipeline`. One call to written files with timings:
:func:`animate_character_folder` and :func:`animate_photo` (:mod:`api`).
"""

from amateur_drawings.animate.animation import (
    Clip, RiggedCharacter, animate, builtin_motions, output_fps, resolve_motion, rig_character, write_clip,
)
from amateur_drawings.animate.api import AnimationResult, animate_character, animate_character_folder, animate_photo
from amateur_drawings.animate.bvh import BvhMotion, load_bvh, parse_bvh
from amateur_drawings.animate.character import (
    Character, character_from_coco, character_from_keypoints, load_character, save_character,
)
from amateur_drawings.animate.errors import AnimationError, BvhError, CharacterError

__all__ = [
    "AnimationError", "AnimationResult", "BvhError", "BvhMotion", "Character", "CharacterError", "Clip",
    "RiggedCharacter", "animate", "animate_character", "animate_character_folder", "animate_photo", "builtin_motions",
    "character_from_coco", "character_from_keypoints", "load_bvh", "load_character", "output_fps", "parse_bvh",
    "resolve_motion", "rig_character", "save_character", "write_clip",
]
