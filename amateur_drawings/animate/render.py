"""Software rendering of the deformed, textured mesh (numpy + OpenCV, no OpenGL), and GIF / MP4 writers.

A frame is rasterised in two passes: every triangle is scan-converted at once with array operations
(:func:`triangle_spans`) into an id buffer, in the frame's draw order (later groups, and later triangles, cover
earlier ones), then every covered pixel is mapped back into the texture through its triangle's affine map and
sampled bilinearly with ``cv2.remap``.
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
#: Per channel, an 8-bit value's part of its pixel's 15-bit colour key (5 bits of R, G, B), for ``cv2.LUT``.
_KEY_LUT = np.stack([(np.arange(256, dtype=np.uint16) >> 3) << shift for shift in (10, 5, 0)], axis=-1)[None]
#: How far past a triangle (along a pixel row, and in rows) a pixel centre may lie and still be covered.
RASTER_EXPAND_PX = 0.5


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
    """Renders one character's mesh with its texture (``(H, W, 4)`` RGBA; alpha is multiplied by ``mask``).
    ``rasterizer`` (``(T, 3, 2)`` screen triangles, width, height -> id buffer) is :func:`rasterize_triangles`;
    the benchmark swaps in :func:`rasterize_triangles_reference`."""

    def __init__(self, mesh: Mesh, texture: np.ndarray, mask: np.ndarray | None = None, rasterizer=None):
        self.mesh = mesh
        self.rasterizer = rasterizer or rasterize_triangles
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
            if members.size == 0:  # a body part with no triangles (e.g. a limb hidden in a tiny drawing)
                self._group_triangles.append(members)
                continue
            spread = np.linalg.norm(centroids[members] - centroids[members].mean(axis=0), axis=1)
            self._group_triangles.append(members[np.argsort(-spread, kind="stable")])
        self._rest_corners = mesh.vertices[mesh.triangles]  # (T, 3, 2) texture coordinates
        self._orders: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray]] = {}

    def _ordered(self, draw_order: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Triangles (``(T, 3)`` vertex indices) and their texture corners in one draw order; a clip has only a
        few distinct orders, so they are built once each."""
        key = tuple(int(g) for g in draw_order if 0 <= g < len(self._group_triangles))
        if key not in self._orders:
            order = np.concatenate([self._group_triangles[g] for g in key]) if key else np.zeros(0, np.int64)
            self._orders[key] = (self.mesh.triangles[order], self._rest_corners[order])
        return self._orders[key]

    def render(self, vertices: np.ndarray, draw_order: Sequence[int], canvas: Canvas) -> np.ndarray:
        """One ``(canvas.height, canvas.width, 4)`` uint8 RGBA frame of the mesh at ``vertices`` ``(V, 2)``."""
        frame = np.zeros((canvas.height, canvas.width, 4), dtype=np.uint8)
        screen = (np.asarray(vertices, dtype=np.float64) - canvas.origin) * canvas.scale
        # Work only inside the figure's bounding box: most of a clip's canvas is empty in any one frame.
        x0, y0 = np.clip(np.floor(screen.min(axis=0)).astype(int) - 1, 0, [canvas.width, canvas.height])
        x1, y1 = np.clip(np.ceil(screen.max(axis=0)).astype(int) + 2, 0, [canvas.width, canvas.height])
        triangles, texture_corners = self._ordered(draw_order)
        if x1 <= x0 or y1 <= y0 or len(triangles) == 0:
            return frame
        width, height = int(x1 - x0), int(y1 - y0)
        corners = (screen - (x0, y0))[triangles]
        affines, valid = _screen_to_texture(corners, texture_corners)
        if not valid.all():  # collapsed triangles: no map
            corners, affines = corners[valid], affines[:, valid]
        triangle_of_pixel = self.rasterizer(corners, width, height).ravel()
        pixels = np.flatnonzero(triangle_of_pixel >= 0)
        map_x = np.full(width * height, -1.0, dtype=np.float32)
        map_y = np.full(width * height, -1.0, dtype=np.float32)
        if len(pixels):
            owner = triangle_of_pixel[pixels]
            ys, xs = np.divmod(pixels.astype(np.int32), np.int32(width))
            xs, ys = xs.astype(np.float32), ys.astype(np.float32)
            a00, a01, b0, a10, a11, b1 = (row.take(owner) for row in affines)  # 1-D gathers from small tables
            map_x[pixels] = xs * a00 + ys * a01 + b0
            map_y[pixels] = xs * a10 + ys * a11 + b1
        frame[y0:y1, x0:x1] = cv2.remap(self.texture, map_x.reshape(height, width), map_y.reshape(height, width),
                                        interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                        borderValue=(0, 0, 0, 0))
        return frame


def rasterize_triangles(triangles: np.ndarray, width: int, height: int,
                        expand_px: float | np.ndarray = RASTER_EXPAND_PX) -> np.ndarray:
    """``(height, width)`` int32 index of the last triangle (of ``(T, 3, 2)``, drawn in order) covering each pixel,
    -1 where none does (pixel centres at integer coordinates). See :func:`triangle_spans`."""
    pixels, triangle = triangle_spans(triangles, width, height, expand_px)
    ids = np.full(width * height, -1, dtype=np.int32)
    np.maximum.at(ids, pixels, triangle)  # the later triangle wins a pixel that several cover
    return ids.reshape(height, width)


def triangle_spans(triangles: np.ndarray, width: int, height: int, expand_px: float | np.ndarray = RASTER_EXPAND_PX
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Scanline rasterisation of many triangles at once, in array operations only (no per-triangle Python loop):
    ``(flat pixel index, triangle index)`` pairs, one per pixel a triangle covers, ordered by triangle.

    Per triangle (vertices sorted by y: top a, middle b, bottom c) and per pixel row, the row's span is bounded by
    the long edge a-c and by a-b above b or b-c below it, evaluated at the row's centre clamped to the triangle;
    the span and the rows are grown by ``expand_px`` (0.5: every pixel whose centre lies within half a pixel of the
    triangle along the row, as ``cv2.fillConvexPoly`` covers edge pixels), so shared edges leave no gaps and the
    outline keeps its edge pixels; ``expand_px`` may be one value per triangle. About 3x faster than one ``cv2.fillConvexPoly`` call per triangle on this
    project's meshes (~3,700 triangles), whose time goes on per-call overhead.
    """
    corners = np.asarray(triangles, dtype=np.float32).reshape(-1, 3, 2)
    count = len(corners)
    if count == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    ys = corners[:, :, 1]
    top, bottom = ys.argmin(axis=1), ys.argmax(axis=1)
    bottom = np.where(bottom == top, (top + 1) % 3, bottom)  # all three corners on one row
    middle = 3 - top - bottom
    each = np.arange(count)
    ax, ay = corners[each, top, 0], corners[each, top, 1]
    bx, by = corners[each, middle, 0], corners[each, middle, 1]
    cx, cy = corners[each, bottom, 0], corners[each, bottom, 1]
    flat = cy - ay <= 1e-6  # all corners on one row: the span runs from the leftmost to the rightmost
    if flat.any():
        xs = corners[flat, :, 0]
        ax[flat], bx[flat], cx[flat] = xs.min(axis=1), xs.max(axis=1), xs.max(axis=1)
    expand_px = np.broadcast_to(np.asarray(expand_px, dtype=np.float32), (count,))
    row0 = np.maximum(np.ceil(ay - expand_px), 0).astype(np.int32)
    row1 = np.minimum(np.floor(cy + expand_px), height - 1).astype(np.int32)
    rows_per = np.maximum(row1 - row0 + 1, 0)
    # Per-triangle quantities copied to every span (one row of one triangle) by a single repeat.
    table = np.stack([ax, ay, by, cy, _slope(ax, ay, cx, cy), _slope(ax, ay, bx, by), bx, _slope(bx, by, cx, cy),
                      (row0 - (np.cumsum(rows_per) - rows_per)).astype(np.float32), expand_px])
    s_ax, s_ay, s_by, s_cy, s_ac, s_ab, s_bx, s_bc, s_offset, s_expand = np.repeat(table, rows_per, axis=1)
    row = s_offset + np.arange(len(s_ax), dtype=np.float32)
    y = np.minimum(np.maximum(row, s_ay), s_cy)  # the row's centre, clamped to the triangle
    x_long = s_ax + (y - s_ay) * s_ac
    x_short = np.where(y < s_by, s_ax + (y - s_ay) * s_ab, s_bx + (y - s_by) * s_bc)
    x0 = np.maximum(np.ceil(np.minimum(x_long, x_short) - s_expand), 0).astype(np.int32)
    x1 = np.minimum(np.floor(np.maximum(x_long, x_short) + s_expand), width - 1).astype(np.int32)
    length = np.maximum(x1 - x0 + 1, 0)
    first = row.astype(np.int32) * width + x0 - (np.cumsum(length) - length).astype(np.int32)
    pixels = np.repeat(first, length) + np.arange(int(length.sum()), dtype=np.int32)
    return pixels, np.repeat(np.repeat(np.arange(count, dtype=np.int32), rows_per), length)


def rasterize_triangles_reference(triangles: np.ndarray, width: int, height: int) -> np.ndarray:
    """:func:`rasterize_triangles` the slow, obvious way (the renderer before the span rasteriser, kept for tests
    and as the benchmark's baseline): one ``cv2.fillConvexPoly`` per triangle, 4 sub-pixel bits."""
    ids = np.full((height, width), -1, dtype=np.int32)
    fixed = np.round(np.asarray(triangles, dtype=np.float64) * 16).astype(np.int32)
    for index in range(len(fixed)):
        cv2.fillConvexPoly(ids, fixed[index], index, cv2.LINE_8, 4)
    return ids


def _slope(x0: np.ndarray, y0: np.ndarray, x1: np.ndarray, y1: np.ndarray) -> np.ndarray:
    """dx/dy of edges from (x0, y0) down to (x1, y1) (y1 >= y0); 0 for horizontal edges, which bound no row."""
    dy = y1 - y0
    flat = dy <= 1e-6
    return np.where(flat, 0.0, (x1 - x0) / np.where(flat, 1.0, dy)).astype(np.float32)


def _screen_to_texture(screen: np.ndarray, texture: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle (``(T, 3, 2)`` screen and texture corners), the affine texture = A @ screen + b as ``(6, T)``
    float32 rows ``A00, A01, b0, A10, A11, b1`` (closed-form 2x2 inverse), and which triangles are not collapsed."""
    sx0, sy0 = screen[:, 0, 0], screen[:, 0, 1]
    e1x, e1y = screen[:, 1, 0] - sx0, screen[:, 1, 1] - sy0
    e2x, e2y = screen[:, 2, 0] - sx0, screen[:, 2, 1] - sy0
    determinant = e1x * e2y - e2x * e1y
    valid = np.abs(determinant) > 1e-6
    inverse_determinant = np.where(valid, 1.0 / np.where(valid, determinant, 1.0), 0.0)
    # inv(S) for S with columns e1, e2 is [[e2y, -e2x], [-e1y, e1x]] / det; A = [t1 t2] @ inv(S).
    i00, i01, i10, i11 = (e2y * inverse_determinant, -e2x * inverse_determinant,
                          -e1y * inverse_determinant, e1x * inverse_determinant)
    tx0, ty0 = texture[:, 0, 0], texture[:, 0, 1]
    t1x, t1y = texture[:, 1, 0] - tx0, texture[:, 1, 1] - ty0
    t2x, t2y = texture[:, 2, 0] - tx0, texture[:, 2, 1] - ty0
    a00, a01 = t1x * i00 + t2x * i10, t1x * i01 + t2x * i11
    a10, a11 = t1y * i00 + t2y * i10, t1y * i01 + t2y * i11
    rows = np.stack([a00, a01, tx0 - a00 * sx0 - a01 * sy0, a10, a11, ty0 - a10 * sx0 - a11 * sy0])
    return rows.astype(np.float32), valid


def composite(frame_rgba: np.ndarray, background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """``(H, W, 3)`` uint8: the frame over a colour or a background image (resized to the frame).

    ``round(rgb * a + back * (255 - a)) / 255`` in integers, exactly, inside the figure's bounding box only (the
    rest of a frame is transparent, so it is the background)."""
    height, width = frame_rgba.shape[:2]
    if isinstance(background, np.ndarray):
        back = background[..., :3] if background.ndim == 3 else np.repeat(background[..., None], 3, axis=2)
        out = cv2.resize(np.ascontiguousarray(back, dtype=np.uint8), (width, height), interpolation=cv2.INTER_AREA)
    else:
        out = np.empty((height, width, 3), np.uint8)
        out[:] = np.asarray(background, dtype=np.uint8)
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(frame_rgba[..., 3]))
    if w == 0 or h == 0:
        return out
    figure = frame_rgba[y:y + h, x:x + w]
    alpha = cv2.cvtColor(np.ascontiguousarray(figure[..., 3]), cv2.COLOR_GRAY2RGB)
    blended = cv2.multiply(cv2.cvtColor(figure, cv2.COLOR_RGBA2RGB), alpha, dtype=cv2.CV_16U)
    blended += cv2.multiply(out[y:y + h, x:x + w], cv2.bitwise_not(alpha), dtype=cv2.CV_16U)  # 255 * 255 fits
    blended += 127
    blended += 1 + (blended >> 8)  # then >> 8: floor(v / 255) exactly for v < 65535
    out[y:y + h, x:x + w] = blended >> 8
    return out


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
        indices = np.full(frame.shape[:2], 255, dtype=np.uint8)  # transparent
        opaque = np.ascontiguousarray(frame[..., 3] >= 128, dtype=np.uint8)
        x, y, w, h = cv2.boundingRect(opaque)  # quantise the figure's box only
        if w and h:
            keys = cv2.LUT(cv2.cvtColor(frame[y:y + h, x:x + w], cv2.COLOR_RGBA2RGB), _KEY_LUT)  # (h, w, 3) uint16
            box = np.take(lookup, keys[..., 0] | keys[..., 1] | keys[..., 2])
            box[opaque[y:y + h, x:x + w] == 0] = 255
            indices[y:y + h, x:x + w] = box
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
    from scipy.spatial import cKDTree  # here: only GIF writing needs it, and it is slow to import

    lookup = cKDTree(colours).query(grid)[1].astype(np.uint8)  # nearest palette colour of each 15-bit cell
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
