"""Software rendering of the deformed, textured mesh (numpy + OpenCV, no OpenGL), and GIF / MP4 writers.

A frame is rasterised in two passes: triangle ids are filled into an int32 buffer group by group in the frame's
draw order (later groups cover earlier ones), then every covered pixel is mapped back into the texture through its
triangle's affine map and sampled bilinearly with ``cv2.remap``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np
from PIL import Image

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.mesh import Mesh
from amateur_drawings.fileio import atomic_path

#: GIF delays are whole centiseconds and browsers clamp delays under 20 ms, so a GIF plays at most at 50 frames/s.
GIF_MIN_DELAY_CS = 2
_SUBPIXEL_BITS = 4


@dataclass(frozen=True)
class Canvas:
    """Output frame geometry: screen = (texture-space point - ``origin``) * ``scale``."""

    width: int
    height: int
    origin: tuple[float, float]
    scale: float


def fit_canvas(vertex_sets: Iterable[np.ndarray], margin_px: float = 10.0, max_size_px: int = 800,
               scale: float | None = None) -> Canvas:
    """A canvas holding every vertex of every frame (``(F, V, 2)`` arrays), scaled so its longer side is at most
    ``max_size_px`` (or by ``scale``), with even sides (H.264's 4:2:0 needs them)."""
    points = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in vertex_sets])
    low, high = points.min(axis=0) - margin_px, points.max(axis=0) + margin_px
    extent = np.maximum(high - low, 1.0)
    if scale is None:
        scale = min(1.0, max_size_px / float(extent.max()))
    width, height = (int(np.ceil(v * scale)) for v in extent)
    return Canvas(width=width + width % 2, height=height + height % 2, origin=(float(low[0]), float(low[1])),
                  scale=float(scale))


class MeshRenderer:
    """Renders one character's mesh with its texture (``(H, W, 4)`` RGBA; alpha is multiplied by ``mask``)."""

    def __init__(self, mesh: Mesh, texture: np.ndarray, mask: np.ndarray | None = None):
        self.mesh = mesh
        texture = np.asarray(texture, dtype=np.uint8)
        if texture.ndim != 3 or texture.shape[2] != 4:
            raise AnimationError(f"texture must be (H, W, 4) RGBA, got {texture.shape}")
        self.texture = texture.copy()
        if mask is not None:
            self.texture[..., 3] = np.where(np.asarray(mask, dtype=bool), self.texture[..., 3], 0)
        self._group_triangles = [np.flatnonzero(mesh.groups == g) for g in range(int(mesh.groups.max()) + 1 if len(mesh.groups) else 0)]
        self._rest_homogeneous = mesh.vertices[mesh.triangles]  # (T, 3, 2) texture coordinates

    def render(self, vertices: np.ndarray, draw_order: Sequence[int], canvas: Canvas) -> np.ndarray:
        """One ``(canvas.height, canvas.width, 4)`` uint8 RGBA frame of the mesh at ``vertices`` ``(V, 2)``."""
        screen = (np.asarray(vertices, dtype=np.float64) - canvas.origin) * canvas.scale
        ids = np.full((canvas.height, canvas.width), -1, dtype=np.int32)
        fixed = np.round(screen * (1 << _SUBPIXEL_BITS)).astype(np.int32)[self.mesh.triangles]  # (T, 3, 2)
        for group in draw_order:
            if group >= len(self._group_triangles):
                continue
            for triangle in self._group_triangles[group]:
                cv2.fillConvexPoly(ids, fixed[triangle], int(triangle), lineType=cv2.LINE_8, shift=_SUBPIXEL_BITS)
        covered = ids >= 0
        map_x = np.full(ids.shape, -1.0, dtype=np.float32)
        map_y = np.full(ids.shape, -1.0, dtype=np.float32)
        if covered.any():
            affines = _screen_to_texture(screen[self.mesh.triangles], self._rest_homogeneous)  # (T, 3, 2)
            ys, xs = np.nonzero(covered)
            chosen = affines[ids[ys, xs]]
            map_x[ys, xs] = xs * chosen[:, 0, 0] + ys * chosen[:, 1, 0] + chosen[:, 2, 0]
            map_y[ys, xs] = xs * chosen[:, 0, 1] + ys * chosen[:, 1, 1] + chosen[:, 2, 1]
        return cv2.remap(self.texture, map_x, map_y, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))


def _screen_to_texture(screen_triangles: np.ndarray, texture_triangles: np.ndarray) -> np.ndarray:
    """``(T, 3, 2)`` matrices X with ``[x, y, 1] @ X`` = texture point, per triangle (degenerate ones: identity-ish)."""
    homogeneous = np.concatenate([screen_triangles, np.ones(screen_triangles.shape[:2] + (1,))], axis=2)
    determinant = np.linalg.det(homogeneous)
    safe = np.abs(determinant) > 1e-9
    out = np.zeros((len(screen_triangles), 3, 2))
    if safe.any():
        out[safe] = np.linalg.solve(homogeneous[safe], texture_triangles[safe])
    return out


def composite(frame_rgba: np.ndarray, background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """``(H, W, 3)`` uint8: the frame over a colour or a background image (resized to the frame)."""
    if isinstance(background, np.ndarray):
        back = background[..., :3] if background.ndim == 3 else np.repeat(background[..., None], 3, axis=2)
        back = cv2.resize(back, (frame_rgba.shape[1], frame_rgba.shape[0]), interpolation=cv2.INTER_AREA)
        back = back.astype(np.float32)
    else:
        back = np.broadcast_to(np.asarray(background, dtype=np.float32), frame_rgba.shape[:2] + (3,))
    alpha = frame_rgba[..., 3:4].astype(np.float32) / 255.0
    return np.clip(frame_rgba[..., :3] * alpha + back * (1.0 - alpha) + 0.5, 0, 255).astype(np.uint8)


def gif_fps(requested_fps: float) -> float:
    """The frame rate a GIF can really play: 100 / a whole number of centiseconds, at most 50."""
    delay_cs = max(GIF_MIN_DELAY_CS, int(round(100.0 / requested_fps)))
    return 100.0 / delay_cs


def write_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write RGBA frames as a looping GIF with a transparent background (alpha < 128 is transparent).

    ``fps`` must be one :func:`gif_fps` returns; resample the motion to it first, so the clip plays at its speed.
    """
    if not frames:
        raise AnimationError(f"{path}: no frames to write")
    delay_cs = int(round(100.0 / fps))
    if delay_cs < GIF_MIN_DELAY_CS or abs(100.0 / delay_cs - fps) > 1e-6:
        raise AnimationError(f"{path}: a GIF cannot play at {fps} frames/s; use gif_fps() to pick a rate")
    images = []
    for frame in frames:
        rgb = Image.fromarray(np.ascontiguousarray(frame[..., :3]))
        paletted = rgb.quantize(colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE)
        indices = np.array(paletted)
        indices[frame[..., 3] < 128] = 255
        palette = (paletted.getpalette() or [])[: 255 * 3]
        palette += [0] * (256 * 3 - len(palette))
        image = Image.fromarray(indices, mode="P")
        image.putpalette(palette)
        image.info["transparency"] = 255
        images.append(image)
    with atomic_path(path, suffix=".gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=delay_cs * 10, loop=0,
                       transparency=255, disposal=2, optimize=False)
    return Path(path)


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float,
              background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> Path:
    """Write frames as H.264 MP4 (yuv420p, plays everywhere) through the ffmpeg that ``imageio-ffmpeg`` ships."""
    import imageio_ffmpeg

    if not frames:
        raise AnimationError(f"{path}: no frames to write")
    height, width = frames[0].shape[:2]
    if width % 2 or height % 2:
        raise AnimationError(f"{path}: H.264 needs even frame sides, got {width}x{height}")
    with atomic_path(path, suffix=".mp4") as tmp:
        writer = imageio_ffmpeg.write_frames(
            str(tmp), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
            macro_block_size=2, ffmpeg_log_level="error", output_params=["-movflags", "+faststart"],
        )
        writer.send(None)
        for frame in frames:
            rgb = composite(frame, background) if frame.shape[2] == 4 else frame
            writer.send(np.ascontiguousarray(rgb))
        writer.close()
    return Path(path)


def side_by_side(left: Sequence[np.ndarray], right: Sequence[np.ndarray], gap_px: int = 8) -> list[np.ndarray]:
    """Frames of two renders next to each other (e.g. twisted vs single-plane), with a transparent gap."""
    out = []
    for a, b in zip(left, right):
        height = max(a.shape[0], b.shape[0])
        gap = np.zeros((height, gap_px, 4), dtype=np.uint8)
        pad = lambda f: np.pad(f, ((0, height - f.shape[0]), (0, 0), (0, 0)))
        frame = np.concatenate([pad(a), gap, pad(b)], axis=1)
        if frame.shape[1] % 2:
            frame = np.pad(frame, ((0, 0), (0, 1), (0, 0)))
        out.append(frame)
    return out
