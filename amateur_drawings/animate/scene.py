"""AnimatedDrawings MVC scenes: several characters, each with its motion and retarget config, seen by the
reference's camera over a background colour or image, written to the scene's GIF / MP4 (or ``--out``).

The geometry is the reference's: a character's rig lives in world units of its texture's longer side (1 unit =
``max(width, height)`` pixels, y up), its root at ``char_starting_location`` plus the retargeted root motion, in the
plane z = that location's z; the camera sits at ``CAMERA_POS`` looking along ``-CAMERA_FWD`` (the reference's
camera "renders out of its rear") with a 35 degree vertical field of view, over ``WINDOW_DIMENSIONS``. Characters
are drawn in the order the scene lists them, later ones over earlier ones, as the reference draws them with the
depth test off. Frames play at the first character's BVH frame time (``controller.FRAME_TIME`` overrides) for as
long as the longest clip; a shorter clip holds its last frame.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from amateur_drawings.animate.animation import Motion, RiggedCharacter, load_motion, rig_character
from amateur_drawings.animate.character import CONFIG_FILE, load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.reference_configs import MvcConfig, load_mvc_config, resolve_reference_path
from amateur_drawings.animate.output.gif import gif_fps
from amateur_drawings.animate.render import Canvas, composite
from amateur_drawings.animate.retarget import Retargeted, prepare_motion, resample_indices, retarget
from amateur_drawings.animate.retarget_plan import RetargetPlan, plan_for_motion
from amateur_drawings.errors import AmateurDrawingsError
from amateur_drawings.safety.limits import check_deformation, check_fps, check_frame_count, check_frame_size

logger = logging.getLogger(__name__)

#: The reference's perspective camera (animated_drawings/view/utils.py): vertical field of view and near plane.
FIELD_OF_VIEW_DEG = 35.0
NEAR = 0.1


@dataclass(eq=False)
class SceneCharacter:
    """One entry of ``scene.ANIMATED_CHARACTERS``, loaded and rigged."""

    rigged: RiggedCharacter
    motion: Motion
    plan: RetargetPlan
    character_cfg: Path
    motion_cfg: Path
    retarget_cfg: Path


@dataclass(eq=False)
class Scene:
    """An MVC config with its characters loaded and rigged, and its background image (RGB) when it names one."""

    config: MvcConfig
    source: Path
    characters: list[SceneCharacter]
    background: np.ndarray | None


def load_scene(path: str | os.PathLike, stand_ins: bool = False) -> Scene:
    """Read an MVC config (a path, or one written as in the reference's tree: ``examples/config/mvc/...``) and
    everything it names, its relative paths resolved by
    :func:`~amateur_drawings.animate.reference_configs.resolve_reference_path` (the project's stand-ins for the
    reference's char5, char6 and jesse_dance.bvh only with ``stand_ins``); errors name the config file and the key
    of a missing file."""
    from amateur_drawings.animate.reference_configs import reference_example

    path = reference_example(str(path)) or Path(path)
    config = load_mvc_config(path)
    for flag in ("ADD_FLOOR", "ADD_AD_RETARGET_BVH"):
        if getattr(config.scene, flag):
            logger.warning("%s: scene.%s is not drawn here (only the characters and the background are)", path, flag)
    if config.view.DRAW_AD_COLOR:
        logger.warning("%s: view.DRAW_AD_COLOR is not drawn here (the texture, the rig and mesh lines are)", path)
    characters = []
    for number, entry in enumerate(config.scene.ANIMATED_CHARACTERS):
        key = f"scene.ANIMATED_CHARACTERS[{number}]"
        character_cfg, motion_cfg, retarget_cfg = (
            resolve_reference_path(getattr(entry, field), path, f"{key}.{field}", stand_ins=stand_ins)
            for field in ("character_cfg", "motion_cfg", "retarget_cfg"))
        folder = character_cfg.parent if character_cfg.is_file() else character_cfg
        if character_cfg.is_file() and character_cfg.name != CONFIG_FILE:
            raise AnimationError(f"{path}: {key}.character_cfg: {character_cfg} must be a {CONFIG_FILE} beside its "
                                 "texture.png and mask.png")
        character = load_character(folder)
        motion = load_motion(motion_cfg, stand_ins=stand_ins)
        plan = plan_for_motion(motion.bvh, retarget_cfg, motion.settings)
        characters.append(SceneCharacter(rig_character(character), motion, plan, character_cfg, motion_cfg,
                                         retarget_cfg))
    background = None
    if config.view.BACKGROUND_IMAGE:
        from amateur_drawings.images.load import load_image

        image_path = resolve_reference_path(config.view.BACKGROUND_IMAGE, path, "view.BACKGROUND_IMAGE",
                                            stand_ins=stand_ins)
        try:
            background = load_image(image_path, mode="RGB")
        except AmateurDrawingsError as error:
            raise AnimationError(f"{path}: view.BACKGROUND_IMAGE: {error}") from None
    return Scene(config, path, characters, background)


def camera_matrix(position: Sequence[float], forward: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The camera's world-to-camera rotation ``(3, 3)`` and its position, as the reference's ``look_at`` builds
    them: right = +Y x fwd, up = fwd x right, and the camera looks along -fwd."""
    fwd = np.asarray(forward, dtype=np.float64)
    tmp = np.array([0.0, 1.0, 0.0])
    if np.allclose(fwd, tmp) or np.allclose(fwd, -tmp):
        tmp[0] += 0.001
    right = np.cross(tmp, fwd)
    up = np.cross(fwd, right)
    axes = [v / max(np.linalg.norm(v), 1e-5) for v in (right, up, fwd)]
    return np.stack(axes), np.asarray(position, dtype=np.float64)


def project_to_window(points: np.ndarray, rotation: np.ndarray, position: np.ndarray, width: int,
                      height: int) -> tuple[np.ndarray, np.ndarray]:
    """World points ``(..., 3)`` -> window pixels ``(..., 2)`` (y down) and whether each is in front of the near
    plane, through the reference's perspective projection."""
    camera = (points - position) @ rotation.T
    depth = -camera[..., 2]
    focal = 1.0 / np.tan(np.deg2rad(FIELD_OF_VIEW_DEG) / 2.0)
    safe = np.maximum(depth, 1e-9)
    x_ndc = focal * (height / width) * camera[..., 0] / safe
    y_ndc = focal * camera[..., 1] / safe
    return np.stack([(x_ndc + 1.0) / 2.0 * width, (1.0 - y_ndc) / 2.0 * height], axis=-1), depth > NEAR


def character_to_window(points: np.ndarray, root_px: np.ndarray, unit_px: float, start: Sequence[float],
                        view) -> tuple[np.ndarray, np.ndarray]:
    """A character's texture-pixel points ``(..., 2)`` -> window pixels and whether each is in front of the near
    plane: the reference's world (1 unit = ``unit_px``, the texture's longer side; y up; the drawn root ``root_px``
    at ``start``, the retarget config's ``char_starting_location``) seen through the scene's camera (``view``: its
    ``CAMERA_POS``, ``CAMERA_FWD`` and ``WINDOW_DIMENSIONS``)."""
    start = np.asarray(start, dtype=np.float64)
    world = np.concatenate([(points - root_px) * (1.0, -1.0) / unit_px + start[:2],
                            np.full(points.shape[:-1] + (1,), start[2])], axis=-1)
    rotation, position = camera_matrix(view.CAMERA_POS, view.CAMERA_FWD)
    width, height = view.WINDOW_DIMENSIONS
    return project_to_window(world, rotation, position, width, height)


def _over(under: np.ndarray, layer: np.ndarray) -> np.ndarray:
    """Porter-Duff "over" of two RGBA uint8 frames (straight alpha), computed inside the layer's bounding box."""
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(layer[..., 3]))
    out = under.copy()
    if w == 0 or h == 0:
        return out
    top = layer[y:y + h, x:x + w].astype(np.float32) / 255.0
    bottom = under[y:y + h, x:x + w].astype(np.float32) / 255.0
    alpha = top[..., 3:4] + bottom[..., 3:4] * (1.0 - top[..., 3:4])
    colour = top[..., :3] * top[..., 3:4] + bottom[..., :3] * bottom[..., 3:4] * (1.0 - top[..., 3:4])
    mixed = np.concatenate([np.where(alpha > 0, colour / np.maximum(alpha, 1e-12), 0.0), alpha], axis=-1)
    out[y:y + h, x:x + w] = np.clip(np.round(mixed * 255.0), 0, 255).astype(np.uint8)
    return out


#: Overlay colours (RGBA): the reference draws its rig and mesh lines in flat colours over the texture.
RIG_COLOUR = (230, 40, 40, 255)
MESH_LINE_COLOUR = (40, 40, 40, 255)


def draw_overlays(frame: np.ndarray, view, triangles: np.ndarray, vertices: np.ndarray, skeleton,
                  joints: np.ndarray) -> None:
    """``DRAW_AD_MESH_LINES``: every mesh edge; ``DRAW_AD_RIG``: every bone and joint; drawn into ``frame``."""
    if view.DRAW_AD_MESH_LINES:
        polygons = np.round(vertices[triangles] * 16).astype(np.int32)  # 4 fractional bits
        cv2.polylines(frame, list(polygons), True, MESH_LINE_COLOUR, 1, cv2.LINE_AA, shift=4)
    if view.DRAW_AD_RIG:
        points = np.round(joints).astype(np.int32)
        for parent, child in skeleton.bones():
            cv2.line(frame, tuple(map(int, points[parent])), tuple(map(int, points[child])), RIG_COLOUR, 2,
                     cv2.LINE_AA)
        for point in points:
            cv2.circle(frame, tuple(map(int, point)), 3, RIG_COLOUR, -1, cv2.LINE_AA)


def stack_layers(layers: Sequence[np.ndarray], clear: Sequence[float], background: np.ndarray | None) -> np.ndarray:
    """One window frame: the characters' RGBA layers (one or more), first to last, over the background image (the
    window's size) or the clear colour (RGBA, 0-1)."""
    if background is not None or clear[3] >= 1.0:
        rgb = background if background is not None else tuple(int(round(255 * v)) for v in clear[:3])
        for layer in layers:  # over an opaque base: the exact integer blend
            rgb = composite(layer, rgb)
        return np.dstack([rgb, np.full(rgb.shape[:2], 255, np.uint8)])
    if clear[3] <= 0.0:  # transparent: the first layer is the frame so far (its empty pixels are clear)
        frame = layers[0]
    else:
        frame = np.empty(layers[0].shape, np.uint8)
        frame[:] = np.round(np.asarray(clear) * 255.0).astype(np.uint8)
        frame = _over(frame, layers[0])
    for layer in layers[1:]:
        frame = _over(frame, layer)
    return frame


@dataclass(eq=False)
class SceneClip:
    """A scene's window frames (RGBA), their rate, and each character's retargeted poses."""

    frames: list[np.ndarray]
    fps: float
    retargeted: list[Retargeted]


def scene_rig_rules(scene: Scene, rig_rules: str | None = None) -> str:
    """The rules a scene's characters are posed by: ``rig_rules`` when given, else the scene file's ``rig_rules``
    key, else "reference" (a scene is the reference's format: its users expect the reference's animation)."""
    return rig_rules or scene.config.rig_rules or "reference"


def scene_frames(scene: Scene, fps: float | None = None, max_frames: int | None = None, facing: str = "auto",
                 for_gif: bool = False, rig_rules: str | None = None):
    """The scene retargeted and deformed, not yet drawn: ``(count, fps, retargeted, draw)``, where ``draw(f)`` draws
    window frame ``f`` as ``(H, W, 4)`` uint8 RGBA (alpha 0 where the clear colour is transparent). Frames play at
    ``fps`` (default: the scene's rate; ``for_gif``: lowered to a rate a GIF plays), posed by
    :func:`scene_rig_rules`; one frame is drawn at a time, so a streamed scene holds no clip in memory."""
    rules = scene_rig_rules(scene, rig_rules)
    view = scene.config.view
    width, height = view.WINDOW_DIMENSIONS
    prepared = [prepare_motion(c.motion.bvh, c.plan, c.motion.settings) for c in scene.characters]
    times = [p.frame_time_s for p in prepared]
    if any(abs(t - times[0]) > 1e-9 for t in times):
        logger.warning("%s: the characters' BVH frame times differ (%s); playing at the first one's", scene.source,
                       ", ".join(f"{t:g}" for t in times))
    frame_time = scene.config.controller.FRAME_TIME
    where = f"{scene.source}: controller.FRAME_TIME" if frame_time and not fps else "animate --scene: --fps"
    fps = check_fps(fps or 1.0 / (frame_time or times[0]), where)
    if for_gif:
        fps = gif_fps(fps)
    count = max(len(resample_indices(len(p.positions), p.frame_time_s, fps, max_frames)) for p in prepared)
    check_frame_size(width, height, f"{scene.source}: view.WINDOW_DIMENSIONS")
    check_frame_count(count, width, height, f"{scene.source}: the scene's clip", kept=False)
    for character in scene.characters:
        check_deformation(count, character.rigged.mesh.num_vertices, f"{scene.source}: the scene's clip")
    background = None
    if scene.background is not None:
        background = cv2.resize(scene.background, (width, height), interpolation=cv2.INTER_AREA)
    canvas = Canvas(width=width, height=height, origin=(0.0, 0.0), scale=1.0)
    posed = []  # per character: its retargeting, window vertices, which frames are in view, window joints
    for character, prep in zip(scene.characters, prepared):
        times_s = np.arange(count) / fps
        indices = np.clip(np.round(times_s / prep.frame_time_s).astype(np.int64), 0, len(prep.positions) - 1)
        skeleton = character.rigged.character.skeleton
        result = retarget(prep, skeleton, "twisted", facing, indices, rig_rules=rules)  # type: ignore[arg-type]
        vertices = character.rigged.deform(result.joint_positions)
        root = skeleton.positions[int(np.flatnonzero(skeleton.parents < 0)[0])]
        unit = float(max(character.rigged.character.width, character.rigged.character.height))
        posed.append((character, result, vertices, root, unit))

    def draw(f: int) -> np.ndarray:
        layers = []
        for character, result, vertices, root, unit in posed:
            # Projected one frame at a time: the whole clip's window coordinates and their temporaries would be
            # several times the deformed clip.
            screen, visible = character_to_window(vertices[f], root, unit, character.plan.start_location, view)
            if not visible.all():  # behind the camera
                layers.append(np.zeros((height, width, 4), np.uint8))
                continue
            if view.DRAW_AD_TXTR:
                layer = character.rigged.renderer.render(screen, result.draw_order[f], canvas)
            else:
                layer = np.zeros((height, width, 4), np.uint8)
            if view.DRAW_AD_RIG or view.DRAW_AD_MESH_LINES:
                joints, _ = character_to_window(result.joint_positions[f], root, unit, character.plan.start_location,
                                                view)
                draw_overlays(layer, view, character.rigged.mesh.triangles, screen,
                              character.rigged.character.skeleton, joints)
            layers.append(layer)
        return stack_layers(layers, view.CLEAR_COLOR, background)

    return count, fps, [result for _, result, _, _, _ in posed], draw


def render_scene(scene: Scene, fps: float | None = None, max_frames: int | None = None,
                 facing: str = "auto", for_gif: bool = False, rig_rules: str | None = None) -> SceneClip:
    """Every frame of the scene (:func:`scene_frames`, same options), kept: for a file, :func:`animate_scene`
    streams them instead."""
    count, fps, results, draw = scene_frames(scene, fps, max_frames, facing, for_gif, rig_rules)
    width, height = scene.config.view.WINDOW_DIMENSIONS
    check_frame_count(count, width, height, f"{scene.source}: the kept clip")
    return SceneClip([draw(f) for f in range(count)], fps, results)


def scene_output(scene: Scene, outputs: Sequence[str | os.PathLike] | None) -> list[Path]:
    """``outputs`` when given, else the scene's ``OUTPUT_VIDEO_PATH`` (relative to the current directory, as the
    reference writes it); a scene without one (``MODE: interactive``) needs ``--out``."""
    if outputs:
        paths = [Path(p) for p in outputs]
    else:
        configured = scene.config.output_path()
        if configured is None:
            raise AnimationError(f"{scene.source}: the scene has no output video (controller.MODE is "
                                 f"{scene.config.controller.MODE!r}: the reference opens a window); give --out "
                                 "FILE.gif or FILE.mp4")
        paths = [Path(configured)]
    for path in paths:
        if path.suffix.lower() not in (".gif", ".mp4"):
            raise AnimationError(f"{path}: output must end in .gif or .mp4")
    return paths


def animate_scene(path: str | os.PathLike, outputs: Sequence[str | os.PathLike] | None = None, *,
                  max_frames: int | None = None, facing: str = "auto", fps: float | None = None,
                  rig_rules: str | None = None, stand_ins: bool = False):
    """Render an MVC scene to its output video (or ``outputs``); an
    :class:`~amateur_drawings.animate.api.AnimationResult` with per-stage timings. ``rig_rules``: see
    :func:`scene_rig_rules` (default: the scene's key, else "reference"); ``stand_ins``: see :func:`load_scene`."""
    from amateur_drawings.animate.animation import open_outputs, stream_frames
    from amateur_drawings.animate.api import AnimationResult

    timings: dict[str, float] = {}
    start = time.perf_counter()
    scene = load_scene(path, stand_ins=stand_ins)
    timings["load scene, rig characters"] = time.perf_counter() - start
    paths = scene_output(scene, outputs)
    start = time.perf_counter()
    count, fps, results, draw = scene_frames(scene, fps=fps, max_frames=max_frames, facing=facing,
                                             for_gif=any(p.suffix.lower() == ".gif" for p in paths),
                                             rig_rules=rig_rules)
    clear = tuple(int(round(255 * v)) for v in scene.config.view.CLEAR_COLOR[:3])
    for out in paths:
        out.parent.mkdir(parents=True, exist_ok=True)

    def sinks(samples: list[np.ndarray]):
        timings["retarget, ARAP, palette frames"] = time.perf_counter() - start
        return open_outputs(paths, samples, fps, mp4_colour=clear)  # type: ignore[arg-type]

    # Each frame goes to every writer as it is drawn (encoding on another core) and is not kept.
    size_wh = stream_frames([None] * count, lambda f, out=None: draw(f), sinks, keep=False)  # type: ignore[list-item]
    timings["render+encode"] = time.perf_counter() - start - timings["retarget, ARAP, palette frames"]
    first = results[0]
    return AnimationResult(
        outputs=paths, timings_s=timings, frames=count, fps=fps, size_wh=(int(size_wh[0]), int(size_wh[1])),
        vertices=sum(c.rigged.mesh.num_vertices for c in scene.characters), planes=dict(first.planes),
        facing=str(first.facing), camera="scene", character=scene.characters[0].rigged.character,
        extra={"scene": str(scene.source), "rig_rules": first.rig_rules,
               "characters": [{"character": str(c.character_cfg), "motion": str(c.motion_cfg),
                               "retarget": str(c.retarget_cfg), "planes": dict(r.planes),
                               "unmapped": list(r.unmapped)}
                              for c, r in zip(scene.characters, results)]},
    )
