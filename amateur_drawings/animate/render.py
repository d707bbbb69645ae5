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
            # The mesh already stops at the outline; opacity grown 2 px past the mask keeps bilinear samples on the
            # outline opaque, so a limb drawn over the body does not let the body show through its edge.
            grown = cv2.dilate(np.asarray(mask, dtype=np.uint8), np.ones((3, 3), np.uint8), iterations=2) > 0
            self.texture[..., 3] = np.where(grown, self.texture[..., 3], 0)
        # Within a group, triangles far from the group's middle go first and its core last: where a bend folds the
        # mesh over itself, the fold is covered by solid texture instead of showing as interleaved speckles.
        centroids = mesh.vertices[mesh.triangles].mean(axis=1)
        self._group_triangles = []
        for group in range(int(mesh.groups.max()) + 1 if len(mesh.groups) else 0):
            members = np.flatnonzero(mesh.groups == group)
            spread = np.linalg.norm(centroids[members] - centroids[members].mean(axis=0), axis=1)
            self._group_triangles.append(members[np.argsort(-spread, kind="stable")])
        self._rest_homogeneous = mesh.vertices[mesh.triangles]  # (T, 3, 2) texture coordinates

    def render(self, vertices: np.ndarray, draw_order: Sequence[int], canvas: Canvas) -> np.ndarray:
        """One ``(canvas.height, canvas.width, 4)`` uint8 RGBA frame of the mesh at ``vertices`` ``(V, 2)``."""
        frame = np.zeros((canvas.height, canvas.width, 4), dtype=np.uint8)
        screen = (np.asarray(vertices, dtype=np.float64) - canvas.origin) * canvas.scale
        # Work only inside the figure's bounding box: most of a clip's canvas is empty in any one frame.
        x0, y0 = np.clip(np.floor(screen.min(axis=0)).astype(int) - 1, 0, [canvas.width, canvas.height])
        x1, y1 = np.clip(np.ceil(screen.max(axis=0)).astype(int) + 2, 0, [canvas.width, canvas.height])
        if x1 <= x0 or y1 <= y0:
            return frame
        screen = screen - (x0, y0)
        order = np.concatenate([self._group_triangles[g] for g in draw_order if g < len(self._group_triangles)])
        corners = screen[self.mesh.triangles[order]]
        affines, valid = _screen_to_texture(corners, self._rest_homogeneous[order])
        order, corners, affines = order[valid], corners[valid], affines[valid]  # collapsed triangles: no map
        triangle_of_pixel = rasterize_triangles(corners, x1 - x0, y1 - y0)
        flat = triangle_of_pixel.ravel()
        pixels = np.flatnonzero(flat >= 0)
        map_x = np.full(flat.shape, -1.0, dtype=np.float32)
        map_y = np.full(flat.shape, -1.0, dtype=np.float32)
        if len(pixels):
            coefficients = np.take(affines, flat[pixels], axis=0)  # (P, 6)
            ys, xs = np.divmod(pixels, x1 - x0)
            xs, ys = xs.astype(np.float32), ys.astype(np.float32)
            map_x[pixels] = xs * coefficients[:, 0] + ys * coefficients[:, 1] + coefficients[:, 2]
            map_y[pixels] = xs * coefficients[:, 3] + ys * coefficients[:, 4] + coefficients[:, 5]
        shape = triangle_of_pixel.shape
        frame[y0:y1, x0:x1] = cv2.remap(self.texture, map_x.reshape(shape), map_y.reshape(shape),
                                        interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                        borderValue=(0, 0, 0, 0))
        return frame


def rasterize_triangles(triangles: np.ndarray, width: int, height: int) -> np.ndarray:
    """``(height, width)`` int32 index of the last triangle (of ``(T, 3, 2)``, drawn in order) covering each pixel,
    -1 where none does. One ``cv2.fillConvexPoly`` per triangle with 4 sub-pixel bits: on this project's meshes
    (~3,700 triangles) that is about 2.5x faster than testing every bounding-box pixel with numpy."""
    ids = np.full((height, width), -1, dtype=np.int32)
    fixed = np.round(np.asarray(triangles, dtype=np.float64) * (1 << _SUBPIXEL_BITS)).astype(np.int32)
    fill = cv2.fillConvexPoly
    for index in range(len(fixed)):
        fill(ids, fixed[index], index, cv2.LINE_8, _SUBPIXEL_BITS)
    return ids


def _screen_to_texture(screen: np.ndarray, texture: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle (``(T, 3, 2)`` screen and texture corners), the affine texture = A @ screen + b as float32 rows
    ``[A00, A01, b0, A10, A11, b1]`` (closed-form 2x2 inverse), and which triangles are not collapsed."""
    edges = screen[:, 1:] - screen[:, :1]  # (T, 2, 2): rows are the edge vectors
    determinant = edges[:, 0, 0] * edges[:, 1, 1] - edges[:, 0, 1] * edges[:, 1, 0]
    valid = np.abs(determinant) > 1e-6
    inverse_determinant = np.where(valid, 1.0 / np.where(valid, determinant, 1.0), 0.0)
    # inv(S) for S with columns e1, e2: [[e2y, -e2x], [-e1y, e1x]] / det.
    inverse = np.stack([np.stack([edges[:, 1, 1], -edges[:, 1, 0]], -1),
                        np.stack([-edges[:, 0, 1], edges[:, 0, 0]], -1)], 1) * inverse_determinant[:, None, None]
    texture_edges = (texture[:, 1:] - texture[:, :1]).transpose(0, 2, 1)  # (T, 2, 2): columns are edges
    linear = texture_edges @ inverse
    offset = texture[:, 0] - np.einsum("tij,tj->ti", linear, screen[:, 0])
    rows = np.concatenate([linear[:, 0], offset[:, :1], linear[:, 1], offset[:, 1:]], axis=1)
    return rows.astype(np.float32), valid


def composite(frame_rgba: np.ndarray, background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """``(H, W, 3)`` uint8: the frame over a colour or a background image (resized to the frame)."""
    if isinstance(background, np.ndarray):
        back = background[..., :3] if background.ndim == 3 else np.repeat(background[..., None], 3, axis=2)
        back = cv2.resize(back, (frame_rgba.shape[1], frame_rgba.shape[0]), interpolation=cv2.INTER_AREA)
    else:
        back = np.empty(frame_rgba.shape[:2] + (3,), np.uint8)
        back[:] = np.asarray(background, dtype=np.uint8)
    alpha = frame_rgba[..., 3:4].astype(np.uint16)
    blended = frame_rgba[..., :3] * alpha + back * (255 - alpha) + 127  # integer maths: 255 * 255 fits in uint16
    return (blended // 255).astype(np.uint8)


def gif_fps(requested_fps: float) -> float:
    """The frame rate a GIF can really play: 100 / a whole number of centiseconds, at most 50."""
    delay_cs = max(GIF_MIN_DELAY_CS, int(round(100.0 / requested_fps)))
    return 100.0 / delay_cs


def write_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float, colours: int = 64) -> Path:
    """Write RGBA frames as a looping GIF with a transparent background (alpha < 128 is transparent).

    ``fps`` must be one :func:`gif_fps` returns; resample the motion to it first, so the clip plays at its speed.
    ``colours`` (at most 255; one index is transparency) sets the shared palette: 64 keeps a drawing's ink and
    paper and lets LZW compress paper grain, several times smaller than 255 colours.
    """
    if not 2 <= colours <= 255:
        raise AnimationError(f"{path}: a GIF palette has 2 to 255 colours besides transparency, got {colours}")
    if not frames:
        raise AnimationError(f"{path}: no frames to write")
    delay_cs = int(round(100.0 / fps))
    if delay_cs < GIF_MIN_DELAY_CS or abs(100.0 / delay_cs - fps) > 1e-6:
        raise AnimationError(f"{path}: a GIF cannot play at {fps} frames/s; use gif_fps() to pick a rate")
    lookup, palette = _palette_lookup(frames, colours)
    images = []
    for frame in frames:
        rgb = frame[..., :3] >> 3
        indices = lookup[(rgb[..., 0].astype(np.int32) << 10) | (rgb[..., 1].astype(np.int32) << 5) | rgb[..., 2]]
        indices[frame[..., 3] < 128] = 255
        image = Image.fromarray(indices, mode="P")
        image.putpalette(palette)
        image.info["transparency"] = 255
        images.append(image)
    with atomic_path(path, suffix=".gif") as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=delay_cs * 10, loop=0,
                       transparency=255, disposal=2, optimize=False)
    return Path(path)


def _palette_lookup(frames: Sequence[np.ndarray], num_colours: int = 255, samples: int = 8) -> tuple[np.ndarray, list[int]]:
    """One 255-colour palette for the whole clip (a character's colours do not change) and a 15-bit RGB lookup
    table into it, so each frame is quantised by one array index instead of a per-frame palette search."""
    picked = [frames[i] for i in np.linspace(0, len(frames) - 1, min(samples, len(frames))).astype(int)]
    opaque = np.concatenate([f[..., :3][f[..., 3] >= 128] for f in picked])
    if len(opaque) == 0:
        opaque = np.zeros((1, 3), np.uint8)
    strip = Image.fromarray(opaque[None, :, :])
    quantized = strip.quantize(colors=num_colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    colours = np.array(quantized.getpalette()[: num_colours * 3], dtype=np.float32).reshape(-1, 3)
    grid = (np.stack(np.meshgrid(np.arange(32), np.arange(32), np.arange(32), indexing="ij"), -1).reshape(-1, 3)
            * 8 + 4).astype(np.float32)
    lookup = np.empty(len(grid), dtype=np.uint8)
    for start in range(0, len(grid), 4096):
        block = grid[start:start + 4096]
        distances = ((block[:, None, :] - colours[None]) ** 2).sum(axis=2)
        lookup[start:start + 4096] = np.argmin(distances, axis=1)
    palette = colours.astype(np.uint8).ravel().tolist()  # indices past the palette's colours stay unused
    palette += [0] * (256 * 3 - len(palette))
    return lookup, palette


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
            macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-movflags", "+faststart", "-preset", "veryfast"],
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
