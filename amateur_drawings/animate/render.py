"""Software rendering of the deformed, textured mesh (no OpenGL), and GIF / MP4 writers.

Where the C extension is built (:mod:`amateur_drawings.animate.native`), ``_native.render_mesh`` draws a frame and
``_native.gif_frame`` LZW-encodes it (:mod:`amateur_drawings.animate.gif`). Otherwise, and as the reference they
are tested against, numpy + OpenCV: every triangle's rows are scan-converted at once with array operations
(:func:`_spans`), each covered pixel gets its texture coordinate along its span (:func:`_span_coordinates`), the
texture is sampled bilinearly at those coordinates only (one ``cv2.remap`` over the compact list) and the colours
are written in the frame's draw order (later groups, and later triangles, cover earlier ones); GIFs are quantised
with one palette per clip by a table lookup and LZW-encoded by ffmpeg (``imageio-ffmpeg``). MP4s are always
ffmpeg's (H.264).
"""

from __future__ import annotations

import contextlib
import os
import queue
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Iterable, Sequence

import cv2
import numpy as np
from PIL import Image

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.gif import gif_consumer, write_native_gif
from amateur_drawings.animate.mesh import Mesh
from amateur_drawings.animate.native import native
from amateur_drawings.fileio import atomic_path

#: GIF delays are whole centiseconds and browsers clamp delays under 20 ms, so a GIF plays at most at 50 frames/s.
GIF_MIN_DELAY_CS = 2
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
            if members.size == 0:  # a body part with no triangles (e.g. a limb hidden in a tiny drawing)
                self._group_triangles.append(members)
                continue
            spread = np.linalg.norm(centroids[members] - centroids[members].mean(axis=0), axis=1)
            self._group_triangles.append(members[np.argsort(-spread, kind="stable")])
        self._orders: dict[tuple[int, ...], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        #: Pixels the last :meth:`render` covered, a pixel under several triangles counted once for each.
        self.covered_pixels = 0

    def _ordered(self, draw_order: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The triangles in one draw order, corner-major: ``(3, T)`` vertex indices and the corners' texture x and
        y (``(3, T)`` float32 each); a clip has only a few distinct orders, so they are built once each."""
        key = tuple(int(g) for g in draw_order if 0 <= g < len(self._group_triangles))
        if key not in self._orders:
            order = np.concatenate([self._group_triangles[g] for g in key]) if key else np.zeros(0, np.int64)
            corners = np.ascontiguousarray(self.mesh.triangles[order].T, dtype=np.int64)
            rest = self.mesh.vertices.astype(np.float32)
            self._orders[key] = (corners, rest[:, 0].take(corners), rest[:, 1].take(corners))
        return self._orders[key]

    def render(self, vertices: np.ndarray, draw_order: Sequence[int], canvas: Canvas,
               out: np.ndarray | None = None) -> np.ndarray:
        """One ``(canvas.height, canvas.width, 4)`` uint8 RGBA frame of the mesh at ``vertices`` ``(V, 2)`` (drawn
        into ``out`` when given: a C-contiguous, all-zero frame of that shape, e.g. one of a clip's block of frames
        allocated at once, which costs the kernel fewer page faults than one fresh frame at a time).

        Every covered pixel's texture coordinate is computed along its span (:func:`span_texture_coordinates`),
        the texture is sampled bilinearly at those coordinates only (``cv2.remap`` over a compact list, not the
        figure's whole box), and the colours are written in draw order: where triangles overlap, the later one's
        colour stays."""
        frame = np.zeros((canvas.height, canvas.width, 4), dtype=np.uint8) if out is None else out
        if frame.shape != (canvas.height, canvas.width, 4) or frame.dtype != np.uint8 or not frame.flags.c_contiguous:
            raise AnimationError(f"render: out must be a C-contiguous ({canvas.height}, {canvas.width}, 4) uint8 "
                                 f"frame, got {frame.dtype} {frame.shape}")
        vertices = np.asarray(vertices, dtype=np.float64)
        corners_of, texture_x, texture_y = self._ordered(draw_order)
        self.covered_pixels = 0
        if native is not None:  # the same steps in C (native.py)
            self.covered_pixels = native.render_mesh(frame, canvas.width, canvas.height, np.ascontiguousarray(vertices), canvas.origin[0],
                               canvas.origin[1], canvas.scale, corners_of, texture_x, texture_y, self.texture,
                               self.texture.shape[1], self.texture.shape[0], RASTER_EXPAND_PX)
            return frame
        screen_x = ((vertices[:, 0] - canvas.origin[0]) * canvas.scale).astype(np.float32)
        screen_y = ((vertices[:, 1] - canvas.origin[1]) * canvas.scale).astype(np.float32)
        # Work only inside the figure's bounding box: most of a clip's canvas is empty in any one frame.
        x0 = int(np.clip(np.floor(screen_x.min()) - 1, 0, canvas.width))
        y0 = int(np.clip(np.floor(screen_y.min()) - 1, 0, canvas.height))
        x1 = int(np.clip(np.ceil(screen_x.max()) + 2, 0, canvas.width))
        y1 = int(np.clip(np.ceil(screen_y.max()) + 2, 0, canvas.height))
        if x1 <= x0 or y1 <= y0 or corners_of.shape[1] == 0:
            return frame
        xs, ys = (screen_x - np.float32(x0)).take(corners_of), (screen_y - np.float32(y0)).take(corners_of)
        affines, valid = _affines(xs, ys, texture_x, texture_y)
        if not valid.all():  # collapsed triangles: no map
            xs, ys, affines = xs[:, valid], ys[:, valid], affines[:, valid]
        # Pixel indices in the whole frame: the box's rows are canvas.width apart.
        spans = _spans(xs, ys, x1 - x0, y1 - y0)
        # Per-pixel arrays go into buffers kept between frames (fresh ones of this size cost page faults each time),
        # the texture x and y into maps already folded into remap rows, padded with an uncovered coordinate.
        work = _workspace()
        count = self.covered_pixels = int(spans[2].sum()) if len(spans[2]) else 0
        if count:
            rows = -(-count // _REMAP_ROW)
            map_x, map_y = work.array("map_x", rows * _REMAP_ROW, np.float32), work.array("map_y", rows * _REMAP_ROW,
                                                                                         np.float32)
            map_x[count:], map_y[count:] = _UNCOVERED.real, _UNCOVERED.imag
            pixels = _span_coordinates(spans, affines, canvas.width, y0 * canvas.width + x0, map_x, map_y, work)
            colours = cv2.remap(self.texture, map_x.reshape(rows, _REMAP_ROW), map_y.reshape(rows, _REMAP_ROW),
                                interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                                borderValue=(0, 0, 0, 0))
            frame.reshape(-1).view(np.uint32)[pixels] = colours.reshape(-1).view(np.uint32)[:count]
        return frame


class _Workspace:
    """Per-thread scratch arrays reused from frame to frame, grown as needed."""

    def __init__(self):
        self._arrays: dict[str, np.ndarray] = {}

    def array(self, name: str, size: int, dtype) -> np.ndarray:
        """A ``(size,)`` array of ``dtype`` (contents undefined), a view of the buffer kept under ``name``."""
        buffer = self._arrays.get(name)
        if buffer is None or buffer.size < size or buffer.dtype != dtype:
            buffer = np.empty(max(size, 1 << 16, 0 if buffer is None else buffer.size * 5 // 4), dtype)
            self._arrays[name] = buffer
        return buffer[:size]


_THREAD_LOCAL = threading.local()


def _workspace() -> _Workspace:
    work = getattr(_THREAD_LOCAL, "workspace", None)
    if work is None:
        work = _THREAD_LOCAL.workspace = _Workspace()
    return work


#: Width of the rows a compact list of texture coordinates is folded into for ``cv2.remap`` (which takes images
#: under 32,767 pixels a side).
_REMAP_ROW = 1024


#: Texture coordinate of pixels no triangle covers: far enough outside the texture that ``cv2.remap``'s bilinear
#: sampling reads only its constant border (a coordinate just outside, like -1, takes its slower edge path).
_UNCOVERED = np.complex64(-64 - 64j)


def span_texture_coordinates(triangles: np.ndarray, affines: np.ndarray, width: int, height: int,
                             expand_px: float = RASTER_EXPAND_PX) -> tuple[np.ndarray, np.ndarray]:
    """Every pixel that a triangle (of ``(T, 3, 2)`` screen corners in a ``width`` x ``height`` box) covers, with
    its texture coordinate through that triangle's affine (``(6, T)`` rows of :func:`_affines`): ``(flat pixel
    index, x + iy complex64)`` arrays in draw order (a pixel several triangles cover appears once per triangle,
    the last one on top)."""
    xs, ys = _corner_columns(triangles)
    return _span_coordinates(_spans(xs, ys, width, height, expand_px), affines, width, 0)


def _span_coordinates(spans: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], affines: np.ndarray,
                      row_stride: int, first_pixel: int, out_x: np.ndarray | None = None,
                      out_y: np.ndarray | None = None, work: _Workspace | None = None) -> np.ndarray:
    """Pixels (``first_pixel + row * row_stride + column``) of :func:`_spans`' spans, returned, and their texture
    coordinates, written into ``out_x`` and ``out_y`` (float32, at least as long as the pixel list; allocated when
    not given, then the pixels are returned as ``(pixels, x + iy complex64)``).

    Along a span the coordinate is its value at the span's first pixel plus the triangle's x-derivative times the
    pixel's place in the span. Per pixel this costs a running count (the span of each pixel; spans are non-empty,
    as :func:`_spans` gives them) and six float32 or int32 gathers from per-span tables (numpy's gather of complex
    numbers is several times slower); the rest is whole-array arithmetic, ``x = A00 * place + x_first`` and
    ``y = A10 * place + y_first``.
    ``work`` keeps the scratch arrays between calls (the returned pixels are then one of them); gathers into them
    use ``mode="clip"``, as numpy buffers an ``out=`` gather that checks its (here always valid) indices."""
    rows, starts, lengths, owner = spans
    packed = out_x is None
    if len(rows) == 0:
        return (np.zeros(0, np.int32), np.zeros(0, np.complex64)) if packed else np.zeros(0, np.int32)
    work = work or _Workspace()
    a00, a01, b0, a10, a11, b1 = (row.take(owner) for row in affines)  # per span
    y, x = rows.astype(np.float32), starts.astype(np.float32)
    ends = np.cumsum(lengths, dtype=np.int32)
    count = int(ends[-1])
    if packed:
        out_x, out_y = np.empty(count, np.float32), np.empty(count, np.float32)
    out_x, out_y = out_x[:count], out_y[:count]
    first_x, first_y = a00 * x + a01 * y + b0, a10 * x + a11 * y + b1  # per span: its first pixel's coordinate
    # Each pixel's span: a running count of the span starts.
    span = work.array("span", count, np.int32)
    span.fill(0)
    span[ends[:-1]] = 1
    np.cumsum(span, out=span)
    # Pixel indices and places along the span, from each span's first pixel and first place in the list.
    place = np.arange(count, dtype=np.int32)
    offsets = ends - lengths
    # (As numpy's index type: a fancy assignment converts any other index to it first.)
    pixels = work.array("pixels", count, np.intp)
    np.take((rows * np.int32(row_stride) + starts - offsets + np.int32(first_pixel)).astype(np.intp), span,
            out=pixels, mode="clip")
    pixels += place
    start = work.array("start", count, np.int32)
    np.take(offsets, span, out=start, mode="clip")
    np.subtract(place, start, out=start)
    along = work.array("along", count, np.float32)
    along[:] = start
    gathered = work.array("gathered", count, np.float32)
    for out, step, first in ((out_x, a00, first_x), (out_y, a10, first_y)):
        np.take(step, span, out=out, mode="clip")
        out *= along
        np.take(first, span, out=gathered, mode="clip")
        out += gathered
    if packed:
        coordinates = np.empty(count, np.complex64)
        coordinates.real, coordinates.imag = out_x, out_y
        return pixels.copy(), coordinates
    return pixels


def _corner_columns(triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(T, 3, 2)`` corners as corner-major ``(3, T)`` float32 x and y arrays."""
    corners = np.asarray(triangles, dtype=np.float32).reshape(-1, 3, 2)
    return np.ascontiguousarray(corners[:, :, 0].T), np.ascontiguousarray(corners[:, :, 1].T)


def texture_coordinates(triangles: np.ndarray, affines: np.ndarray, width: int, height: int,
                        expand_px: float = RASTER_EXPAND_PX) -> np.ndarray:
    """``(height, width, 2)`` float32 texture coordinates (x, y) of every pixel, for ``cv2.remap``: the last
    triangle (of ``(T, 3, 2)`` screen corners, in draw order) covering a pixel maps it through its affine (``(6, T)``
    rows of :func:`_affines`); uncovered pixels map far outside the texture. The dense counterpart of
    :func:`span_texture_coordinates`; pixels are written in draw order, so the later triangle's coordinate stays
    (numpy writes a 1-D fancy assignment in index order, which
    ``test_texture_coordinates_follow_the_id_buffer`` checks against :func:`rasterize_triangles`)."""
    out = np.full(width * height, _UNCOVERED, dtype=np.complex64)
    pixels, values = span_texture_coordinates(triangles, affines, width, height, expand_px)
    out[pixels] = values  # in draw order: the later triangle's coordinate stays
    return out.view(np.float32).reshape(height, width, 2)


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
    See :func:`_spans` for the coverage rule."""
    rows, starts, lengths, owner = _spans(*_corner_columns(triangles), width, height, expand_px)
    if len(rows) == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    offsets = (np.cumsum(lengths) - lengths).astype(np.int32)
    first = rows * np.int32(width) + starts - offsets
    pixels = np.repeat(first, lengths) + np.arange(int(lengths.sum()), dtype=np.int32)
    return pixels, np.repeat(owner, lengths)


#: Rows per block in :func:`_spans` (triangles are a few rows tall at 512 px).
_BLOCK_ROWS = 4


def _spans(xs: np.ndarray, ys: np.ndarray, width: int, height: int, expand_px: float | np.ndarray = RASTER_EXPAND_PX
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The non-empty spans (one pixel row of one triangle) of triangles with corners ``(xs[k], ys[k])``, k = 0..2
    (``(3, T)`` float32), as int32 ``(row, first column, length, triangle index)`` arrays ordered by triangle.

    Per triangle (vertices sorted by y: top a, middle b, bottom c) and per pixel row, the row's span is bounded by
    the long edge a-c and by a-b above b or b-c below it, evaluated at the row's centre clamped to the triangle;
    the span and the rows are grown by ``expand_px`` (0.5: every pixel whose centre lies within half a pixel of the
    triangle along the row, as ``cv2.fillConvexPoly`` covers edge pixels), so shared edges leave no gaps and the
    outline keeps its edge pixels; ``expand_px`` may be one value per triangle. Many times faster than one
    ``cv2.fillConvexPoly`` call per triangle on this project's meshes (~3,700 triangles), whose time goes on
    per-call overhead.
    """
    return _table_spans(_edge_table(xs, ys, expand_px), width, height)


def _edge_table(xs: np.ndarray, ys: np.ndarray, expand_px: float | np.ndarray = RASTER_EXPAND_PX) -> np.ndarray:
    """Per triangle, what its spans need: ``(10, T)`` float32 rows ax, ay, by, cy, slope a-c, slope a-b, bx,
    slope b-c, expansion, top row (corners sorted by y: top a, middle b, bottom c; see :func:`_spans`)."""
    count = xs.shape[1] if np.ndim(xs) == 2 else 0
    if count == 0:
        return np.zeros((10, 0), np.float32)
    # Corners sorted by y (top a, middle b, bottom c) by a three-swap sorting network on whole rows.
    points = [(xs[k], ys[k]) for k in range(3)]
    for first, second in ((0, 1), (1, 2), (0, 1)):
        (px, py), (qx, qy) = points[first], points[second]
        swap = qy < py
        points[first] = (np.where(swap, qx, px), np.where(swap, qy, py))
        points[second] = (np.where(swap, px, qx), np.where(swap, py, qy))
    (ax, ay), (bx, by), (cx, cy) = points
    flat = cy - ay <= 1e-6  # all corners on one row: the span runs from the leftmost to the rightmost
    if flat.any():
        ax, bx, cx = ax.copy(), bx.copy(), cx.copy()
        ax[flat], bx[flat], cx[flat] = xs[:, flat].min(axis=0), xs[:, flat].max(axis=0), xs[:, flat].max(axis=0)
    expand_px = np.broadcast_to(np.asarray(expand_px, dtype=np.float32), (count,))
    return np.stack([ax, ay, by, cy, _slope(ax, ay, cx, cy), _slope(ax, ay, bx, by), bx, _slope(bx, by, cx, cy),
                     expand_px, np.ceil(ay - expand_px)]).astype(np.float32)


def _table_spans(table: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_spans` from an :func:`_edge_table`. A triangle's rows are cut into blocks of :data:`_BLOCK_ROWS`,
    evaluated as ``(rows, blocks)`` arrays (long inner loops for numpy)."""
    empty = np.zeros(0, np.int32)
    if table.shape[1] == 0 or height <= 0:
        return empty, empty, empty, empty
    count = table.shape[1]
    row0 = np.maximum(table[9], 0).astype(np.int32)
    row1 = np.minimum(np.floor(table[3] + table[8]), height - 1).astype(np.int32)
    blocks_per = np.maximum((row1 - row0 + _BLOCK_ROWS) // _BLOCK_ROWS, 0)
    block_owner = np.repeat(np.arange(count, dtype=np.int32), blocks_per)  # each block's triangle
    block_offsets = (np.cumsum(blocks_per) - blocks_per).astype(np.int32)
    block_row0 = row0.take(block_owner) + (
        np.arange(len(block_owner), dtype=np.int32) - block_offsets.take(block_owner)) * _BLOCK_ROWS
    # Per block, its triangle's quantities, broadcast over the block's rows: (rows, blocks) arrays.
    t_ax, t_ay, t_by, t_cy, t_ac, t_ab, t_bx, t_bc, t_expand = table[:9].take(block_owner, axis=1)
    t_row1 = row1.take(block_owner)
    row = block_row0 + np.arange(_BLOCK_ROWS, dtype=np.int32)[:, None]
    y = np.minimum(np.maximum(row.astype(np.float32), t_ay), t_cy)  # the row's centre, clamped to the triangle
    below_a = y - t_ay
    x_long = t_ax + below_a * t_ac
    x_short = np.where(y < t_by, t_ax + below_a * t_ab, t_bx + (y - t_by) * t_bc)
    x0 = np.maximum(np.ceil(np.minimum(x_long, x_short) - t_expand), 0).astype(np.int32)
    x1 = np.minimum(np.floor(np.maximum(x_long, x_short) + t_expand), width - 1).astype(np.int32)
    length = x1 - x0 + 1
    length *= row <= t_row1  # rows past the triangle's last are empty (a product: a masked write is slower)
    # The non-empty spans in triangle order: block-major, then row within the block.
    keep = np.flatnonzero(length.T > 0)
    block = keep // _BLOCK_ROWS
    at = (keep - block * _BLOCK_ROWS) * len(block_owner) + block  # their places in the (rows, blocks) arrays
    return row.ravel().take(at), x0.ravel().take(at), length.ravel().take(at), block_owner.take(block)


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


def _affines(xs: np.ndarray, ys: np.ndarray, us: np.ndarray, vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle, from its screen corners ``(xs[k], ys[k])`` and texture corners ``(us[k], vs[k])`` (``(3, T)``
    each), the affine texture = A @ screen + b as ``(6, T)`` float32 rows ``A00, A01, b0, A10, A11, b1``
    (closed-form 2x2 inverse), and which triangles are not collapsed."""
    sx0, sy0 = xs[0], ys[0]
    e1x, e1y = xs[1] - sx0, ys[1] - sy0
    e2x, e2y = xs[2] - sx0, ys[2] - sy0
    determinant = e1x * e2y - e2x * e1y
    valid = np.abs(determinant) > 1e-6
    inverse_determinant = np.where(valid, 1.0 / np.where(valid, determinant, 1.0), 0.0).astype(np.float32)
    # inv(S) for S with columns e1, e2 is [[e2y, -e2x], [-e1y, e1x]] / det; A = [t1 t2] @ inv(S).
    i00, i01, i10, i11 = (e2y * inverse_determinant, -e2x * inverse_determinant,
                          -e1y * inverse_determinant, e1x * inverse_determinant)
    tx0, ty0 = us[0], vs[0]
    t1x, t1y = us[1] - tx0, vs[1] - ty0
    t2x, t2y = us[2] - tx0, vs[2] - ty0
    a00, a01 = t1x * i00 + t2x * i10, t1x * i01 + t2x * i11
    a10, a11 = t1y * i00 + t2y * i10, t1y * i01 + t2y * i11
    rows = np.stack([a00, a01, tx0 - a00 * sx0 - a01 * sy0, a10, a11, ty0 - a10 * sx0 - a11 * sy0])
    return rows.astype(np.float32), valid


def composite(frame_rgba: np.ndarray, background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> np.ndarray:
    """``(H, W, 3)`` uint8: the frame over a colour or a background image (resized to the frame).

    ``round((rgb * a + back * (255 - a)) / 255)`` in integers, exactly, inside the figure's bounding box only (the
    rest of a frame is transparent, so it is the background)."""
    height, width = frame_rgba.shape[:2]
    if isinstance(background, np.ndarray):
        back = background[..., :3] if background.ndim == 3 else np.repeat(background[..., None], 3, axis=2)
        out = cv2.resize(np.ascontiguousarray(back, dtype=np.uint8), (width, height), interpolation=cv2.INTER_AREA)
        colour = None
    else:
        colour = np.asarray(background, dtype=np.uint8).reshape(3)
        # One row of the colour, copied down (a long inner loop; broadcasting a 3-vector per pixel is slow).
        row = np.tile(colour, width)
        out = np.ascontiguousarray(np.broadcast_to(row, (height, 3 * width))).reshape(height, width, 3)
    alpha = cv2.extractChannel(np.ascontiguousarray(frame_rgba), 3)
    x, y, w, h = cv2.boundingRect(alpha)
    if w == 0 or h == 0:
        return out
    figure = np.ascontiguousarray(frame_rgba[y:y + h, x:x + w])
    alpha = alpha[y:y + h, x:x + w]
    box = out[y:y + h, x:x + w]
    # Opaque pixels are the figure's colour and clear ones the background's, chosen per pixel as one 32-bit word;
    # only the few partly transparent pixels (the outline's) are blended.
    if colour is None:
        under = cv2.cvtColor(np.ascontiguousarray(box), cv2.COLOR_RGB2RGBA)
    else:
        under = np.empty((h, w, 4), np.uint8)
        under.view(np.uint32)[..., 0] = np.array([*colour, 255], np.uint8).view(np.uint32)[0]
    chosen = np.where(alpha == 255, figure.view(np.uint32)[..., 0], under.view(np.uint32)[..., 0])
    partial = np.nonzero(cv2.inRange(alpha, 1, 254))
    if len(partial[0]):
        weight = alpha[partial].astype(np.uint32)[:, None]
        blend = (figure[partial][:, :3] * weight + under[partial][:, :3] * (255 - weight) + 127) // 255
        mixed = np.empty((len(weight), 4), np.uint8)
        mixed[:, :3], mixed[:, 3] = blend, 255
        chosen[partial] = mixed.view(np.uint32)[:, 0]
    box[:] = cv2.cvtColor(chosen.view(np.uint8).reshape(h, w, 4), cv2.COLOR_RGBA2RGB)
    return out


def gif_fps(requested_fps: float) -> float:
    """The frame rate a GIF can really play: 100 / a whole number of centiseconds, at most 50."""
    delay_cs = max(GIF_MIN_DELAY_CS, int(round(100.0 / requested_fps)))
    return 100.0 / delay_cs


def write_gif(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float, colours: int = 64,
              palette: GifPalette | None = None, parts: int | None = None) -> Path:
    """Write RGBA frames as a looping GIF with a transparent background (alpha < 128 is transparent).

    ``fps`` must be one :func:`gif_fps` returns; resample the motion to it first, so the clip plays at its speed.
    ``colours`` (at most 255; one index is transparency) sets the shared palette (:func:`gif_palette`, computed
    once from a few frames, or ``palette`` when given): 64 keeps a drawing's ink and paper and lets LZW compress
    paper grain, several times smaller than 255 colours. Each frame is quantised by one table lookup and
    LZW-encoded by the C extension on ``parts`` threads (:func:`amateur_drawings.animate.gif.write_native_gif`), or,
    without it, by the ffmpeg that ``imageio-ffmpeg`` ships (``pal8`` frames in, GIF out: the indices are kept
    exactly, and ffmpeg crops each frame to its figure), a long clip cut into ``parts`` consecutive runs of frames
    encoded by that many ffmpeg processes at once and spliced into one file (the decoded frames are the same).
    ``parts`` defaults to 2 where a second core is idle and each part has at least :data:`GIF_FRAMES_PER_PART`
    frames, else 1.
    """
    if not 2 <= colours <= 255:
        raise AnimationError(f"{path}: a GIF palette has 2 to 255 colours besides transparency, got {colours}")
    if len(frames) == 0:
        raise AnimationError(f"{path}: no frames to write")
    delay_cs = _gif_delay_cs(path, fps)
    palette = palette or gif_palette(frames, colours)
    height, width = frames[0].shape[:2]
    parts = _gif_parts(len(frames)) if parts is None else max(1, min(int(parts), len(frames)))
    if native is not None:
        return write_native_gif(path, frames, delay_cs, palette, threads=parts)
    bounds = np.linspace(0, len(frames), parts + 1).round().astype(int)

    def start(tmp: Path):
        return _ffmpeg_start(path, tmp, (width, height), Fraction(100, delay_cs), "pal8", "gif", "pal8",
                             ["-loop", "0", "-f", "gif"])

    def feed(part: int, writer) -> None:
        _ffmpeg_feed(path, writer, frames[bounds[part]:bounds[part + 1]], (width, height), "gif",
                     lambda frame: [palette.indices(frame), palette.ffmpeg_palette])

    if parts == 1:
        with open_gif(path, (width, height), fps, palette) as sink:
            for frame in frames:
                sink.write(frame)
        return Path(path)
    with atomic_path(path, suffix=".gif") as tmp:
        # ffmpeg writes every frame whole (its figure's box, disposal "restore to background": nothing of one
        # frame shows in the next), so consecutive runs of frames encoded by separate ffmpeg processes, one per
        # core, splice into one GIF: the first part's header, then every part's frames.
        pieces = [tmp.with_name(f"{tmp.name}.part{part}") for part in range(parts)]
        writers = []
        try:
            writers.extend(start(piece) for piece in pieces)  # started here, fed from one thread each
            with ThreadPoolExecutor(parts) as pool:
                list(pool.map(feed, range(parts), writers))
            with open(tmp, "wb") as out:  # one part in memory at a time, its frames as views of it
                for part, piece in enumerate(pieces):
                    header, frames_of = _gif_blocks(memoryview(piece.read_bytes()), str(path))
                    out.write(header if part == 0 else b"")
                    out.writelines(frames_of)
                out.write(b";")
        finally:
            for writer in writers:
                writer.close()
            for piece in pieces:
                piece.unlink(missing_ok=True)
    return Path(path)


#: Frames per ffmpeg process below which a GIF is not split (a process costs a few tens of milliseconds to start).
GIF_FRAMES_PER_PART = 100


def _gif_parts(frames: int) -> int:
    """How many ffmpeg processes encode a GIF of ``frames`` frames: 2 where two cores are usable and one of them is
    idle (1-minute load average at most the cores less one) and each part gets at least
    :data:`GIF_FRAMES_PER_PART` frames, else 1 (on a busy machine a second process only adds its start-up and this
    process's threads: measured by ``bench/bench_animate_speed.py``)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        idle = os.getloadavg()[0] <= cores - 1
    except OSError:
        idle = False
    return 2 if cores >= 2 and idle and frames >= 2 * GIF_FRAMES_PER_PART else 1


def _gif_blocks(data: bytes | memoryview, name: str) -> tuple[bytes | memoryview, list[bytes | memoryview]]:
    """A GIF file's header (signature, screen descriptor, global colour table and the extensions before the first
    frame that are not a frame's own: the loop count) and its frames (each frame's graphic control extension and
    image, bytes as they are)."""
    def sub_blocks_end(at: int) -> int:  # past the data sub-blocks starting at ``at`` (and their terminator)
        while True:
            if at >= len(data):
                raise AnimationError(f"{name}: ffmpeg wrote a truncated GIF")
            size = data[at]
            at += 1 + size
            if size == 0:
                return at

    if bytes(data[:6]) not in (b"GIF87a", b"GIF89a") or len(data) < 13:
        raise AnimationError(f"{name}: ffmpeg did not write a GIF")
    at = 13 + (3 << ((data[10] & 7) + 1) if data[10] & 0x80 else 0)
    header_end, frames, start = None, [], at
    while at < len(data) and data[at] != 0x3B:
        kind = data[at]
        if kind == 0x21:  # extension: introducer, label, sub-blocks
            label = data[at + 1]
            end = sub_blocks_end(at + 2)
            if label != 0xF9 and header_end is None and not frames:  # the loop count, before any frame
                at = start = end
                continue
            at = end
        elif kind == 0x2C:  # image: descriptor, optional local colour table, LZW code size, sub-blocks
            flags = data[at + 9]
            at += 10 + (3 << ((flags & 7) + 1) if flags & 0x80 else 0)
            at = sub_blocks_end(at + 1)
            if header_end is None:
                header_end = start
            frames.append(data[start:at])
            start = at
        else:
            raise AnimationError(f"{name}: ffmpeg wrote an unreadable GIF (block 0x{kind:02x} at byte {at})")
    if at >= len(data):
        raise AnimationError(f"{name}: ffmpeg wrote a truncated GIF")
    return data[:header_end if header_end is not None else at], frames


@dataclass(frozen=True, eq=False)
class GifPalette:
    """A clip's GIF palette and the table that quantises a frame by one lookup.

    ``colours``: ``(n, 3)`` uint8, indices 0..n-1; index 255 is transparency. ``lookup``: ``(65536,)`` uint8
    palette index per 16-bit key ``opaque << 15 | r5 << 10 | g5 << 5 | b5`` (the nearest colour to each 5-5-5 RGB
    cell's centre; 255 for every key whose alpha is under 128)."""

    colours: np.ndarray
    lookup: np.ndarray

    @property
    def ffmpeg_palette(self) -> bytes:
        """The 256-entry palette as ffmpeg's ``pal8`` frames carry it: native-endian uint32 ARGB. Only index 255 is
        transparent (ffmpeg takes the first entry with zero alpha as the GIF's transparent index), unused ones are
        opaque black."""
        argb = np.full(256, 0xFF000000, np.uint32)
        rgb = self.colours.astype(np.uint32)
        argb[: len(rgb)] |= rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2]
        argb[255] = 0
        return argb.tobytes()

    def indices(self, frame: np.ndarray) -> np.ndarray:
        """``(H, W)`` uint8 palette indices of an ``(H, W, 4)`` RGBA frame (255 where alpha < 128)."""
        out = np.full(frame.shape[:2], 255, dtype=np.uint8)
        frame = np.ascontiguousarray(frame)
        x, y, w, h = cv2.boundingRect(cv2.extractChannel(frame, 3))  # the figure's box: the rest is clear
        if w and h:
            # Each channel's part of the key in one LUT (uint16 lanes with disjoint bits), summed across the four
            # lanes of each pixel by one multiply of the pixel's 64 bits: the top 16 bits are the lanes' sum.
            keys = cv2.LUT(frame[y:y + h, x:x + w], _KEY_LUT).view(np.uint64)[..., 0]
            keys *= np.uint64(0x0001000100010001)
            keys >>= np.uint64(48)
            out[y:y + h, x:x + w] = self.lookup.take(keys.view(np.int64))
        return out


#: Per channel (R, G, B, A) of an 8-bit value, its lane of the 16-bit GIF key (see :class:`GifPalette`).
_KEY_LUT = np.stack([(np.arange(256, dtype=np.uint16) >> 3) << 10, (np.arange(256, dtype=np.uint16) >> 3) << 5,
                     np.arange(256, dtype=np.uint16) >> 3,
                     (np.arange(256) >= 128).astype(np.uint16) << 15], axis=-1)[None]


def gif_palette_samples(frames: int, samples: int = 8) -> list[int]:
    """The frame numbers :func:`gif_palette` reads (``samples`` spread evenly over a clip of ``frames``): render
    these first to know a streamed GIF's palette before its first frame."""
    return [int(i) for i in np.linspace(0, frames - 1, min(samples, frames)).astype(int)]


def gif_palette(frames: Sequence[np.ndarray], colours: int = 64, samples: int = 8,
                max_pixels: int = 1 << 16) -> GifPalette:
    """One palette for the whole clip (a character's colours do not change): median cut of the opaque pixels of
    ``samples`` frames spread over the clip (every k-th pixel, at most ``max_pixels``), and each 5-5-5 RGB cell's
    nearest palette colour."""
    picked = [frames[i] for i in gif_palette_samples(len(frames), samples)]
    opaque = np.concatenate([f[..., :3][f[..., 3] >= 128] for f in picked])
    if len(opaque) == 0:
        opaque = np.zeros((1, 3), np.uint8)
    opaque = opaque[:: max(1, -(-len(opaque) // max_pixels))]
    strip = Image.fromarray(np.ascontiguousarray(opaque[None, :, :]))
    quantized = strip.quantize(colors=colours, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    palette = np.array(quantized.getpalette()[: colours * 3], dtype=np.uint8).reshape(-1, 3)
    cells = (np.stack(np.meshgrid(np.arange(32), np.arange(32), np.arange(32), indexing="ij"), -1).reshape(-1, 3)
             * 8 + 4).astype(np.float32)
    centred = palette.astype(np.float32)
    # Nearest colour of each cell: |c - p|^2 = |c|^2 - 2 c.p + |p|^2, and |c|^2 is the same for every p.
    nearest = np.argmin((centred * centred).sum(axis=1) - 2.0 * cells @ centred.T, axis=1).astype(np.uint8)
    lookup = np.full(1 << 16, 255, dtype=np.uint8)
    lookup[1 << 15:] = nearest
    return GifPalette(colours=palette, lookup=lookup)


def _ffmpeg_start(path: str | os.PathLike, tmp: Path, size_wh: tuple[int, int], fps: float | Fraction,
                  pix_fmt_in: str, codec: str, pix_fmt_out: str, output_params: list[str]):
    """A started ``imageio-ffmpeg`` writer of ``tmp`` (its process runs; start writers from one thread: the
    process is forked with a pre-exec hook, which is not safe from several threads at once)."""
    import imageio_ffmpeg

    width, height = size_wh
    writer = imageio_ffmpeg.write_frames(
        str(tmp), (width, height), fps=fps, codec=codec, pix_fmt_in=pix_fmt_in, pix_fmt_out=pix_fmt_out,
        macro_block_size=1 if codec == "gif" else 2, ffmpeg_log_level="error", quality=None if codec == "gif" else 5,
        output_params=output_params,
    )
    try:
        writer.send(None)
    except (OSError, RuntimeError) as error:
        writer.close()
        raise _ffmpeg_error(path, codec, error) from None
    return writer


def _ffmpeg_feed(path: str | os.PathLike, writer, frames: Iterable[np.ndarray], size_wh: tuple[int, int],
                 codec: str, encode) -> None:
    """Send every frame's buffers to a started writer and wait for ffmpeg to finish the file."""
    width, height = size_wh
    try:
        for number, frame in enumerate(frames):
            if frame.shape[:2] != (height, width):
                raise AnimationError(f"{path}: frame {number} is {frame.shape[1]}x{frame.shape[0]}, the clip "
                                     f"{width}x{height}")
            for buffer in encode(frame):
                writer.send(buffer)
        writer.close()
    except (OSError, RuntimeError) as error:
        raise _ffmpeg_error(path, codec, error) from None
    finally:
        writer.close()


def _ffmpeg_error(path: str | os.PathLike, codec: str, error: Exception) -> AnimationError:
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    detail = lines[0] + (f" ({lines[-1]})" if len(lines) > 1 else "") if lines else type(error).__name__
    return AnimationError(f"{path}: ffmpeg could not write the {codec} file: {detail}")


def write_mp4(path: str | os.PathLike, frames: Sequence[np.ndarray], fps: float,
              background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> Path:
    """Write frames as H.264 MP4 (yuv420p, plays everywhere) through the ffmpeg that ``imageio-ffmpeg`` ships."""
    if len(frames) == 0:
        raise AnimationError(f"{path}: no frames to write")
    height, width = frames[0].shape[:2]
    if width % 2 or height % 2:
        raise AnimationError(f"{path}: H.264 needs even frame sides, got {width}x{height}")
    with open_mp4(path, (width, height), fps, background) as sink:
        for frame in frames:
            sink.write(frame)
    return Path(path)


class FrameSink:
    """One output file that takes frames one at a time while they are rendered: a thread encodes each frame (this
    process's C LZW for a GIF, :mod:`amateur_drawings.animate.gif`; or piped to an ffmpeg process) while the
    rendering thread draws the next (the file appears, atomically, when :meth:`close` returns; any error, raised by
    :meth:`write` or :meth:`close`, leaves no file). Use as a context manager, or call :meth:`close` (:meth:`abort`
    on failure).

    ``start(tmp)`` is called here, in the calling thread (it may start an ffmpeg process: processes are started
    from one thread), and returns ``consume(frames)``, which the feeding thread runs over the frames written: it
    writes ``tmp`` and raises :class:`AnimationError` naming ``path`` for a bad frame."""

    #: Frames waiting for the feeding thread at most (a few, so rendering runs ahead of a busy encoder briefly).
    QUEUE_FRAMES = 8

    def __init__(self, path: str | os.PathLike, suffix: str, start):
        self.path = Path(path)
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(path, suffix=suffix))
        try:
            consume = start(tmp)
        except BaseException as error:
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise
        self._queue: queue.Queue = queue.Queue(self.QUEUE_FRAMES)
        self._error: BaseException | None = None
        self._ended = False
        self._closed = False
        self._thread = threading.Thread(target=self._feed, args=(consume,), name=f"encode {self.path.name}",
                                        daemon=True)
        self._thread.start()

    def _frames(self):
        """The frames written, each one's ``done`` called once the consumer asks for the next (it has finished
        with it then: the GIF encoder has encoded it, ffmpeg's pipe has taken it)."""
        while (item := self._queue.get()) is not None:
            self._finished()
            frame, self._pending = item
            yield frame
        self._finished()
        self._ended = True

    def _finished(self) -> None:
        done, self._pending = self._pending, None
        if done is not None:
            done()

    def _feed(self, consume) -> None:
        self._pending = None
        try:
            consume(self._frames())
        except BaseException as error:  # handed to the rendering thread by write() / close()
            self._error = error
            self._finished()
            # Unblock a writer waiting on a full queue, and hand back every frame still queued.
            while not self._ended and (item := self._queue.get()) is not None:
                if item[1] is not None:
                    item[1]()

    def write(self, frame: np.ndarray, done=None) -> None:
        """Queue ``frame`` for encoding; ``done()`` (when given) is called, from the feeding thread, once the frame
        is no longer needed, so its buffer may be drawn over again."""
        if self._error is not None:
            if done is not None:
                done()
            raise self._error
        self._queue.put((frame, done))

    def close(self) -> Path:
        """Wait for the encoder to finish and move the file into place."""
        if self._closed:
            return self.path
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        if self._error is not None:
            error = self._error
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise error
        self._stack.close()
        return self.path

    def abort(self, error: BaseException | None = None) -> None:
        """Stop the encoder and remove the unfinished file."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        error = error or self._error or AnimationError(f"{self.path}: writing aborted")
        with contextlib.suppress(BaseException):
            self._stack.__exit__(type(error), error, error.__traceback__)

    def __enter__(self) -> "FrameSink":
        return self

    def __exit__(self, kind, error, traceback) -> None:
        if error is None:
            self.close()
        else:
            self.abort(error)


def _ffmpeg_sink(path: str | os.PathLike, size_wh: tuple[int, int], fps: float | Fraction, pix_fmt_in: str,
                 codec: str, pix_fmt_out: str, output_params: list[str], encode, suffix: str) -> FrameSink:
    """A :class:`FrameSink` piping ``encode(frame)``'s buffers to an ffmpeg process."""
    def start(tmp: Path):
        writer = _ffmpeg_start(path, tmp, size_wh, fps, pix_fmt_in, codec, pix_fmt_out, output_params)
        return lambda frames: _ffmpeg_feed(path, writer, frames, size_wh, codec, encode)

    return FrameSink(path, suffix, start)


def _gif_delay_cs(path: str | os.PathLike, fps: float) -> int:
    """A GIF frame's delay in centiseconds for ``fps``, which must be one :func:`gif_fps` returns."""
    delay_cs = int(round(100.0 / fps))
    if delay_cs < GIF_MIN_DELAY_CS or abs(100.0 / delay_cs - fps) > 1e-6:
        raise AnimationError(f"{path}: a GIF cannot play at {fps} frames/s; use gif_fps() to pick a rate")
    return delay_cs


def open_gif(path: str | os.PathLike, size_wh: tuple[int, int], fps: float, palette: GifPalette) -> FrameSink:
    """A :class:`FrameSink` writing a looping, transparent GIF with ``palette`` (as :func:`write_gif` writes it;
    the palette must be known before the first frame: :func:`gif_palette` of the frames :func:`gif_palette_samples`
    picks). Encoded in this process by the C LZW where it is built (:mod:`amateur_drawings.animate.gif`), else by
    one ffmpeg process."""
    delay_cs = _gif_delay_cs(path, fps)
    if native is not None:
        return FrameSink(path, ".gif", lambda tmp: gif_consumer(path, tmp, size_wh, delay_cs, palette))
    return _ffmpeg_sink(path, size_wh, Fraction(100, delay_cs), "pal8", "gif", "pal8", ["-loop", "0", "-f", "gif"],
                        lambda frame: [palette.indices(frame), palette.ffmpeg_palette], ".gif")


def open_mp4(path: str | os.PathLike, size_wh: tuple[int, int], fps: float,
             background: np.ndarray | tuple[int, int, int] = (255, 255, 255)) -> FrameSink:
    """A :class:`FrameSink` writing H.264 MP4 (as :func:`write_mp4`), RGBA frames composited over ``background``."""
    width, height = size_wh
    if width % 2 or height % 2:
        raise AnimationError(f"{path}: H.264 needs even frame sides, got {width}x{height}")
    return _ffmpeg_sink(path, size_wh, fps, "rgb24", "libx264", "yuv420p",
                        ["-movflags", "+faststart", "-preset", "veryfast"],
                        lambda frame: [np.ascontiguousarray(composite(frame, background) if frame.shape[2] == 4
                                                            else frame)], ".mp4")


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
