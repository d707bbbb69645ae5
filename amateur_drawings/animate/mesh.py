"""The character's 2D mesh: the mask's outline triangulated (constrained Delaunay with interior points), texture
coordinates, and each triangle's bone: the closest bone to its centroid (paper, Animation), for any skeleton."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import triangle

from amateur_drawings.animate.errors import CharacterError
from amateur_drawings.animate.rig import Skeleton

#: About as many vertices as the reference project's meshes (char1: ~1,800); enough for smooth bends.
DEFAULT_TARGET_VERTICES = 1200


@dataclass(frozen=True, eq=False)
class Mesh:
    """``vertices`` ``(V, 2)`` float64 rest positions in texture pixels (also the texture coordinates, in pixels);
    ``triangles`` ``(T, 3)`` int64 counter-clockwise on screen; ``groups`` ``(T,)`` int64 skeleton index of the joint
    ending each triangle's bone (the draw order is a sequence of these, see retarget.Retargeted.draw_order)."""

    vertices: np.ndarray
    triangles: np.ndarray
    groups: np.ndarray

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    def texture_coordinates(self, width: int, height: int) -> np.ndarray:
        """``(V, 2)`` uv in [0, 1] (pixel centres), for renderers that want normalised coordinates."""
        return (self.vertices + 0.5) / np.array([width, height], dtype=np.float64)


def outline_polygon(mask: np.ndarray, spacing_px: float) -> np.ndarray:
    """The mask's outer boundary as a simple polygon ``(K, 2)``, points about ``spacing_px`` apart."""
    mask = np.asarray(mask, dtype=np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        raise CharacterError("mesh: the mask has no figure pixels")
    contour = max(contours, key=cv2.contourArea).reshape(-1, 2).astype(np.float64)
    if len(contour) < 3 or cv2.contourArea(contour.astype(np.float32)) < 4.0:
        raise CharacterError("mesh: the figure is too small to mesh (under 4 px of area)")
    # Resample by arc length: evenly spaced boundary vertices keep the triangles' sizes even along the outline.
    closed = np.vstack([contour, contour[:1]])
    step = np.linalg.norm(np.diff(closed, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    count = max(8, int(arc[-1] / max(spacing_px, 1.0)))
    samples = np.linspace(0.0, arc[-1], count, endpoint=False)
    points = np.stack([np.interp(samples, arc, closed[:, 0]), np.interp(samples, arc, closed[:, 1])], axis=1)
    rounded = np.round(points * 4.0) / 4.0
    keep = np.ones(len(rounded), dtype=bool)
    keep[1:] = np.any(np.diff(rounded, axis=0) != 0, axis=1)
    _, first = np.unique(rounded, axis=0, return_index=True)
    unique = np.zeros(len(rounded), dtype=bool)
    unique[first] = True
    return rounded[keep & unique]


def build_mesh(mask: np.ndarray, skeleton: Skeleton, target_vertices: int = DEFAULT_TARGET_VERTICES) -> Mesh:
    """Triangulate the figure in ``mask`` (``(H, W)`` bool) and group its triangles by closest bone."""
    mask = np.asarray(mask, dtype=bool)
    area_px = float(np.count_nonzero(mask))
    if area_px == 0:
        raise CharacterError("mesh: the mask has no figure pixels")
    # Triangles of about twice the vertex count cover the area; an equilateral one of area a has side 1.52 sqrt(a).
    triangle_area = max(area_px / (2.0 * max(target_vertices, 16)), 2.0)
    spacing_px = 1.52 * np.sqrt(triangle_area)
    polygon = outline_polygon(mask, spacing_px)
    ring = np.arange(len(polygon))
    segments = np.stack([ring, np.roll(ring, -1)], axis=1)
    # p: constrained by the outline (exterior triangles removed); q30: no angle under 30 degrees (adds interior
    # Steiner points); a: area bound; Q: quiet.
    result = triangle.triangulate({"vertices": polygon, "segments": segments}, f"pq30a{triangle_area:.3f}Q")
    vertices = np.asarray(result["vertices"], dtype=np.float64)
    triangles = np.asarray(result["triangles"], dtype=np.int64)
    if len(triangles) == 0:
        raise CharacterError("mesh: triangulation of the outline produced no triangles")
    triangles = _counter_clockwise_on_screen(vertices, triangles)
    vertices, triangles = _drop_unused(vertices, triangles)
    groups = assign_groups(vertices[triangles].mean(axis=1), skeleton)
    return Mesh(vertices=vertices, triangles=triangles, groups=groups)


def _counter_clockwise_on_screen(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    flipped = triangles.copy()
    flipped[cross < 0] = flipped[cross < 0][:, [0, 2, 1]]
    return flipped


def _drop_unused(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # The used indices, sorted (np.unique's, without the numpy.ma import it brings: 15 ms of start-up).
    used = np.flatnonzero(np.bincount(triangles.ravel(), minlength=len(vertices)))
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return vertices[used], remap[triangles]


def assign_groups(points: np.ndarray, skeleton: Skeleton) -> np.ndarray:
    """``(N,)`` bone of each point ``(N, 2)``: the skeleton index of the child joint of its closest bone (bones of
    zero length, such as the reference's ``root``-``hip`` twin, take none)."""
    bones = [(parent, child) for parent, child in skeleton.bones()
             if np.linalg.norm(skeleton.positions[child] - skeleton.positions[parent]) > 1e-9]
    if not bones:
        raise CharacterError("mesh: the skeleton has no bones of nonzero length")
    start = skeleton.positions[[p for p, _ in bones]]
    end = skeleton.positions[[c for _, c in bones]]
    distances = point_segment_distances(points, start, end)
    return np.array([child for _, child in bones], dtype=np.int64)[np.argmin(distances, axis=1)]


def point_segment_distances(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """``(N, B)`` distances from points ``(N, 2)`` to segments ``start``-``end`` ``(B, 2)``."""
    direction = end - start
    length_sq = np.maximum((direction**2).sum(axis=1), 1e-12)
    relative = points[:, None, :] - start[None, :, :]
    t = np.clip((relative * direction[None]).sum(axis=2) / length_sq[None], 0.0, 1.0)
    closest = start[None] + t[..., None] * direction[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2)


#: The thigh rows (hip to knee) a drawing must fill between its thighs, from the hips down without a gap, for the
#: cloth there to count as a skirt: char2's skirt fills 77% of them; char1's and char3's crotches 33% (bodies
#: reaching below the hip joints, legs apart beneath).
SKIRT_MIN_THIGH_FRACTION = 0.5
SKIRT_JOINTS = ("root", "torso", "left_hip", "right_hip", "left_knee", "right_knee")


def skirt_triangles(mesh: Mesh, mask: np.ndarray, skeleton: Skeleton,
                    min_thigh_fraction: float = SKIRT_MIN_THIGH_FRACTION) -> np.ndarray:
    """Indices of the triangles of a skirt (or a dress, a long coat): the cloth that fills the space between the
    thighs, from the hips down over at least ``min_thigh_fraction`` of the hip-to-knee rows of the rest drawing. On
    each such row, the mask's run through the point midway between the two thigh bones, from side to side; the
    triangles whose centroids lie in those runs. Empty when the skeleton lacks the human hips, knees, root and torso,
    or the legs are apart beneath the hips (most drawings). See :class:`~amateur_drawings.animate.arap.ArapDeformer`'s
    ``follow``: the skirt turns with the pelvis instead of folding with the thighs."""
    if not set(SKIRT_JOINTS) <= set(skeleton.names):
        return np.zeros(0, np.int64)
    right_hip, right_knee, left_hip, left_knee = (skeleton.position(name) for name in
                                                  ("right_hip", "right_knee", "left_hip", "left_knee"))
    top, bottom = int(np.ceil(max(right_hip[1], left_hip[1]))), int(np.floor(min(right_knee[1], left_knee[1])))
    height, width = mask.shape
    if bottom - top < 2 or top < 0 or bottom > height:
        return np.zeros(0, np.int64)

    def along(start: np.ndarray, end: np.ndarray, y: np.ndarray) -> np.ndarray:
        return start[0] + (y - start[1]) / (end[1] - start[1]) * (end[0] - start[0])

    rows = np.arange(top, bottom)
    middle = np.round(0.5 * (along(right_hip, right_knee, rows) + along(left_hip, left_knee, rows))).astype(np.int64)
    inside = (middle >= 0) & (middle < width)
    covered = inside & mask[rows, np.clip(middle, 0, width - 1)].astype(bool)
    hem = int(np.argmin(covered)) if not covered.all() else len(rows)  # covered rows from the hips down
    if hem < min_thigh_fraction * len(rows):
        return np.zeros(0, np.int64)
    runs = {}
    for y, x in zip(rows[:hem], middle[:hem]):
        line = mask[y].astype(bool)
        left = x - int(np.argmin(line[x::-1])) + 1 if not line[x::-1].all() else 0
        right = x + int(np.argmin(line[x:])) - 1 if not line[x:].all() else width - 1
        runs[int(y)] = (left, right)
    centroids = mesh.vertices[mesh.triangles].mean(axis=1)
    keep = []
    for index, (x, y) in enumerate(centroids):
        run = runs.get(int(np.floor(y)))
        if run is not None and run[0] <= x <= run[1] + 1:
            keep.append(index)
    return np.asarray(keep, np.int64)
