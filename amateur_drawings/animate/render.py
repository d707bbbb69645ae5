"""Software rendering of the deformed, textured mesh (no OpenGL): the canvas, the renderer and compositing.

Where the C extension is built (:mod:`amateur_drawings.animate.native`), ``_native.render_mesh`` draws a frame.
Otherwise, and as the reference it is tested against, numpy + OpenCV: every triangle's rows are scan-converted at
once with array operations (:func:`_spans`), each covered pixel gets its texture coordinate along its span
(:func:`_span_coordinates`), the texture is sampled bilinearly at those coordinates only (one ``cv2.remap`` over the
compact list) and the colours are written in the frame's draw order (later groups, and later triangles, cover
earlier ones). The files the frames go into (GIF, MP4, the sink that encodes while the next frame is drawn) are
:mod:`amateur_drawings.animate.output`'s.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Iterable, Sequence

import cv2
import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.mesh import Mesh
from amateur_drawings.animate.native import native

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
