"""Character + motion -> frames: the controller tying rig, mesh, ARAP, retargeting and rendering together."""

from __future__ import annotations

import collections
import itertools
import logging
import os
import queue
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from amateur_drawings.animate.arap import ArapDeformer
from amateur_drawings.animate.bvh import BvhMotion, load_bvh
from amateur_drawings.animate.character import Character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.mesh import DEFAULT_TARGET_VERTICES, Mesh, build_mesh, skirt_triangles
from amateur_drawings.safety.limits import (MAX_OUTPUT_FRAMES, MAX_SIDE_PX, check_deformation, check_fps,
                                              check_frame_count, check_frame_size, checked_int)
from amateur_drawings.animate.output.gif import gif_fps, open_gif, write_gif
from amateur_drawings.animate.output.gif_palette import gif_palette, gif_palette_samples
from amateur_drawings.animate.output.mp4 import open_mp4, write_mp4
from amateur_drawings.animate.output.sink import FrameSink
from amateur_drawings.animate.render import MeshRenderer, composite, fit_canvas, side_by_side
from amateur_drawings.sample_data import MOTIONS_DIR  # the shipped clips live with the sample data
from amateur_drawings.animate.retarget import Facing, Projection, Retargeted, prepare_motion, resample_indices, retarget
from amateur_drawings.animate.retarget_plan import MotionSettings, RetargetPlan, plan_for_character

if TYPE_CHECKING:
    from amateur_drawings.animate.retarget_config import RetargetConfig

logger = logging.getLogger(__name__)

DEFAULT_FPS = 25.0


def builtin_motions() -> dict[str, Path]:
    """Shipped clips by name (``zombie``, ``jumping_jacks`` ...); their licence is ``motions/LICENSE``."""
    return {path.stem: path for path in sorted(MOTIONS_DIR.rglob("*.bvh"))}


def resolve_motion(name_or_path: str | os.PathLike) -> Path:
    """A built-in clip's path from its name, or an existing BVH (or motion config YAML) path; a motion config may also
    be named as in the reference's tree (``examples/config/motion/dab.yaml``)."""
    text = str(name_or_path)
    motions = builtin_motions()
    if text in motions:
        return motions[text]
    path = Path(text)
    if path.is_file():
        return path
    from amateur_drawings.animate.reference_configs import reference_example

    example = reference_example(text)
    if example is not None:
        return example
    raise AnimationError(f"motion {text!r}: neither a BVH file nor a built-in motion ({', '.join(motions)}) "
                         "nor a motion config (.yaml)")


@dataclass(frozen=True, eq=False)
class Motion:
    """A parsed clip and, when it came from a reference motion config, that config's settings."""

    bvh: BvhMotion
    settings: MotionSettings | None = None


def is_motion_config(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a motion config (YAML) rather than a BVH file."""
    return Path(path).suffix.lower() in (".yaml", ".yml")


def load_motion(motion: "BvhMotion | Motion | str | os.PathLike", stand_ins: bool = False) -> Motion:
    """A built-in name, a BVH path or a reference motion config (``.yaml``: its ``filepath`` resolved as the
    reference's users expect, the project's stand-in clip only with ``stand_ins``; its frame range, scale, up axis
    and forward joints kept as :class:`MotionSettings`)."""
    if isinstance(motion, Motion):
        return motion
    if isinstance(motion, BvhMotion):
        return Motion(motion)
    path = resolve_motion(motion)
    if not is_motion_config(path):
        return Motion(load_bvh(path))
    from amateur_drawings.animate.reference_configs import load_motion_config, resolve_reference_path

    config = load_motion_config(path)
    bvh = load_bvh(resolve_reference_path(config.filepath, path, "filepath", stand_ins=stand_ins))
    return Motion(bvh, MotionSettings.from_config(config, str(path)))


@dataclass(eq=False)
class RiggedCharacter:
    """A character with its mesh, ARAP deformer (factorised) and renderer: built once, animated many times."""

    character: Character
    mesh: Mesh
    deformer: ArapDeformer
    renderer: MeshRenderer
    setup_s: float = 0.0

    def deform(self, joint_positions: np.ndarray) -> np.ndarray:
        return self.deformer.deform(joint_positions)


def rig_character(character: Character, target_vertices: int = DEFAULT_TARGET_VERTICES,
                  skirt: bool = True) -> RiggedCharacter:
    """Mesh (triangles grouped by their closest bone), ARAP set-up and renderer for ``character``. With ``skirt``,
    a skirt's triangles (:func:`~amateur_drawings.animate.mesh.skirt_triangles`) turn with the pelvis (the root to
    torso bone) and may stretch, instead of folding with the thighs into a pouch between wide-apart legs."""
    start = time.perf_counter()
    mesh = build_mesh(character.mask, character.skeleton, target_vertices=target_vertices)
    skeleton = character.skeleton
    followers = skirt_triangles(mesh, character.mask, skeleton) if skirt else np.zeros(0, np.int64)
    follow = (followers, skeleton.index("root"), skeleton.index("torso")) if len(followers) else None
    deformer = ArapDeformer(mesh.vertices, mesh.triangles, skeleton.positions, follow=follow)
    renderer = MeshRenderer(mesh, character.texture, character.mask)
    setup_s = time.perf_counter() - start
    logger.debug("rig %s: %d vertices, %d triangles, %.3f s",
                 character.name, mesh.num_vertices, len(mesh.triangles), setup_s)
    return RiggedCharacter(character, mesh, deformer, renderer, setup_s)


@dataclass(eq=False)
class Clip:
    """Rendered RGBA frames and the rate they play at."""

    frames: list[np.ndarray]
    fps: float
    retargeted: list[Retargeted] = field(default_factory=list)
    camera: str = "fixed"
    #: Frames drawn and their (width, height): also when ``frames`` was not kept (``animate_to(keep_frames=False)``).
    num_frames: int = 0
    size_wh: tuple[int, int] = (0, 0)


def pose(rigged: RiggedCharacter, motion: BvhMotion | Motion | str | os.PathLike, fps: float = DEFAULT_FPS,
         projection: Projection | str = "twisted", facing: Facing = "auto",
         retarget_config: str | os.PathLike | RetargetConfig | RetargetPlan | None = None,
         max_frames: int | None = None, rig_rules: str | None = None) -> list[Retargeted]:
    """The clip's poses, not drawn: ``motion`` retargeted onto ``rigged`` at ``fps``, one :class:`Retargeted` per
    projection (two for "compare"). Options as :func:`animate`."""
    loaded = load_motion(motion)
    plan = plan_for_character(loaded.bvh, rigged.character.skeleton, retarget_config, loaded.settings)
    prepared = prepare_motion(loaded.bvh, plan, loaded.settings)
    indices = resample_indices(len(prepared.positions), prepared.frame_time_s, fps, max_frames)
    modes = ["twisted", "single"] if projection == "compare" else [projection]
    check_deformation(len(indices) * len(modes), rigged.mesh.num_vertices, "animate: the clip")
    return [retarget(prepared, rigged.character.skeleton, mode, facing, indices, rig_rules)  # type: ignore[arg-type]
            for mode in modes]


def animate(
    rigged: RiggedCharacter,
    motion: BvhMotion | Motion | str | os.PathLike,
    fps: float = DEFAULT_FPS,
    projection: Projection | str = "twisted",
    facing: Facing = "auto",
    retarget_config: str | os.PathLike | RetargetConfig | RetargetPlan | None = None,
    max_frames: int | None = None,
    max_size_px: int = 512,
    camera: str = "auto",
    sinks=None,
    keep_frames: bool = True,
    rig_rules: str | None = None,
) -> Clip:
    """Render ``motion`` on ``rigged`` at ``fps`` (frames resampled from the capture rate, so speed is kept).

    ``motion``: a built-in name, a BVH file or a reference motion config (frame range, up axis ... honoured).
    ``retarget_config``: ours or the reference's (YAML path, or loaded); default: the shipped one for the BVH.
    ``projection``: "twisted" (the paper's), "single" (one PCA plane) or "compare" (both, side by side).
    ``camera``: "fixed" (the whole path in view: the character crosses the frame), "follow" (the view pans with the
    root horizontally, so a long walk keeps the figure large), or "auto": fixed unless the path is over twice as wide
    as the figure.
    ``sinks``: see :func:`animate_to` (which writes the outputs while rendering); with sinks, ``keep_frames=False``
    returns a clip without its ``frames`` (drawn into a few reused buffers while they are encoded).
    ``rig_rules``: "reference" (AnimatedDrawings' poses and root motion) or "drawn" (ours); default: the retarget
    config's format's (see :func:`~amateur_drawings.animate.retarget.retarget`).
    """
    if not keep_frames and sinks is None:
        raise AnimationError("animate: keep_frames=False needs sinks (the frames would be lost)")
    check_options(fps, max_frames, max_size_px)
    results = pose(rigged, motion, fps, projection, facing, retarget_config, max_frames, rig_rules)
    indices = np.arange(len(results[0].joint_positions))
    skeleton = rigged.character.skeleton
    vertex_sets = [rigged.deform(result.joint_positions) for result in results]
    if camera not in ("auto", "fixed", "follow"):
        raise AnimationError(f"camera must be 'auto', 'fixed' or 'follow', got {camera!r}")
    if camera == "auto":
        figure_width = np.ptp(rigged.mesh.vertices[:, 0])
        path_width = max(np.ptp(vertices[..., 0]) for vertices in vertex_sets)
        camera = "follow" if path_width > 2.0 * figure_width else "fixed"
    if camera == "follow":
        root = int(np.flatnonzero(skeleton.parents < 0)[0])
        vertex_sets = [vertices - np.stack([result.joint_positions[:, root, 0] - result.joint_positions[0, root, 0],
                                            np.zeros(len(indices))], axis=1)[:, None, :]
                       for vertices, result in zip(vertex_sets, results)]
    canvas = fit_canvas(vertex_sets, max_size_px=max_size_px // len(results))
    check_frame_size(canvas.width * len(results), canvas.height, "animate: the output frame")
    if keep_frames:
        check_frame_count(len(indices), canvas.width * len(results), canvas.height, "animate: the kept clip")

    single = len(results) == 1
    # Kept frames of one view share one block (one allocation: mapped in huge pages, instead of each fresh frame
    # faulted in 4 KB at a time while it is drawn); frames that are not kept are drawn into reused buffers.
    block = np.zeros((len(indices), canvas.height, canvas.width, 4), np.uint8) if single and keep_frames else None

    def render(f: int, out: np.ndarray | None = None) -> np.ndarray:
        if single:
            target = out if out is not None else None if block is None else block[f]
            return rigged.renderer.render(vertex_sets[0][f], results[0].draw_order[f], canvas, out=target)
        views = [rigged.renderer.render(vertices[f], result.draw_order[f], canvas)
                 for vertices, result in zip(vertex_sets, results)]
        return side_by_side([views[0]], [views[1]])[0]

    frames: list[np.ndarray] = [None] * len(indices)  # type: ignore[list-item]
    if sinks is None:
        frames[:] = [render(f) for f in range(len(indices))]  # at least one: resample_indices gives one or more
        size_wh = (frames[0].shape[1], frames[0].shape[0])
    else:
        pool = _FramePool((canvas.height, canvas.width, 4)) if single and not keep_frames else None
        size_wh = stream_frames(frames, render, sinks, pool, keep=keep_frames)
        if not keep_frames:
            frames = []
    logger.debug("animate: %d frames at %.2f fps, planes %s", len(indices), fps, [r.planes for r in results])
    return Clip(frames=frames, fps=fps, retargeted=results, camera=camera, num_frames=len(indices), size_wh=size_wh)


#: Threads drawing a streamed clip's frames (the C renderer releases the GIL): with the encoding thread beside them,
#: two cores share rendering and encoding instead of one core rendering while the other encodes part of the time.
RENDER_THREADS = 2
#: Frames drawn ahead of the one handed to the writers at most (each holds a buffer of a streamed clip's pool): the
#: second core draws this many while the palette is chosen, before the encoder can start (16 frames of 512 x 448:
#: 15 MB more than drawing one ahead).
RENDER_AHEAD = 16


class _FramePool:
    """Frame buffers drawn over again once every writer is done with them (:meth:`FrameSink.write`'s ``done``):
    a streamed clip that is not kept needs a few frames of memory instead of all of them."""

    def __init__(self, shape: tuple[int, int, int], count: int = FrameSink.QUEUE_FRAMES + 3 + RENDER_AHEAD):
        self._free: queue.Queue = queue.Queue()
        for _ in range(count):
            self._free.put(np.zeros(shape, np.uint8))

    def acquire(self) -> np.ndarray:
        """A cleared buffer (waits while every one is still being encoded)."""
        buffer = self._free.get()
        buffer.fill(0)
        return buffer

    def releaser(self, buffer: np.ndarray, users: int):
        """A ``done`` callback to give every one of ``users`` writers: the last call returns ``buffer``."""
        left, lock = [users], threading.Lock()

        def done() -> None:
            with lock:
                left[0] -= 1
                last = left[0] == 0
            if last:
                self._free.put(buffer)

        if users == 0:
            self._free.put(buffer)
        return done


def stream_frames(frames: list[np.ndarray], render, sinks, pool: _FramePool | None = None,
                  keep: bool = True) -> tuple[int, int]:
    """Render every frame into ``frames`` and hand each to the writers as it is made: ``sinks(samples)`` gets the
    frames :func:`gif_palette_samples` picks (rendered first, for a GIF's palette) and returns the open
    :class:`FrameSink` writers. With a ``pool``, the other frames are drawn into its buffers; with ``keep=False``
    none is kept in ``frames``. Frames are drawn by :data:`RENDER_THREADS` threads, up to :data:`RENDER_AHEAD`
    ahead of the writers (the first ones while the palette is chosen), and written in order. Returns the frames'
    (width, height)."""
    if not frames:
        raise AnimationError("animate: the motion gives no frames to write")
    with ThreadPoolExecutor(RENDER_THREADS, thread_name_prefix="render") as threads:
        numbers = gif_palette_samples(len(frames))
        samples = dict(zip(numbers, threads.map(render, numbers)))

        def drawn(f: int):
            if pool is None:
                return render(f), None
            buffer = pool.acquire()
            return render(f, out=buffer), buffer

        rest = (f for f in range(len(frames)) if f not in samples)
        ahead: collections.deque = collections.deque(
            (f, threads.submit(drawn, f)) for f in itertools.islice(rest, RENDER_AHEAD))
        opened = []
        try:
            opened = sinks([samples[f] for f in sorted(samples)])
            for f in range(len(frames)):
                done = None
                if f in samples:
                    frame = samples.pop(f)
                else:
                    _, future = ahead.popleft()
                    frame, buffer = future.result()
                    if buffer is not None:
                        done = pool.releaser(buffer, len(opened))
                    ahead.extend((f, threads.submit(drawn, f)) for f in itertools.islice(rest, 1))
                frames[f] = frame if keep else None
                for sink in opened:
                    sink.write(frame, done)
            for sink in opened:
                sink.close()
            return frame.shape[1], frame.shape[0]
        except BaseException as error:
            for _, future in ahead:
                future.cancel()
            for sink in opened:
                sink.abort(error)
            raise


def animate_to(
    rigged: RiggedCharacter,
    motion: BvhMotion | Motion | str | os.PathLike,
    outputs: Sequence[str | os.PathLike],
    background: np.ndarray | None = None,
    timings_s: dict[str, float] | None = None,
    **options,
) -> tuple[Clip, list[Path]]:
    """:func:`animate` (same ``options``) writing ``outputs`` while it renders: each frame goes to every output's
    encoding thread (the C LZW for a GIF, or an ffmpeg process) as soon as it is drawn, so encoding runs on another
    core beside rendering instead of after it. A GIF's palette is :func:`gif_palette` of the same sample frames
    :func:`write_gif` would read (rendered first), so the files are the ones :func:`write_clip` writes from the
    finished clip. ``keep_frames=False`` (an option of :func:`animate`) returns the clip without its frames, which are
    then drawn into a few reused buffers (a fraction of the memory, and no fresh pages to fault in).
    ``timings_s`` (when given) gets two stages: ``retarget, ARAP, palette frames`` (up to the writers' start) and
    ``render+encode`` (the other frames drawn and piped, until the last file is complete)."""
    outputs = [Path(out) for out in outputs]
    for out in outputs:
        if out.suffix.lower() not in (".gif", ".mp4"):
            raise AnimationError(f"{out}: output must end in .gif or .mp4")
    if not outputs and not options.get("keep_frames", True):
        raise AnimationError("animate_to: keep_frames=False needs an output (the frames would be lost)")
    fps = options["fps"] = output_fps(outputs, options.get("fps", DEFAULT_FPS))
    start = time.perf_counter()

    def sinks(samples: list[np.ndarray]) -> list[FrameSink]:
        if timings_s is not None:
            timings_s["retarget, ARAP, palette frames"] = time.perf_counter() - start
        return open_outputs(outputs, samples, fps, background)

    clip = animate(rigged, motion, sinks=sinks, **options)
    if timings_s is not None:
        timings_s["render+encode"] = time.perf_counter() - start - timings_s["retarget, ARAP, palette frames"]
    return clip, outputs


def open_outputs(outputs: Sequence[Path], samples: list[np.ndarray], fps: float,
                 background: np.ndarray | None = None,
                 mp4_colour: tuple[int, int, int] = (255, 255, 255)) -> list[FrameSink]:
    """The writers of ``outputs`` (:class:`FrameSink` each), opened for frames like ``samples`` (the
    :func:`gif_palette_samples` frames, which a GIF's palette is made from): over ``background`` (an RGB image) when
    given, else GIFs transparent and MP4s over ``mp4_colour``. On an error, those already open are aborted."""
    height, width = samples[0].shape[:2]
    opened: list[FrameSink] = []
    try:
        for out in outputs:
            if out.suffix.lower() == ".gif":
                if background is None:
                    opened.append(open_gif(out, (width, height), fps, gif_palette(samples, samples=len(samples))))
                else:
                    opaque = [_over(frame, background) for frame in samples]
                    sink = open_gif(out, (width, height), fps, gif_palette(opaque, samples=len(opaque)))
                    opened.append(_Composited(sink, background))
            else:
                opened.append(open_mp4(out, (width, height), fps, background if background is not None else mp4_colour))
    except BaseException as error:
        for sink in opened:
            sink.abort(error)
        raise
    return opened


def _over(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    """An opaque RGBA frame: ``frame`` over ``background`` (how a GIF over a background is written)."""
    return np.dstack([composite(frame, background), np.full(frame.shape[:2], 255, np.uint8)])


class _Composited:
    """A GIF sink taking frames over a background (the compositing runs in the rendering thread)."""

    def __init__(self, sink: FrameSink, background: np.ndarray):
        self.sink, self.background = sink, background

    def write(self, frame: np.ndarray, done=None) -> None:
        over = _over(frame, self.background)  # a new frame: the drawn one is free again
        if done is not None:
            done()
        self.sink.write(over)

    def close(self) -> Path:
        return self.sink.close()

    def abort(self, error: BaseException | None = None) -> None:
        self.sink.abort(error)


def output_fps(outputs: Sequence[str | os.PathLike], fps: float) -> float:
    """The rate to render at: a GIF's playable rate when any output is a GIF (the MP4 then matches it)."""
    fps = check_fps(fps, "animate: --fps")
    return gif_fps(fps) if any(Path(out).suffix.lower() == ".gif" for out in outputs) else fps


def check_options(fps: object = DEFAULT_FPS, max_frames: object = None, max_size_px: object = 512) -> None:
    """The options that set a clip's allocations, against the documented limits (:mod:`amateur_drawings.safety.
    limits`); :class:`~amateur_drawings.safety.limits.LimitError` names the option."""
    check_fps(fps, "animate: --fps")
    if max_frames is not None:
        checked_int(max_frames, "animate: --max-frames", 1, MAX_OUTPUT_FRAMES)
    checked_int(max_size_px, "animate: --max-size (px)", 2, MAX_SIDE_PX)


def write_clip(clip: Clip, outputs: Sequence[str | os.PathLike], background: np.ndarray | None = None) -> list[Path]:
    """Write ``clip`` to each output by extension: ``.gif`` (transparent) or ``.mp4`` (over ``background`` or white)."""
    written = []
    for out in outputs:
        suffix = Path(out).suffix.lower()
        if suffix == ".gif":
            frames = clip.frames
            if background is not None:
                frames = [_over(f, background) for f in frames]
            written.append(write_gif(out, frames, clip.fps))
        elif suffix == ".mp4":
            colour_or_image = background if background is not None else (255, 255, 255)
            written.append(write_mp4(out, clip.frames, clip.fps, colour_or_image))
        else:
            raise AnimationError(f"{out}: output must end in .gif or .mp4")
    return written
