"""One call from a character folder, or from a photo and the exported ONNX models, to written GIF / MP4 files.

:func:`animate_character_folder` and :func:`animate_photo` are what the CLI and the quickstart need: they rig the
character, retarget and render the motion, write every output and return the paths with per-stage wall-clock
timings. torch-free (onnxruntime is imported only by the photo path).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from amateur_drawings.animate.animation import DEFAULT_FPS, animate_to, output_fps, pose, rig_character
from amateur_drawings.animate.bvh import BvhMotion
from amateur_drawings.animate.character import Character, load_character, save_character
from amateur_drawings.animate.errors import AnimationError


@dataclass(eq=False)
class AnimationResult:
    """What one animation call wrote. ``timings_s`` maps stage names (in the order they ran) to wall seconds;
    ``total_s`` is their sum. Frames are encoded while they are rendered (:func:`animate_to`), so drawing and
    writing are one stage, ``render+encode``, after ``rig (mesh, ARAP set-up)`` and ``retarget, ARAP, palette
    frames``."""

    outputs: list[Path]
    timings_s: dict[str, float]
    frames: int
    fps: float
    size_wh: tuple[int, int]
    vertices: int
    planes: dict[str, str]
    facing: str
    camera: str
    character: Character
    detections: int | None = None
    bbox_xywh: list[float] | None = None
    extra: dict = field(default_factory=dict)

    @property
    def total_s(self) -> float:
        return float(sum(self.timings_s.values()))

    def summary(self) -> dict:
        """A JSON-ready dict (what ``amateur-drawings animate`` prints)."""
        out = {"outputs": [str(p) for p in self.outputs], "frames": self.frames, "fps": round(self.fps, 3),
               "size_wh": list(self.size_wh), "vertices": self.vertices, "planes": self.planes,
               "facing": self.facing, "camera": self.camera,
               "timings_s": {k: round(v, 3) for k, v in self.timings_s.items()}, "seconds": round(self.total_s, 2)}
        if self.detections is not None:
            out.update(detections=self.detections, bbox_xywh=self.bbox_xywh)
        out.update(self.extra)
        return out


def animate_character(
    character: Character,
    motion: BvhMotion | str | os.PathLike = "zombie",
    outputs: Sequence[str | os.PathLike] = ("zombie.gif",),
    *,
    fps: float = DEFAULT_FPS,
    projection: str = "twisted",
    facing: str = "auto",
    retarget_config: str | os.PathLike | None = None,
    max_frames: int | None = None,
    max_size_px: int = 512,
    camera: str = "auto",
    background: np.ndarray | None = None,
    timings_s: dict[str, float] | None = None,
    rig_rules: str | None = None,
) -> AnimationResult:
    """Rig ``character``, animate it with ``motion`` (a built-in name, a BVH path or a parsed motion) and write
    each of ``outputs`` (``.gif`` transparent, ``.mp4`` over ``background`` or white, ``.glb`` the rigged model with
    the motion: :mod:`amateur_drawings.animate.output.gltf`). Options as
    :func:`amateur_drawings.animate.animation.animate`; ``fps`` is lowered to a GIF's playable rate when any output
    is a GIF."""
    outputs = [Path(p) for p in outputs]
    if not outputs:
        raise AnimationError("animate: give at least one output (.gif, .mp4 or .glb)")
    for out in outputs:
        if out.suffix.lower() not in (".gif", ".mp4", ".glb"):
            raise AnimationError(f"{out}: output must end in .gif, .mp4 or .glb")
    models = [out for out in outputs if out.suffix.lower() == ".glb"]
    videos = [out for out in outputs if out not in models]
    timings = dict(timings_s or {})
    start = time.perf_counter()
    rigged = rig_character(character)
    timings["rig (mesh, ARAP set-up)"] = time.perf_counter() - start
    options = dict(projection=projection, facing=facing, retarget_config=retarget_config, max_frames=max_frames,
                   rig_rules=rig_rules)
    if videos:
        clip, written = animate_to(rigged, motion, videos, background, timings_s=timings, fps=fps,
                                   max_size_px=max_size_px, camera=camera, keep_frames=False, **options)
        poses, fps_out, num_frames, size_wh, camera_used = (clip.retargeted, clip.fps, clip.num_frames,
                                                            clip.size_wh, clip.camera)
    else:  # a model only: the poses, not drawn
        start = time.perf_counter()
        fps = output_fps(models, fps)
        poses, written = pose(rigged, motion, fps, **options), []
        timings["retarget"] = time.perf_counter() - start
        fps_out, num_frames, size_wh, camera_used = fps, len(poses[0].joint_positions), (0, 0), "none"
    first = poses[0]
    for out in models:
        from amateur_drawings.animate.output.gltf import write_gltf  # pygltflib, only for a model

        start = time.perf_counter()
        out.parent.mkdir(parents=True, exist_ok=True)
        written.append(write_gltf(out, rigged, first.joint_positions, fps_out, first.draw_order[0]))
        timings["write glb"] = timings.get("write glb", 0.0) + time.perf_counter() - start
    return AnimationResult(
        outputs=written, timings_s=timings, frames=num_frames, fps=fps_out,
        size_wh=(int(size_wh[0]), int(size_wh[1])), vertices=rigged.mesh.num_vertices,
        planes=dict(first.planes), facing=str(first.facing), camera=camera_used, character=character,
        extra={"rig_rules": first.rig_rules, "retarget": first.retarget},
    )


def animate_character_folder(
    character_dir: str | os.PathLike,
    motion: BvhMotion | str | os.PathLike = "zombie",
    outputs: Sequence[str | os.PathLike] = ("zombie.gif",),
    **options,
) -> AnimationResult:
    """:func:`animate_character` on a character folder (``texture.png``, ``mask.png``, ``char_cfg.yaml``)."""
    start = time.perf_counter()
    character = load_character(character_dir)
    return animate_character(character, motion, outputs,
                             timings_s={"load character": time.perf_counter() - start}, **options)


#: Beside a character saved from a photo: every detection of the photo, as a COCO file of that photo.
CANDIDATES_FILE = "candidates.json"


def write_candidates(path: Path, result, photo: str, photo_hw: tuple[int, int]) -> Path:
    """``candidates.json``: the photo as one COCO image (``file_name`` its name; open it with
    ``amateur-drawings annotate candidates.json --images PHOTO_DIR --out corrected.json``) and one annotation per
    detection, in figure-score order, with ``score``, ``figure_score``, ``rank`` and ``chosen`` (the one animated;
    it carries the predicted joints). ``animate PHOTO --figure RANK`` animates another one."""
    from amateur_drawings.coco.schema import CATEGORY_ID, NUM_KEYPOINTS, category_dict
    from amateur_drawings.util.fileio import atomic_write_json

    height, width = photo_hw
    annotations = []
    for number, candidate in enumerate(result.candidates, start=1):
        x, y, w, h = candidate["box_xywh"]
        x0, y0 = max(0.0, x), max(0.0, y)
        box = [x0, y0, min(float(width), x + w) - x0, min(float(height), y + h) - y0]
        keypoints = [0.0] * (3 * NUM_KEYPOINTS)
        if candidate["chosen"]:
            keypoints = [round(float(v), 2) for point in result.keypoints[:, :2] for v in (*point, 2)]
        annotations.append({"id": number, "image_id": 1, "category_id": CATEGORY_ID, "bbox": box,
                            "area": box[2] * box[3], "iscrowd": 0, "keypoints": keypoints,
                            "num_keypoints": NUM_KEYPOINTS if candidate["chosen"] else 0, **candidate})
    coco = {"images": [{"id": 1, "file_name": Path(photo).name, "width": int(width), "height": int(height)}],
            "annotations": annotations, "categories": [category_dict()]}
    atomic_write_json(path, coco, indent=1)
    return path


def animate_photo(
    photo: str | os.PathLike | np.ndarray,
    detector_onnx,
    pose_onnx,
    motion: BvhMotion | str | os.PathLike = "zombie",
    outputs: Sequence[str | os.PathLike] = ("zombie.gif",),
    *,
    segmentation: str = "image",
    save_character_dir: str | os.PathLike | None = None,
    detection_long_side_px: int | None = 1000,
    figure: int | None = None,
    **options,
) -> AnimationResult:
    """Photo of a drawing -> character (detector, crop, segmentation, pose, rig) -> animation, in one call.

    ``photo``: an image path or an ``(H, W, 3)`` uint8 RGB array. ``detector_onnx`` / ``pose_onnx``: the exported
    model paths, or already loaded :class:`~amateur_drawings.inference.DetectorPredictor` /
    :class:`~amateur_drawings.inference.PosePredictor` (to reuse them across photos; their loading is
    then not timed). Detection runs on a copy of the photo resized to ``detection_long_side_px`` (None: the photo
    as it is), segmentation and pose on the full-resolution crop. ``figure``: animate the candidate of that rank
    instead of the one the figure rule chose (:mod:`amateur_drawings.inference.figure`; the summary lists the
    candidates). ``save_character_dir`` also writes the character folder, with ``candidates.json`` (every
    detection as a COCO file of the photo, which ``amateur-drawings annotate`` opens). Other options as
    :func:`animate_character`.
    """
    from amateur_drawings.animate.pipeline import character_from_photo, load_detector, load_pose
    from amateur_drawings.inference import DetectorPredictor, PosePredictor
    from amateur_drawings.images.load import load_image

    timings: dict[str, float] = {}
    start = time.perf_counter()
    if isinstance(photo, np.ndarray):
        image, name, source = photo, "character", "photo"
    else:
        image, name, source = load_image(photo, mode="RGB"), Path(photo).stem, str(photo)
    timings["load photo"] = time.perf_counter() - start
    start = time.perf_counter()
    detector = detector_onnx if isinstance(detector_onnx, DetectorPredictor) else \
        load_detector(detector_onnx, detection_long_side_px)
    pose = pose_onnx if isinstance(pose_onnx, PosePredictor) else load_pose(pose_onnx)
    timings["load models"] = time.perf_counter() - start
    result = character_from_photo(image, detector, pose, segmentation, name=name, timings_s=timings,  # type: ignore[arg-type]
                                  source=source, figure=figure)
    extra = {}
    if save_character_dir is not None:
        start = time.perf_counter()
        save_character(result.character, save_character_dir)
        write_candidates(Path(save_character_dir) / CANDIDATES_FILE, result, source, image.shape[:2])
        timings["save character"] = time.perf_counter() - start
        extra["character"] = str(save_character_dir)
    animation = animate_character(result.character, motion, outputs, timings_s=timings, **options)
    animation.detections = result.num_detections
    animation.bbox_xywh = [round(float(v), 1) for v in result.bbox_xywh]
    extra.update(box_source=result.box_source, candidates=list(result.candidates),
                 detected_box_xywh=None if result.detected_box_xywh is None else
                 [round(float(v), 1) for v in result.detected_box_xywh])
    animation.extra.update(extra)
    return animation
