"""Animate a drawn figure (paper, Animation): character folder or photo -> rig, mesh, ARAP, BVH retargeting with
twisted perspective -> GIF / MP4. numpy, SciPy, OpenCV and onnxruntime only: importing this package imports no torch.

Model: :mod:`character` (folders), :mod:`rig`, :mod:`mesh`, :mod:`bvh`. Controller: :mod:`arap`, :mod:`retarget`,
:mod:`animation`. View: :mod:`render` (frames), :mod:`output` (GIF, MP4 and the sink that encodes while the next
frame is drawn). Photo path: :mod:`pipeline`. One call to written files with timings:
:func:`animate_character_folder` and :func:`animate_photo` (:mod:`api`). The AnimatedDrawings reference's configs
(motion, retarget, MVC scene): :mod:`reference_configs`, :mod:`scene` (:func:`animate_scene`).
"""

from amateur_drawings.util.lazy_exports import lazy_exports

#: Each public name and the module that defines it: imported on first use (PEP 562), so that importing one light
#: module of this package (``amateur_drawings.animate.bvh``, ``.errors``) does not import SciPy, OpenCV and pydantic.
_EXPORTS = {
    "animation": ("Clip", "Motion", "RiggedCharacter", "animate", "builtin_motions", "load_motion", "output_fps",
                  "resolve_motion", "rig_character", "write_clip"),
    "api": ("AnimationResult", "animate_character", "animate_character_folder", "animate_photo"),
    "bvh": ("BvhMotion", "load_bvh", "parse_bvh"),
    "character": ("Character", "character_from_coco", "character_from_keypoints", "load_character", "save_character"),
    "errors": ("AnimationError", "BvhError", "CharacterError"),
    "scene": ("animate_scene", "load_scene", "render_scene"),
}
_MODULE_OF = {name: f"{__name__}.{module}" for module, names in _EXPORTS.items() for name in names}
__getattr__, __dir__ = lazy_exports(globals(), _MODULE_OF)


__all__ = [
    "AnimationError", "AnimationResult", "BvhError", "BvhMotion", "Character", "CharacterError", "Clip", "Motion",
    "RiggedCharacter", "animate", "animate_character", "animate_character_folder", "animate_photo", "animate_scene",
    "builtin_motions", "character_from_coco", "character_from_keypoints", "load_bvh", "load_character", "load_motion",
    "load_scene", "output_fps", "parse_bvh", "render_scene", "resolve_motion", "rig_character", "save_character",
    "write_clip",
]
